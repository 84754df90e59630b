"""sysid.pairing: u_k and y_k are used together; missing, late and restarted samples."""
from __future__ import annotations

import numpy as np

from sysid.pairing import SamplePairer

DT = 0.1


def ns(k: int) -> int:
    return int(round(k * DT * 1e9))


def one(value: float) -> np.ndarray:
    return np.array([value])


def test_pairs_by_stamp_in_any_arrival_order() -> None:
    pairer = SamplePairer(DT)
    assert pairer.add('y', ns(0), one(10.0)) == []
    ready = pairer.add('u', ns(0), one(1.0))
    assert [(s.index, s.u[0], s.y[0]) for s in ready] == [(0, 1.0, 10.0)]


def test_incomplete_sample_is_released_when_a_later_one_completes() -> None:
    pairer = SamplePairer(DT)
    pairer.add('u', ns(0), one(1.0))
    pairer.add('u', ns(1), one(2.0))
    ready = pairer.add('y', ns(1), one(20.0))
    assert [(s.index, s.y is None) for s in ready] == [(0, True), (1, False)]


def test_gap_is_bridged_with_empty_samples_and_late_parts_are_counted() -> None:
    pairer = SamplePairer(DT)
    pairer.add('u', ns(0), one(1.0))
    pairer.add('y', ns(0), one(1.0))
    pairer.add('u', ns(3), one(1.0))
    ready = pairer.add('y', ns(3), one(1.0))
    assert [(s.index, s.u is None, s.y is None) for s in ready] == \
        [(1, True, True), (2, True, True), (3, False, False)]
    assert pairer.add('y', ns(2), one(1.0)) == [] and pairer.late == 1


def test_too_many_pending_releases_the_oldest() -> None:
    pairer = SamplePairer(DT, max_pending=3)
    released = [s for k in range(5) for s in pairer.add('u', ns(k), one(k))]
    assert [s.index for s in released] == [0, 1]


def test_stamps_going_back_restart_and_long_gaps_restart() -> None:
    pairer = SamplePairer(DT, max_pending=5, max_gap=10)
    for k in range(20):
        pairer.add('u', ns(k), one(1.0))
        pairer.add('y', ns(k), one(1.0))
    pairer.add('u', ns(0), one(1.0))
    ready = pairer.add('y', ns(0), one(1.0))
    assert ready[0].restart and ready[0].index == 0 and pairer.restarts == 1
    pairer.add('u', ns(100), one(1.0))
    ready = pairer.add('y', ns(100), one(1.0))
    assert len(ready) == 1 and ready[0].restart and pairer.restarts == 2
