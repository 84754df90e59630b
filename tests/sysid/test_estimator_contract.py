"""The estimator contract: both estimators implement it and share the one offline runner."""
from __future__ import annotations

import numpy as np
import pytest

from sysid.errors import ConfigError, DimensionError
from sysid.estimators.base import Estimator, run_estimator, StepResult
from sysid.estimators.kalman import KalmanFilter, KalmanRun, run_kalman
from sysid.estimators.luenberger import LuenbergerObserver, ObserverRun, run_observer
from sysid.models.statespace import LinearModel

TANK = LinearModel.from_matrices([[0.0, -10.0], [0.0, 0.0]], [[0.02], [0.0]], [[1.0, 0.0]])


def _data(n: int = 50) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(4)
    u = rng.normal(size=(n, 1))
    y = rng.normal(size=(n, 1))
    y[[5, 6, 20]] = np.nan  # missing measurements
    u[[10, 11]] = np.nan    # missing inputs: held
    return u, y


def _estimators(model: LinearModel) -> list[Estimator[StepResult]]:
    return [KalmanFilter(model, 0.01 * np.eye(2), [[0.01]]),
            KalmanFilter(model, 0.01 * np.eye(2), [[0.01]], mode='steady_state'),
            LuenbergerObserver(model, [0.5, 0.6])]


def test_both_estimators_implement_the_contract() -> None:
    model = TANK.discretize(0.1)
    for est in _estimators(model):
        assert est.model is model
        step = est.step([1.0], [0.5])
        assert step.x_post.shape == (2,) and step.x_pred.shape == (2,)
        assert step.innovation.shape == (1,)
        missing = est.step([1.0], None)
        assert np.isnan(missing.innovation).all()
        np.testing.assert_array_equal(missing.x_post, step.x_pred)


def test_the_runners_are_run_estimator_and_equal_stepping_by_hand() -> None:
    model = TANK.discretize(0.1)
    u, y = _data()
    runs = [run_kalman(model, 0.01 * np.eye(2), [[0.01]], u, y),
            run_kalman(model, 0.01 * np.eye(2), [[0.01]], u, y, mode='steady_state'),
            run_observer(model, [0.5, 0.6], u, y)]
    held = u.copy()
    held[10:12] = u[9]
    for run, est in zip(runs, _estimators(model)):
        for k in range(len(u)):
            step = est.step(held[k], None if np.isnan(y[k]).all() else y[k])
            np.testing.assert_array_equal(run.x_post[k], step.x_post)
            np.testing.assert_array_equal(run.x_pred[k], step.x_pred)
            np.testing.assert_array_equal(run.innovation[k], step.innovation)
    assert isinstance(runs[0], KalmanRun) and runs[0].P_post.shape == (len(u), 2, 2)
    assert isinstance(runs[2], ObserverRun)


def test_run_estimator_checks_lengths_and_shapes() -> None:
    kf = KalmanFilter(TANK.discretize(0.1), 0.01 * np.eye(2), [[0.01]])
    with pytest.raises(DimensionError, match='u and y must have the same number of samples'):
        run_estimator(kf, np.zeros(3), np.zeros(4), KalmanRun)
    with pytest.raises(DimensionError, match=r'u must have shape \(N, 1\)'):
        run_estimator(kf, np.zeros((3, 2)), np.zeros(3), KalmanRun)
    empty = run_estimator(kf, np.zeros((0, 1)), np.zeros((0, 1)), KalmanRun)
    assert empty.x_post.shape == (0, 2) and empty.P_post.shape == (0, 2, 2)


@pytest.mark.parametrize('build', [
    lambda m: KalmanFilter(m, 0.01 * np.eye(2), [[0.01]]),
    lambda m: LuenbergerObserver(m, [0.5, 0.6]),
    lambda m: m.with_input_delay(2),
])
def test_one_discrete_model_check(build: object) -> None:
    with pytest.raises(ConfigError, match='needs a discrete model .set its sample period Ts.'):
        build(TANK)  # type: ignore[operator]
