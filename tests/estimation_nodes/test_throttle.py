"""Repeated warnings: said at most once per period per kind, with the count held back."""
from __future__ import annotations

import time

from estimation_nodes.throttle import Throttle


def test_a_flood_is_said_once_per_period_with_the_count_held_back() -> None:
    said: list[str] = []
    throttle = Throttle(0.2)
    start = time.perf_counter()
    results = [throttle('dropped plant/input', said.append, f'bad {i}') for i in range(1000)]
    held_back_in = time.perf_counter() - start
    assert results[0] and not any(results[1:]) and said == ['bad 0']
    assert throttle('dropped plant/measurement', said.append, 'other kind')  # its own period
    time.sleep(max(0.0, 0.25 - held_back_in))
    assert throttle('dropped plant/input', said.append, 'bad again')
    assert said[-1] == 'bad again (999 more like it held back since the last one)'
    assert not throttle('dropped plant/input', said.append, 'too soon')


def test_due_tells_whether_a_kind_would_be_said_and_counts_nothing() -> None:
    said: list[str] = []
    throttle = Throttle(0.2)
    assert throttle.due('late')  # never said
    assert throttle('late', said.append, 'first')
    assert not throttle.due('late') and throttle.due('stray')
    time.sleep(0.25)
    assert throttle.due('late')
    assert throttle('late', said.append, 'second')
    assert said == ['first', 'second']  # asking held nothing back
