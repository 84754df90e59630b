"""
The estimator guard: magnitude limits, numerical failures, innovation gating, start checks.

The figures of issue 8 are reproduced: the water tank's Kalman filter (config/kalman.yaml,
level 1) given one measurement 1000 sigma off (y = 101 at sample 40) jumps to 14.6 without
the gate and stays at 1 with it; two measurements of +-1.7e308 no longer raise.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from sysid import first_order_plus_dead_time, LinearModel
from sysid.errors import ConfigError
from sysid.estimators.guard import (
    check_start,
    gate_threshold,
    GuardedEstimator,
    GuardSettings,
    value_limit,
)
from sysid.estimators.kalman import KalmanFilter
from sysid.estimators.luenberger import LuenbergerObserver
from sysid.io.config import guard_settings_from_params, kalman_from_params, load_params
from sysid.models.statespace import MAX_STATES, observability_rank, require_observable

from support import REPO

U0 = np.array([0.0])


def _tank_params(**extra: Any) -> dict[str, Any]:
    params = load_params(REPO / 'config' / 'kalman.yaml', 'kalman')
    params['x0'] = [1.0, 0.0]
    params.update(extra)
    return params


def _guarded(**extra: Any) -> GuardedEstimator[KalmanFilter]:
    params = _tank_params(**extra)
    return GuardedEstimator(kalman_from_params(params), lambda: kalman_from_params(params),
                            guard_settings_from_params(params))


def test_default_gate_is_the_chi_square_quantile() -> None:
    assert gate_threshold(1e-6, 1) == pytest.approx(23.928, abs=1e-3)
    assert gate_threshold(0.0, 1) == np.inf
    with pytest.raises(ConfigError, match='gating.false_alarm must be a probability'):
        GuardSettings(gate_false_alarm=1.0)
    with pytest.raises(ConfigError, match='gating.reinit_after must be an integer >= 1'):
        GuardSettings(reinit_after=0)


def test_a_1000_sigma_measurement_is_gated_not_followed() -> None:
    """Issue 8: y = 101 at sample 40 moved the level from 1 to 14.6; gated it stays at 1."""
    ungated, gated = _guarded(**{'gating.false_alarm': 0.0}), _guarded()
    for k in range(60):
        y = np.array([101.0 if k == 40 else 1.0])  # sqrt(R) = 0.1: 1000 sigma
        free, kept = ungated.step(U0, y), gated.step(U0, y)
        if k == 40:
            assert free.result.x_post[0] == pytest.approx(14.62, abs=0.01)
            assert kept.event == 'gated' and not kept.corrected
            assert 'NIS' in (kept.message or '')
            assert abs(kept.result.x_post[0] - 1.0) < 0.01
    assert gated.counts['gated'] == 1 and ungated.counts['gated'] == 0


def test_gated_sample_is_the_prediction_through_it() -> None:
    """A gated measurement leaves the filter exactly as a missing one would."""
    guarded, reference = _guarded(), kalman_from_params(_tank_params())
    for k in range(30):
        y = np.array([50.0 if k == 20 else 1.0])
        got = guarded.step(U0, y).result
        want = reference.step(U0, None if k == 20 else y)
        np.testing.assert_array_equal(got.x_post, want.x_post)
        np.testing.assert_array_equal(got.P_post, want.P_post)


def test_extreme_finite_measurements_do_not_crash_the_filter() -> None:
    """Issue 8: +1.7e308 then -1.7e308 made scipy.linalg.solve raise inside kalman."""
    guarded = _guarded(**{'gating.false_alarm': 0.0})
    for y in (1.7e308, -1.7e308):
        step = guarded.step(U0, np.array([y]))
        assert step.event == 'numerical_failure' and not step.corrected
        assert np.all(np.isfinite(step.result.x_post))
    assert guarded.counts['numerical_failures'] == 2
    assert guarded.check_value('y', np.array([1.7e308])) is not None
    assert guarded.check_value('y', np.array([1e99])) is None
    assert guarded.counts['rejected_magnitude'] == 1
    after = guarded.step(U0, np.array([1.0]))
    assert after.corrected and abs(after.result.x_post[0] - 1.0) < 0.1


def test_the_observer_is_guarded_too() -> None:
    """Issue 8: the observer given the same values went NaN forever."""
    tank = kalman_from_params(_tank_params()).model
    observer = LuenbergerObserver(tank, [0.5, 0.6], x0=[1.0, 0.0])
    guarded = GuardedEstimator(observer, lambda: LuenbergerObserver(tank, [0.5, 0.6]))
    for y in (1.7e308, -1.7e308, 1.0):
        step = guarded.step(U0, np.array([y]))
        assert np.all(np.isfinite(step.result.x_post))
    assert guarded.counts['numerical_failures'] == 2 and step.corrected


def test_a_filter_that_gates_everything_reinitializes_and_says_so() -> None:
    guarded = _guarded(**{'gating.reinit_after': 5})
    for _ in range(20):
        guarded.step(U0, np.array([1.0]))
    events = [guarded.step(U0, np.array([30.0])) for _ in range(40)]  # the level jumped
    kinds = [e.event for e in events]
    assert kinds[:4] == ['gated'] * 4 and kinds[4] == 'reinitialized'
    assert 're-initialized' in (events[4].message or '')
    assert guarded.counts == {'numerical_failures': 0, 'gated': 4, 'reinitializations': 1,
                              'rejected_magnitude': 0}
    assert abs(events[-1].result.x_post[0] - 30.0) < 0.5


def test_start_checks_refuse_extreme_values_with_the_numbers() -> None:
    with pytest.raises(ConfigError, match=r'x0 has an entry of magnitude 1e\+300'):
        check_start(kalman_from_params(_tank_params(x0=[1e300, 0.0])), 'kalman')
    with pytest.raises(ConfigError, match=r'P0 has a standard deviation of 1e\+150'):
        check_start(kalman_from_params(_tank_params(P0=[1e300, 0.0, 0.0, 1.0])), 'kalman')
    tank = kalman_from_params(_tank_params()).model
    assert value_limit(tank) == pytest.approx(1e100 / max(1.0, np.max(np.abs(tank.A))))
    with pytest.raises(ConfigError, match=f'at most {MAX_STATES} are supported'):
        first_order_plus_dead_time(5.0, 2.0, 100.0, 0.01)  # 10001 states


def test_huge_delays_are_refused_before_allocating() -> None:
    """Issue 8: tau 1e9 ('array is too big') and input_delay 1e6 (728 TiB) crashed."""
    with pytest.raises(ConfigError, match=r'gives 10000000001 states .* at most 5000'):
        first_order_plus_dead_time(5.0, 2.0, 1.0e9, 0.1)
    with pytest.raises(ConfigError, match='not a finite number of samples'):
        first_order_plus_dead_time(5.0, 2.0, 1.0e308, 1e-10)
    model = first_order_plus_dead_time(5.0, 2.0, 100.0, 0.1)  # 1001 states
    with pytest.raises(ConfigError, match=r'on 1001 states needs about 6.02e\+09 floating'):
        check_start(KalmanFilter(model, [[1e-4]], [[0.16]]), 'kalman')
    check_start(KalmanFilter(model, [[1e-4]], [[0.16]], mode='steady_state'), 'kalman')


def test_observability_accepts_observable_models() -> None:
    """Issue 8: tau = 3.001 at Ts = 0.1 and a 200-state chain were refused."""
    fopdt = first_order_plus_dead_time(5.0, 2.0, 3.001, 0.1)
    assert fopdt.n == 32 and fopdt.is_observable()
    KalmanFilter(fopdt, [[1e-4]], [[0.16]])
    n = 200
    chain = np.diag(np.full(n - 1, 0.5), -1) + 0.9 * np.eye(n)
    last = np.zeros((1, n))
    last[0, -1] = 1.0
    assert observability_rank(chain, last) == n
    model = LinearModel.from_matrices(chain, np.eye(n)[:, :1], last, dt=0.1)
    KalmanFilter(model, np.eye(n) * 1e-4, [[0.01]])
    first = np.zeros((1, n))
    first[0, 0] = 1.0  # the first state sees nothing downstream of it
    assert observability_rank(chain, first) == 1
    with pytest.raises(ConfigError, match=r'rank 1 < n = 200'):
        require_observable(chain, first, 'Kalman filter')


class _Scalar:
    """An estimator of the contract whose model has no matrices (as a nonlinear one)."""

    class _Model:
        n, p, dt = 1, 1, 0.1

    model = _Model()

    def __init__(self) -> None:
        self.x = np.zeros(1)

    @property
    def x_prior(self) -> np.ndarray:
        return self.x.copy()

    def step(self, u: Any, y: Any) -> Any:
        from types import SimpleNamespace  # noqa: PLC0415 - this helper only
        x_post = self.x if y is None else 0.5 * (self.x + np.asarray(y, dtype=float))
        self.x = x_post * np.exp(float(np.asarray(u)[0]))  # overflows for large u
        return SimpleNamespace(x_post=x_post, x_pred=self.x.copy(), innovation=np.zeros(1))


def test_the_guard_needs_only_the_contract() -> None:
    """Estimators whose model is not linear (EKF, UKF, RLS) go through the same guard."""
    check_start(_Scalar(), 'ekf')
    guarded = GuardedEstimator(_Scalar(), _Scalar)
    assert guarded.limit == 1e100 and guarded.threshold == pytest.approx(23.928, abs=1e-3)
    assert guarded.step(np.zeros(1), np.array([2.0])).corrected
    failed = guarded.step(np.array([1e3]), np.array([2.0]))  # exp(1000) overflows
    assert failed.event in ('numerical_failure', 'reinitialized')
    assert np.all(np.isfinite(guarded.estimator.x)) and guarded.counts['numerical_failures'] >= 1


def _state(estimator: Any) -> dict[str, list[Any]]:
    """Every attribute but the data update's cache, flattened, its arrays copied."""
    return {key: [item.copy() if isinstance(item, np.ndarray) else item
                  for item in _flatten(value)]
            for key, value in vars(estimator).items() if key != '_update'}


def _assert_same_state(got: dict[str, list[Any]], want: dict[str, list[Any]]) -> None:
    assert got.keys() == want.keys()
    for key in want:
        assert len(got[key]) == len(want[key]), key
        for a, b in zip(got[key], want[key]):
            if isinstance(b, np.ndarray):
                np.testing.assert_array_equal(a, b, err_msg=key)
            else:
                assert a is b or a == b, key


def _flatten(value: Any) -> list[Any]:
    if isinstance(value, tuple):
        return [item for part in value for item in _flatten(part)]
    return [value]


@pytest.mark.parametrize('make', [
    lambda: kalman_from_params(_tank_params()),
    lambda: kalman_from_params(_tank_params(mode='steady_state')),
    lambda: LuenbergerObserver(kalman_from_params(_tank_params()).model, [0.5, 0.6])],
    ids=['kalman time-varying', 'kalman steady-state', 'observer'])
def test_restoring_a_snapshot_undoes_every_change_of_a_step(make: Any) -> None:
    """The filters' own snapshots hold all a step changes: P converging, prepared, frozen."""
    estimator = make()
    prepare = getattr(estimator, 'prepare', lambda: None)
    # The time-varying covariances freeze at sample 451; the missing measurement at 550
    # thaws them.
    for k in range(600):
        y = None if k in (5, 550) else np.array([1.0 + 0.01 * k])
        before, state = _state(estimator), estimator.snapshot()
        estimator.step(U0, y)
        prepare()
        estimator.restore(state)
        _assert_same_state(_state(estimator), before)
        estimator.step(U0, y)
        prepare()
