"""The fast offline paths equal the step-by-step estimators to 1e-9 (sysid.fastfilter)."""
from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from sysid import (
    butterworth_poles,
    discrete_poles,
    first_order_plus_dead_time,
    LinearModel,
    observer_poles,
    run_kalman,
    run_observer,
    simulate,
)
from sysid.estimators.base import hold_missing_inputs, run_estimator
from sysid.estimators.kalman import KalmanFilter, KalmanRun
from sysid.estimators.luenberger import LuenbergerObserver, ObserverRun
from sysid.estimators.whole_record import lti_states


def run_kalman_stepping(model: LinearModel, Q: Any, R: Any, u: Any, y: Any,
                        **kw: Any) -> KalmanRun:
    return run_estimator(KalmanFilter(model, Q, R, **kw), u, y, KalmanRun, fast=False)


def run_observer_stepping(model: LinearModel, poles: Any, u: Any, y: Any) -> ObserverRun:
    return run_estimator(LuenbergerObserver(model, poles), u, y, ObserverRun, fast=False)

# Round-off only: the vectorized pass sums in another order than the steps. 1e-9 of each
# field's largest magnitude is far above that (seen: ~1e-12) and far below any real error.
RTOL = 1e-9


def tank() -> LinearModel:
    return LinearModel.from_matrices([[0.0, -10.0], [0.0, 0.0]], [[0.02], [0.0]],
                                     [[1.0, 0.0]]).discretize(0.1)


def two_outputs() -> LinearModel:
    # Mass-spring-damper measuring position and velocity, two inputs (force, bias).
    return LinearModel.from_matrices([[0.0, 1.0], [-1.0, -1.0]], [[0.0, 0.0], [1.0, 0.2]],
                                     [[1.0, 0.0], [0.0, 1.0]], D=[[0.0, 0.0], [0.1, 0.0]]
                                     ).discretize(0.1)


def same(fast: Any, slow: Any) -> None:
    for name in fast.__dataclass_fields__:
        a, b = np.asarray(getattr(fast, name)), np.asarray(getattr(slow, name))
        assert a.shape == b.shape, name
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        scale = float(np.nanmax(np.abs(b))) if np.any(np.isfinite(b)) else 1.0
        np.testing.assert_allclose(a, b, rtol=0, atol=RTOL * scale, err_msg=name)


def record(model: LinearModel, n: int, Q: Any, R: Any, seed: int) -> tuple[Any, Any]:
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.uniform(-5, 5, size=(n // 20 + 1, model.m)), 20, axis=0)[:n]
    return u, simulate(model, u, Q, R, seed=seed).y.copy()


CASES = {
    'tank': (tank, np.diag([1e-4, 1e-7]), [[0.01]]),
    'fopdt31': (lambda: first_order_plus_dead_time(5.0, 2.0, 3.0, 0.1), [[1e-4]], [[0.16]]),
    'two_outputs': (two_outputs, np.diag([1e-3, 1e-3]), np.diag([1e-2, 4e-2])),
}


@pytest.mark.parametrize('mode', ['time_varying', 'steady_state'])
@pytest.mark.parametrize('case', sorted(CASES))
def test_run_kalman_equals_stepping(case: str, mode: str) -> None:
    make, Q, R = CASES[case]
    model = make()
    u, y = record(model, 1500, Q, R, seed=5)
    same(run_kalman(model, Q, R, u, y, mode=mode), run_kalman_stepping(model, Q, R, u, y,
                                                                        mode=mode))


@pytest.mark.parametrize('mode', ['time_varying', 'steady_state'])
@pytest.mark.parametrize('case', sorted(CASES))
def test_missing_measurements_and_held_inputs(case: str, mode: str) -> None:
    make, Q, R = CASES[case]
    model = make()
    u, y = record(model, 1500, Q, R, seed=6)
    # Single gaps, a run of 30 (the recursion restarts after its gain froze), one at the end.
    y[[0, 7, 400, 1499]] = np.nan
    y[600:630] = np.nan
    u[[3, 4, 5, 900]] = np.nan
    fast = run_kalman(model, Q, R, u, y, mode=mode)
    same(fast, run_kalman_stepping(model, Q, R, u, y, mode=mode))
    assert np.isnan(fast.innovation[600:630]).all()


def test_run_kalman_with_prior_and_x0() -> None:
    model = tank()
    Q, R = np.diag([1e-4, 1e-7]), [[0.01]]
    u, y = record(model, 800, Q, R, seed=7)
    kw = {'x0': [3.0, 0.1], 'P0': np.diag([10.0, 1e-2])}
    same(run_kalman(model, Q, R, u, y, **kw), run_kalman_stepping(model, Q, R, u, y, **kw))


@pytest.mark.parametrize('case', ['tank', 'fopdt31', 'two_outputs'])
def test_run_observer_equals_stepping(case: str) -> None:
    make, Q, R = CASES[case]
    model = make()
    if case == 'tank':
        poles = discrete_poles(butterworth_poles(2, 2.0), 0.1)
    elif case == 'fopdt31':
        poles = observer_poles(design='poles', dt=0.1, poles_real=[-0.5])
    else:
        poles = observer_poles(design='poles', dt=0.1, poles_real=[-1.0, -1.5])
    u, y = record(model, 1500, Q, R, seed=8)
    same(run_observer(model, poles, u, y), run_observer_stepping(model, poles, u, y))
    y[[2, 50, 51, 52, 1000]] = np.nan
    u[[10, 11, 700]] = np.nan
    same(run_observer(model, poles, u, y), run_observer_stepping(model, poles, u, y))


def test_lti_states_equals_the_recursion() -> None:
    rng = np.random.default_rng(1)
    F = np.array([[0.9, 0.2, 0.0], [-0.1, 0.8, 0.1], [0.0, 0.05, 0.5]])
    H = rng.standard_normal((3, 2))
    w = rng.standard_normal((1000 + 7, 2))  # not a whole number of blocks
    x0 = np.array([1.0, -2.0, 0.5])
    states = lti_states(F, H, w, x0)
    x, expect = x0, [x0]
    for row in w:
        x = F @ x + H @ row
        expect.append(x)
    np.testing.assert_allclose(states, np.array(expect), rtol=0, atol=1e-12)


def test_hold_missing_inputs_vectorized_keeps_the_node_rule() -> None:
    u = np.array([[np.nan, np.nan], [1.0, 2.0], [np.nan, np.nan], [np.nan, np.nan],
                  [3.0, 4.0], [np.nan, np.nan]])
    expect = [[0.0, 0.0], [1.0, 2.0], [1.0, 2.0], [1.0, 2.0], [3.0, 4.0], [3.0, 4.0]]
    np.testing.assert_array_equal(hold_missing_inputs(u), expect)


def test_fast_run_leaves_the_state_where_stepping_does() -> None:
    model = tank()
    Q, R = np.diag([1e-4, 1e-7]), [[0.01]]
    u, y = record(model, 300, Q, R, seed=9)
    fast, slow = KalmanFilter(model, Q, R), KalmanFilter(model, Q, R)
    run_estimator(fast, u, y, KalmanRun)
    run_estimator(slow, u, y, KalmanRun, fast=False)
    np.testing.assert_allclose(fast.x_prior, slow.x_prior, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fast.P_prior, slow.P_prior, rtol=1e-9, atol=1e-18)
