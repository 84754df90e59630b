"""
Steps begun before their input: correct with y_k now, predict once u_k is known.

Without feedthrough x(k|k) does not depend on u_k, so a node publishes it when the
measurement comes and finishes the step (x(k+1|k)) when the input does. These tests hold
the two halves to one whole step bit for bit: the filters, the guard (gating,
re-initialization, a prediction that fails) and the stamped estimator with its pairer fed
in arrival order, against the offline run_stamped.
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np
import pytest

from sysid import (
    continuous_model_from_params,
    first_order_plus_dead_time,
    KalmanFilter,
    LinearModel,
    run_stamped,
    StampedEstimator,
    StampPairer,
    Timing,
)
from sysid.estimators.guard import GuardedEstimator, GuardedStep, GuardSettings
from sysid.estimators.luenberger import LuenbergerObserver
from sysid.estimators.stamped import StampedRun
from sysid.io.config import kalman_from_params, load_params, timing_from_params
from sysid.timebase import to_ns

from support import REPO

TS = 0.1
START = 1_765_000_000_123_456_789
FIELDS = ('x_post', 'x_pred', 'innovation', 'P_post', 'P_pred', 'S', 'nis')


def _tank_params(**extra: Any) -> dict[str, Any]:
    params = load_params(REPO / 'config' / 'kalman.yaml', 'kalman')
    params.update(extra)
    return params


def _two_outputs() -> KalmanFilter:
    model = LinearModel.from_matrices([[0.9, 0.1], [0.0, 0.8]], [[0.1], [0.2]],
                                      [[1.0, 0.0], [0.0, 1.0]], dt=TS)
    return KalmanFilter(model, np.eye(2) * 1e-3, np.eye(2) * 0.01)


def _fopdt() -> KalmanFilter:
    model = first_order_plus_dead_time(5.0, 2.0, 3.0, 0.1)  # 31 states, 30 of them delay
    return KalmanFilter(model, np.eye(1) * 1e-4, np.eye(1) * 0.01)


FILTERS: dict[str, Callable[[], Any]] = {
    'kalman time-varying': lambda: kalman_from_params(_tank_params()),
    'kalman steady-state': lambda: kalman_from_params(_tank_params(mode='steady_state')),
    'observer': lambda: LuenbergerObserver(kalman_from_params(_tank_params()).model,
                                           [0.5, 0.6]),
    'kalman 2 outputs': _two_outputs,
    'kalman FOPDT 31 states': _fopdt,
}


def _same(got: Any, want: Any) -> None:
    for name in FIELDS:
        if hasattr(want, name):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name),
                                          err_msg=name)


@pytest.mark.parametrize('make', FILTERS.values(), ids=FILTERS.keys())
def test_a_step_begun_without_its_input_equals_one_step_with_it(make: Any) -> None:
    whole, halves = make(), make()
    rng = np.random.default_rng(7)
    p = whole.model.p
    for k in range(600):  # the time-varying covariances converge and freeze on the way
        u = rng.normal(0.0, 1.0, whole.model.m)
        y = None if k % 50 == 3 else rng.normal(0.5, 0.2, p)
        want = whole.step(u, y)
        begun = halves.step(None, y)
        assert begun.x_pred is None
        np.testing.assert_array_equal(begun.x_post, want.x_post)
        x_pred = halves.finish(u)
        np.testing.assert_array_equal(x_pred, want.x_pred)
        for prepare in (getattr(whole, 'prepare', None), getattr(halves, 'prepare', None)):
            if prepare is not None:
                prepare()
        np.testing.assert_array_equal(halves.x_prior, whole.x_prior)


def test_a_step_without_its_input_needs_no_feedthrough_and_comes_one_at_a_time() -> None:
    with_d = KalmanFilter(LinearModel.from_matrices([[0.5]], [[1.0]], [[1.0]], [[0.3]], dt=TS),
                          np.eye(1), np.eye(1))
    assert not with_d.defers_input
    with pytest.raises(ValueError, match=r'without feedthrough \(D = 0\)'):
        with_d.step(None, np.array([1.0]))
    kf = kalman_from_params(_tank_params())
    assert kf.defers_input
    with pytest.raises(RuntimeError, match='no step waits for its input'):
        kf.finish(np.zeros(1))
    kf.step(None, np.array([1.0]))
    with pytest.raises(RuntimeError, match='finish'):
        kf.step(np.zeros(1), np.array([1.0]))


def _guarded(**extra: Any) -> GuardedEstimator[KalmanFilter]:
    params = _tank_params(x0=[1.0, 0.0], **extra)
    return GuardedEstimator(kalman_from_params(params), lambda: kalman_from_params(params),
                            GuardSettings(gate_false_alarm=1e-6, reinit_after=5))


def _same_step(got: GuardedStep, want: GuardedStep) -> None:
    assert (got.corrected, got.event) == (want.corrected, want.event)
    assert (got.result is None) == (want.result is None)
    if want.result is not None:
        _same(got.result, want.result)


def test_the_guard_decides_a_begun_step_as_one_step() -> None:
    """Gated outliers, a run that re-initializes, a prediction that fails: the same."""
    whole, halves = _guarded(), _guarded()
    events: list[tuple[int, str | None]] = []
    for k in range(120):
        y = np.array([101.0 if k in (40, 41) or 70 <= k < 80 else 1.0 + 0.001 * k])
        u = np.array([1e300 if k in (74, 100) else 0.5])  # x_pred beyond the guard's limit
        want = whole.step(u, y)
        halves.begin(y)
        got = halves.finish(u)
        _same_step(got, want)
        events.append((k, want.event))
    # 74: the fifth gated in a row re-initializes, and its input makes x_pred overflow.
    assert [e for e in events if e[1]] == [(40, 'gated'), (41, 'gated')] + \
        [(k, 'gated') for k in range(70, 74)] + [(74, 'reinitialized'), (100, 'reinitialized')]
    assert halves.counts == whole.counts == {'numerical_failures': 4, 'gated': 6,
                                             'reinitializations': 2, 'rejected_magnitude': 0}


def test_abandoning_a_begun_step_gives_the_state_before_it_back() -> None:
    guarded = _guarded()
    for _ in range(5):
        guarded.step(np.array([0.5]), np.array([1.0]))
    before = guarded.estimator.x_prior, guarded.estimator.P_prior
    guarded.begin(np.array([1.2]))
    assert guarded.begun
    guarded.abandon()
    assert not guarded.begun
    np.testing.assert_array_equal(guarded.estimator.x_prior, before[0])
    np.testing.assert_array_equal(guarded.estimator.P_prior, before[1])


def test_the_pairer_begins_only_the_next_step_and_then_counts_earlier_ones_late() -> None:
    pairer = StampPairer(Timing(TS, grid=False), inputs=1)
    assert pairer.add_measurement(START, np.array([1.0])) == []
    assert pairer.begin() is None  # the first of a run: nothing to predict from yet
    pairer.add_input(START, np.array([0.0]))
    assert pairer.begin() is None  # none waiting
    t1, t2, t3 = (START + k * to_ns(TS) for k in (1, 2, 3))
    assert pairer.add_measurement(t1, np.array([1.5])) == []
    pairer.add_measurement(t2, np.array([2.5]))
    begun = pairer.begin()
    assert begun is not None and begun[0] == t1 and begun[1].tolist() == [1.5] and \
        begun[2] == to_ns(TS)
    assert pairer.begin() is None  # one at a time: t2 needs t1's prediction
    assert pairer.add_measurement(t1 - to_ns(TS / 2), np.array([1.0])) == []
    assert pairer.late == 1  # its step could not come before the begun one
    ready = pairer.add_input(t1, np.array([2.0]))
    assert [(s.stamp_ns, s.u.tolist()) for s in ready] == [(t1, [2.0])]
    assert pairer.begin()[0] == t2  # type: ignore[index]
    pairer.add_measurement(t3, np.array([1.0]))
    assert pairer.begin() is None


def _live(make: Callable[[], Any], timing: Timing, continuous: LinearModel | None,
          events: list[tuple[int, str, Any]]) -> tuple[dict[int, Any], int]:
    """What a node publishes, per stamp: events in arrival order, steps begun on arrival."""
    runner = StampedEstimator(make, timing, continuous)
    pairer = StampPairer(timing, runner.estimator.model.m)
    published: dict[int, Any] = {}
    begun = 0

    def finish(samples: list[Any]) -> None:
        for sample in samples:
            early = runner.begun_ns == sample.stamp_ns
            result = runner.step(sample).result
            if early:  # x(k|k) was taken from the begin
                np.testing.assert_array_equal(result.x_post, published[sample.stamp_ns].x_post)
            published[sample.stamp_ns] = result

    for stamp, part, values in events:
        finish(pairer.add_input(stamp, values) if part == 'u' else
               pairer.add_measurement(stamp, values))
        next_one = pairer.begin()
        if next_one is not None:
            published[next_one[0]] = runner.begin(*next_one).result
            begun += 1
    finish(pairer.flush())
    return published, begun


def _events(stamps: list[int], seed: int, lost_inputs: set[int]) -> list[tuple[int, str, Any]]:
    """Each measurement before its input (a plant read, then a controller's command)."""
    rng = np.random.default_rng(seed)
    events: list[tuple[int, str, Any]] = []
    for k, stamp in enumerate(stamps):
        events.append((stamp, 'y', rng.normal(1.0, 0.1, 1)))
        if k not in lost_inputs:
            events.append((stamp, 'u', rng.normal(0.0, 2.0, 1)))
    return events


def _offline(make: Callable[[], Any], timing: Timing, continuous: LinearModel | None,
             events: list[tuple[int, str, Any]]) -> StampedRun:
    u = [(t, v) for t, part, v in events if part == 'u']
    y = [(t, v) for t, part, v in events if part == 'y']
    return run_stamped(make, timing, continuous, [t for t, _ in u], np.array([v for _, v in u]),
                       [t for t, _ in y], np.array([v for _, v in y]))


@pytest.mark.parametrize('grid', [False, True],
                         ids=['tank, real intervals', 'FOPDT 31 states, Ts grid'])
def test_steps_begun_on_arrival_give_the_offline_numbers_bit_for_bit(grid: bool) -> None:
    params = load_params(REPO / 'config' / 'kalman_fopdt.yaml', 'kalman') if grid else \
        _tank_params()
    make = lambda: kalman_from_params(params)  # noqa: E731
    model = make().model
    timing = timing_from_params(params, model)
    assert timing.grid == grid
    continuous = continuous_model_from_params(params)
    rng = np.random.default_rng(11)
    jitter = 0.0 if grid else 0.2
    stamps = [START + to_ns(k * TS + rng.uniform(-jitter, jitter) * TS) for k in range(300)]
    del stamps[120:123]  # a gap of three samples
    events = _events(stamps, seed=12, lost_inputs={50, 51, 200})
    published, begun = _live(make, timing, continuous, events)
    offline = _offline(make, timing, continuous, events)
    assert begun >= 250
    stamps_live = sorted(published)
    assert stamps_live == offline.stamp_ns.tolist()
    for name in ('x_post', 'x_pred', 'P_post', 'innovation'):
        got = np.array([getattr(published[t], name) for t in stamps_live])
        np.testing.assert_array_equal(got, offline.fields[name], err_msg=name)
