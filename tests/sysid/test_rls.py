"""
Tests of sysid.estimators.rls: batch equivalence, tracking a step change of T, standard
deviations, the random-walk Kalman tracker, first-order conversion and the errors.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from sysid.errors import ConfigError
from sysid.estimators.guard import GuardedEstimator, GuardSettings
from sysid.estimators.rls import (
    first_order_from_arx,
    KalmanParameterTracker,
    RecursiveLeastSquares,
)
from sysid.models.fopdt import first_order_plus_dead_time, fopdt_coefficients
from sysid.sim.excitation import make_excitation
from sysid.sim.plant import PlantSimulator

DT, DELAY = 0.1, 3                  # tau = 0.3 s: three samples beyond the hold
N, CHANGE = 6000, 3000


def _fopdt_with_a_step_in_T(seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """FOPDT plant, T = 5 s and K = 2 (DC 10) up to CHANGE, then T = 10 s, K = 1 (DC 10)."""
    u = make_excitation('prbs', dt=DT, level=0.0, amplitude=1.0, period=3.0,
                        seed=4).signal(N)[:, 0]
    q = [[1e-5]]                    # process noise on the plant state (G is on x only)
    sim = PlantSimulator(first_order_plus_dead_time(5.0, 2.0, DELAY * DT, DT), q, [[1e-4]],
                         seed=seed)
    y = np.empty(N)
    for k in range(N):
        if k == CHANGE:  # the plant's parameter changes at run time; its state carries on
            sim = PlantSimulator(first_order_plus_dead_time(10.0, 1.0, DELAY * DT, DT), q,
                                 [[1e-4]], x0=sim.state, seed=seed + 1)
        y[k] = sim.step([u[k]])[1][0]
    return u, y


def _settling(T_hat: np.ndarray, T_true: float) -> int:
    """Samples after which |T_hat / T - 1| < 5 % for the rest of the record."""
    bad = np.flatnonzero(~(np.abs(T_hat / T_true - 1.0) < 0.05))
    return int(bad[-1] + 1) if bad.size else 0


def test_rls_without_forgetting_equals_batch_least_squares() -> None:
    rng = np.random.default_rng(3)
    u = rng.normal(size=800)
    y = np.zeros(800)
    for k in range(2, 800):
        y[k] = 1.5 * y[k - 1] - 0.7 * y[k - 2] + 0.5 * u[k - 2] + 0.2 * u[k - 3] \
            + 0.05 * rng.normal()
    rls = RecursiveLeastSquares(na=2, nb=2, delay=1, dt=1.0, forgetting=1.0, P0=1e10)
    for k in range(800):
        step = rls.step(u[k], y[k])
    rows = np.array([[-y[k - 1], -y[k - 2], u[k - 2], u[k - 3]] for k in range(3, 800)])
    batch, *_ = np.linalg.lstsq(rows, y[3:], rcond=None)
    # The prior P0 = 1e10 I pulls theta by about 1e-10 / (phi^T phi): far below 1e-7.
    np.testing.assert_allclose(step.x_post, batch, atol=1e-7)
    np.testing.assert_allclose(batch, [-1.5, 0.7, 0.5, 0.2], atol=0.02)


def test_rls_tracks_a_step_change_of_T_within_5_percent_in_300_samples(
        figures: list[str]) -> None:
    u, y = _fopdt_with_a_step_in_T()
    rls = RecursiveLeastSquares(na=1, nb=1, delay=DELAY, dt=DT, forgetting=0.99)
    T_hat, dc = np.full(N, np.nan), np.full(N, np.nan)
    for k in range(N):
        rls.step(u[k], y[k])
        first = rls.first_order(rls.covariance())
        if first is not None:
            T_hat[k], dc[k] = first.T, first.dc_gain
    # forgetting 0.99 (memory ~100 samples = 10 s): before the change T is within 5 %
    # from sample 1000 on; after it within 5 % of the new T = 10 s from 300 samples (30 s,
    # 3 time constants) after the change to the end of the record (measured: 229).
    settled = _settling(T_hat[CHANGE:], 10.0)
    figures.append(f'rls forgetting 0.99: within 5 % of the new T {settled} samples after '
                   f'the change; final T {T_hat[-1]:.4g} s, DC {dc[-1]:.4g}')
    assert _settling(T_hat[1000:CHANGE], 5.0) == 0
    assert _settling(T_hat[CHANGE:], 10.0) <= 300
    np.testing.assert_allclose(dc[-1], 10.0, rtol=0.05)


def test_rls_standard_deviations_match_the_spread_for_white_equation_errors() -> None:
    # Under its own assumption (white equation errors) the reported std equals the spread
    # of the estimate over time. Tolerance 30 %: the spread of a forgetting-0.99 estimate
    # over 4500 samples has about 45 independent windows, a 10 % standard error.
    rng = np.random.default_rng(8)
    u = make_excitation('prbs', dt=DT, amplitude=1.0, period=3.0, seed=2).signal(N)[:, 0]
    y = np.zeros(N)
    for k in range(DELAY + 1, N):
        y[k] = 0.98 * y[k - 1] + 0.04 * u[k - 1 - DELAY] + 0.014 * rng.normal()
    rls = RecursiveLeastSquares(na=1, nb=1, delay=DELAY, dt=DT, forgetting=0.99)
    theta, std = [], []
    for k in range(N):
        step = rls.step(u[k], y[k])
        theta.append(step.x_post)
        std.append(step.std)
    spread = np.std(np.array(theta)[1500:], axis=0)
    np.testing.assert_allclose(np.mean(np.array(std)[1500:], axis=0), spread, rtol=0.3)
    # The lambda-weighted variance has about (1 + lambda) / (1 - lambda) = 200 effective
    # samples: a 10 % relative standard error, so 30 % is three of them.
    assert rls.sigma2 == pytest.approx(0.014 ** 2, rel=0.3)


def test_random_walk_tracker_follows_the_step_change(figures: list[str]) -> None:
    u, y = _fopdt_with_a_step_in_T()
    tracker = KalmanParameterTracker(na=1, nb=1, delay=DELAY, dt=DT, q=3e-9, r=2e-4)
    T_hat = np.full(N, np.nan)
    for k in range(N):
        tracker.step(u[k], y[k])
        first = tracker.first_order(tracker.covariance())
        if first is not None:
            T_hat[k] = first.T
    # q = 3e-9 per sample and parameter (tuned: 1e-8 lets noise move T by 5 %, 1e-9 is
    # slower): slower than forgetting 0.99 but smoother; within 5 % of the new T from
    # 1200 samples after the change on (measured: 1025).
    figures.append(f'random-walk tracker q = 3e-9: within 5 % '
                   f'{_settling(T_hat[CHANGE:], 10.0)} samples after the change')
    assert _settling(T_hat[1000:CHANGE], 5.0) == 0
    assert _settling(T_hat[CHANGE:], 10.0) <= 1200


def test_first_order_from_arx_inverts_the_sampled_model() -> None:
    a, b1, _, d = fopdt_coefficients(4.0, 0.5, 0.2, 0.1)
    first = first_order_from_arx(np.array([-a, b1]), np.diag([1e-8, 1e-8]), 0.1, d)
    assert first is not None
    assert (first.T, first.K, first.dc_gain, first.tau) == pytest.approx((4.0, 0.5, 2.0, 0.2))
    # Delta method against a finite difference of T in a1.
    eps = 1e-7
    T2 = first_order_from_arx(np.array([-a + eps, b1]), np.zeros((2, 2)), 0.1, d)
    assert T2 is not None
    assert first.T_std == pytest.approx(abs(T2.T - first.T) / eps * 1e-4, rel=1e-4)
    assert first_order_from_arx(np.array([0.2, 1.0]), np.eye(2), 0.1, 0) is None  # pole < 0
    assert math.isfinite(first.K_std)


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ConfigError, match=r'forgetting must be in \(0, 1\]'):
        RecursiveLeastSquares(forgetting=1.5)
    with pytest.raises(ConfigError, match='order.na'):
        RecursiveLeastSquares(na=0)
    with pytest.raises(ConfigError, match='delay'):
        RecursiveLeastSquares(delay=-1)
    rls = RecursiveLeastSquares()
    with pytest.raises(ConfigError, match='forgetting'):
        rls.set_forgetting(0.0)
    assert not rls.step(1.0, None).updated


@pytest.mark.parametrize('estimator', [
    RecursiveLeastSquares(na=1, nb=1, delay=DELAY, dt=DT, forgetting=0.99),
    KalmanParameterTracker(na=1, nb=1, delay=DELAY, dt=DT, q=1e-6, r=3e-4)],
    ids=['rls', 'kalman_tracker'])
def test_one_measurement_far_beyond_the_datas_scale_is_refused(estimator: Any) -> None:
    # Issue 25, item 6: one y of 1e60 (below the 1e100 magnitude bound) put a1 at -7e41
    # and T, K at NaN for every later sample. An estimator without a model has no scale
    # of its own: the guard bounds its values by the data's, 1e6 times the largest used
    # so far; the 1e60 is refused as a node refuses it (counted), the run goes on.
    u, y = _fopdt_with_a_step_in_T()
    y = y.copy()
    y[1000] = 1e60
    guarded = GuardedEstimator(estimator, lambda: estimator, GuardSettings())
    for k in range(CHANGE):
        uk, yk = np.array([u[k]]), np.array([y[k]])
        refused = guarded.check_value('u', uk) or guarded.check_value('y', yk)
        result = guarded.step(uk, None if refused else yk)
        if k == 1000:
            assert refused and 'beyond 1e+06 times the largest so far' in refused
    assert guarded.counts['rejected_magnitude'] == 1 and guarded.counts['gated'] == 0
    first = first_order_from_arx(result.result.x_post, result.result.P_post, DT, DELAY)
    assert first is not None and abs(first.T - 5.0) < 0.25 and abs(first.K - 2.0) < 0.1
