"""The pairing of inputs and measurements, and the input-hold rule of the offline runners."""
from __future__ import annotations

import numpy as np
import pytest

from sysid.estimators.base import hold_missing_inputs
from sysid.estimators.kalman import run_kalman
from sysid.estimators.pairing import StampedSample, StampPairer, Timing
from sysid.models.statespace import LinearModel

DT = 0.1


def test_offline_runs_hold_missing_inputs() -> None:
    u = np.array([[np.nan], [2.0], [np.nan], [np.nan], [5.0]])
    np.testing.assert_array_equal(hold_missing_inputs(u)[:, 0], [0.0, 2.0, 2.0, 2.0, 5.0])
    model = LinearModel.from_matrices([[0.9]], [[1.0]], [[1.0]], dt=DT)
    y = np.ones((5, 1))
    held = run_kalman(model, [[0.1]], [[0.1]], u, y)
    filled = run_kalman(model, [[0.1]], [[0.1]], hold_missing_inputs(u), y)
    np.testing.assert_array_equal(held.x_post, filled.x_post)


def _fields(sample: StampedSample) -> tuple[object, ...]:
    return tuple(v.tolist() if isinstance(v, np.ndarray) else v for v in vars(sample).values())


def _events(rng: np.random.Generator, count: int) -> list[tuple[str, int]]:
    """Inputs and measurements in a messy order: jitter, swaps, duplicates, gaps, strays."""
    events: list[tuple[str, int]] = []
    ns = 100_000_000
    for k in range(count):
        stamp = k * ns + int(rng.integers(-3, 4)) * 1_000_000
        pair = [('u', stamp), ('y', stamp)]
        if rng.random() < 0.2:
            pair.reverse()  # the measurement before its input
        if rng.random() < 0.05:
            pair = pair[1:]  # one of them lost
        if rng.random() < 0.05:
            pair.append(('y', stamp))  # a duplicate
        if rng.random() < 0.02:
            pair.append(('y', stamp + int(rng.integers(-500, 500)) * ns))  # off the line
        events += pair
    return events


@pytest.mark.parametrize('begin', [False, True], ids=['', 'steps begun'])
@pytest.mark.parametrize('mode', ['periodic', 'on_change'])
@pytest.mark.parametrize('grid', [False, True])
def test_the_in_order_shortcut_releases_what_the_queue_releases(mode: str, grid: bool,
                                                                begin: bool) -> None:
    """add_measurement's shortcut and the queue give the same steps and counts."""
    timing = Timing(DT, grid, input_mode=mode)
    fast, queued = StampPairer(timing, 1), StampPairer(timing, 1)
    rng = np.random.default_rng(11)
    now = 0
    for part, stamp in _events(rng, 3000):
        now += 500_000
        value = np.array([float(stamp % 997)])
        if part == 'u':
            got, want = fast.add_input(stamp, value, now), queued.add_input(stamp, value, now)
        else:
            got = fast.add_measurement(stamp, value, now)
            want = queued._queue_measurement(stamp, value, now)
        assert [_fields(s) for s in got] == [_fields(s) for s in want]
        if begin:  # as a node without feedthrough does after each message
            began = fast.begin(), queued.begin()
            assert [b if b is None else (b[0], b[2]) for b in began] == \
                [b if b is None else (b[0], b[2]) for b in began[::-1]]
    for key in ('late', 'duplicates', 'stray', 'late_input', 'off_line_inputs',
                'input_timeouts', 'off_grid', 'restarts', 'missing', 'waiting'):
        assert getattr(fast, key) == getattr(queued, key), key
    assert fast.last_stamp_ns == queued.last_stamp_ns
    assert fast._u_stamps == queued._u_stamps  # the inputs no longer needed are let go too
