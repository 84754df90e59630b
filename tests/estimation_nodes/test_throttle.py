"""Repeated warnings: said at most once per period per kind, with the count held back."""
from __future__ import annotations

import time

from estimation_nodes.throttle import Throttle


class Said(list[str]):
    """A logger that keeps what it is told."""

    def warning(self, text: str) -> None:
        self.append(text)


def test_a_flood_is_said_once_per_period_with_the_count_held_back() -> None:
    said = Said()
    throttle = Throttle(0.2, said)
    start = time.perf_counter()
    results = [throttle.warning('dropped plant/input', f'bad {i}') for i in range(1000)]
    held_back_in = time.perf_counter() - start
    assert results[0] and not any(results[1:]) and said == ['bad 0']
    assert throttle.warning('dropped plant/measurement', 'other kind')  # its own period
    time.sleep(max(0.0, 0.25 - held_back_in))
    assert throttle.warning('dropped plant/input', 'bad again')
    assert said[-1] == 'bad again (999 more like it held back since the last one)'
    assert not throttle.warning('dropped plant/input', 'too soon')


def test_due_tells_whether_a_kind_would_be_said_and_counts_nothing() -> None:
    said = Said()
    throttle = Throttle(0.2, said)
    assert throttle.due('late')  # never said
    assert throttle.warning('late', 'first')
    assert not throttle.due('late') and throttle.due('stray')
    time.sleep(0.25)
    assert throttle.due('late')
    assert throttle.warning('late', 'second')
    assert said == ['first', 'second']  # asking held nothing back
