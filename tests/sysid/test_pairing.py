"""sysid.pairing: u_k and y_k are used together; missing, late and restarted samples."""
from __future__ import annotations

import numpy as np

from sysid.estimators.base import hold_missing_inputs
from sysid.estimators.kalman import run_kalman
from sysid.estimators.pairing import SamplePairer
from sysid.models.statespace import LinearModel
from sysid.timebase import sample_stamp_ns

DT = 0.1


def ns(k: int) -> int:
    return sample_stamp_ns(k, DT)


def one(value: float) -> np.ndarray:
    return np.array([value])


def feed(pairer: SamplePairer, first: int, last: int) -> list:
    ready = []
    for k in range(first, last):
        ready += pairer.add('u', ns(k), one(k))
        ready += pairer.add('y', ns(k), one(10.0 * k))
    return ready


def test_pairs_by_stamp_in_any_arrival_order() -> None:
    pairer = SamplePairer(DT)
    assert pairer.add('y', ns(0), one(10.0)) == []
    ready = pairer.add('u', ns(0), one(1.0))
    assert [(s.index, s.u[0], s.y[0], s.u_held) for s in ready] == [(0, 1.0, 10.0, False)]


def test_incomplete_sample_is_released_when_a_later_one_completes() -> None:
    pairer = SamplePairer(DT)
    pairer.add('u', ns(0), one(1.0))
    pairer.add('u', ns(1), one(2.0))
    ready = pairer.add('y', ns(1), one(20.0))
    assert [(s.index, s.y is None) for s in ready] == [(0, True), (1, False)]


def test_missing_input_holds_the_previous_one_and_zero_at_first() -> None:
    pairer = SamplePairer(DT, inputs=1)
    pairer.add('y', ns(0), one(1.0))
    pairer.add('u', ns(1), one(5.0))
    pairer.add('y', ns(1), one(1.0))
    pairer.add('y', ns(2), one(1.0))
    ready = pairer.add('u', ns(3), one(7.0)) + pairer.add('y', ns(3), one(1.0))
    assert [(s.index, s.u[0], s.u_held) for s in ready] == [(2, 5.0, True), (3, 7.0, False)]
    first = SamplePairer(DT, inputs=2)
    first.add('y', ns(0), one(1.0))
    sample = (first.add('u', ns(1), np.ones(2)) + first.add('y', ns(1), one(1.0)))[0]
    assert sample.index == 0 and sample.u_held and not sample.u.any()


def test_gap_is_bridged_with_held_input_and_late_parts_are_counted() -> None:
    pairer = SamplePairer(DT)
    feed(pairer, 0, 1)
    pairer.add('u', ns(3), one(3.0))
    ready = pairer.add('y', ns(3), one(30.0))
    assert [(s.index, s.u_held, s.y is None) for s in ready] == \
        [(1, True, True), (2, True, True), (3, False, False)]
    assert pairer.add('y', ns(2), one(1.0)) == [] and pairer.late == 1


def test_too_many_pending_releases_the_oldest() -> None:
    pairer = SamplePairer(DT, max_pending=3)
    released = [s for k in range(5) for s in pairer.add('u', ns(k), one(k))]
    assert [s.index for s in released] == [0, 1]


def test_restarted_source_restarts_with_the_default_settings() -> None:
    """A plant restarted after 30 s (300 samples) sends stamps from 0 again."""
    pairer = SamplePairer(DT)
    feed(pairer, 0, 300)
    ready = feed(pairer, 0, 3)
    assert [(s.index, s.restart) for s in ready] == [(0, True), (1, False), (2, False)]
    assert pairer.restarts == 1 and pairer.late == 0


def test_long_gap_restarts() -> None:
    pairer = SamplePairer(DT, max_gap=10)
    feed(pairer, 0, 5)
    ready = feed(pairer, 100, 101)
    assert [(s.index, s.restart) for s in ready] == [(100, True)] and pairer.restarts == 1


def test_offline_runs_hold_missing_inputs_like_the_pairer() -> None:
    u = np.array([[np.nan], [2.0], [np.nan], [np.nan], [5.0]])
    np.testing.assert_array_equal(hold_missing_inputs(u)[:, 0], [0.0, 2.0, 2.0, 2.0, 5.0])
    model = LinearModel.from_matrices([[0.9]], [[1.0]], [[1.0]], dt=DT)
    y = np.ones((5, 1))
    held = run_kalman(model, [[0.1]], [[0.1]], u, y)
    filled = run_kalman(model, [[0.1]], [[0.1]], hold_missing_inputs(u), y)
    np.testing.assert_array_equal(held.x_post, filled.x_post)
