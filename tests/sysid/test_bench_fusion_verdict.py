"""bench/fusion_verdict.py: what the fusion benchmark calls 'nothing lost, kept up'."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[2] / 'bench' / 'fusion_verdict.py'
_SPEC = importlib.util.spec_from_file_location('bench_fusion_verdict', _PATH)
assert _SPEC is not None and _SPEC.loader is not None
verdict = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(verdict)

SENSORS = ('ultrasonic', 'flow')


def statuses(samples: int, **extra: int) -> dict[str, dict[str, str]]:
    """Diagnostics of a fusion node whose sensors each counted ``samples``."""
    out = {'/kalman': {'updates': str(2 * samples), 'reruns': str(extra.pop('reruns', 0)),
                       'callback_errors': str(extra.pop('callback_errors', 0))}}
    for name in SENSORS:
        out[f'/kalman: {name}'] = {'samples': str(samples),
                                   'late': str(extra.get(f'{name}.late', 0))}
    return out


def growth_of(after: dict[str, dict[str, str]]) -> dict[str, int] | None:
    return verdict.counter_growth(SENSORS, statuses(100), after)


def test_counter_growth_is_after_minus_before_per_sensor_and_for_the_node():
    growth = growth_of(statuses(400, reruns=7, **{'flow.late': 2}))
    assert growth is not None
    assert growth['ultrasonic.samples'] == growth['flow.samples'] == 300
    assert growth['flow.late'] == 2 and growth['ultrasonic.late'] == 0
    assert growth['updates'] == 600 and growth['reruns'] == 7
    assert growth['callback_errors'] == 0  # a counter a status lacks counts 0
    assert verdict.counter_growth(SENSORS, None, statuses(1)) is None


def kept_up(after: dict[str, dict[str, str]], **changes: object) -> bool:
    run = dict(sent=600, returned=600, refused=False, tail_p50_ms=1.0,
               sent_per_sensor={'ultrasonic': 300, 'flow': 300}, growth=growth_of(after))
    run.update(changes)
    return bool(verdict.kept_up(**run))


def test_every_message_back_and_counted_without_backlog_is_kept_up_reruns_allowed():
    assert kept_up(statuses(400, reruns=50))


@pytest.mark.parametrize('changes, after', [
    ({'returned': 599}, statuses(400)),                          # one output missing
    ({'refused': True}, statuses(400)),                          # the history filled up
    ({'tail_p50_ms': verdict.BACKLOG_MS * 1.5}, statuses(400)),  # queueing at the end
    ({'tail_p50_ms': None}, statuses(400)),                      # nothing came back
    ({}, statuses(399)),                                         # a message not counted
    ({}, statuses(400, **{'flow.late': 1})),                     # counted late
    ({}, statuses(400, callback_errors=1)),
    ({'growth': None}, statuses(400)),                           # no diagnostics after
])
def test_a_loss_a_backlog_or_a_bad_counter_is_not_kept_up(changes, after):
    assert not kept_up(after, **changes)


def test_a_relay_is_judged_on_its_messages_alone():
    assert verdict.kept_up(sent=10, returned=10, refused=False, tail_p50_ms=2.0)
    assert not verdict.kept_up(sent=10, returned=9, refused=False, tail_p50_ms=2.0)
