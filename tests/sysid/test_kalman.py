"""Tests of sysid.kalman: course reference gains, consistency, FOPDT preset, validation."""
from __future__ import annotations

import control
import numpy as np
import pytest
from scipy import stats
import scipy.linalg

from sysid.design.kalman_gains import continuous_kalman_gain, filter_gain, predictor_gain
from sysid.errors import ConfigError, DimensionError
from sysid.estimators.kalman import kalman_schedule, KalmanFilter, run_kalman
from sysid.estimators.whole_record import FROZEN
from sysid.models.fopdt import first_order_plus_dead_time
from sysid.models.statespace import LinearModel
from sysid.sim.excitation import make_excitation
from sysid.sim.plant import simulate

MSD_A = [[0.0, 1.0], [-1.0, -1.0]]
MSD_B = [[0.0], [1.0]]
MSD_C = [[1.0, 0.0]]
TANK_Q = np.diag([1e-4, 1e-5])   # level noise and outflow random walk: both states matter
TANK_R = np.array([[1e-3]])


def msd() -> LinearModel:
    return LinearModel.from_matrices(MSD_A, MSD_B, MSD_C).discretize(0.1)


def tank() -> LinearModel:
    return LinearModel.from_matrices([[0.0, -10.0], [0.0, 0.0]], [[0.02], [0.0]],
                                     [[1.0, 0.0]]).discretize(0.1)


def fopdt() -> LinearModel:
    return first_order_plus_dead_time(5.0, 2.0, 3.0, 0.1)


# -- course reference numbers (design.md), G = I, Q = 0.01 I, R = 0.01 ----------------------

def test_predictor_gain_reference_msd() -> None:
    L, P = predictor_gain(msd(), 0.01 * np.eye(2), [[0.01]])
    # rtol 1e-4 is tighter than the 4 significant digits the course prints.
    np.testing.assert_allclose(L[:, 0], [0.64435, 0.10759], rtol=1e-4)
    np.testing.assert_allclose(P, P.T, atol=0)


def test_continuous_kalman_gain_reference_msd() -> None:
    L, P = continuous_kalman_gain(MSD_A, np.eye(2), MSD_C, 0.01 * np.eye(2), [[0.01]])
    np.testing.assert_allclose(L[:, 0], [0.86121, -0.12916], rtol=1e-4)
    # Continuous Riccati residual A P + P A^T - P C^T R^-1 C P + Q = 0.
    A, C = np.array(MSD_A), np.array(MSD_C)
    resid = A @ P + P @ A.T - P @ C.T @ C @ P / 0.01 + 0.01 * np.eye(2)
    assert np.max(np.abs(resid)) < 1e-12


def test_filter_gain_is_consistent_with_predictor_gain() -> None:
    model = msd()
    L, P_dlqe = predictor_gain(model, 0.01 * np.eye(2), [[0.01]])
    M, P_prior, P_post = filter_gain(model, 0.01 * np.eye(2), [[0.01]])
    np.testing.assert_allclose(model.A @ M, L, rtol=1e-9)          # L = A M
    np.testing.assert_allclose(P_prior, P_dlqe, rtol=1e-9)
    np.testing.assert_allclose(P_post, (np.eye(2) - M @ model.C) @ P_prior, atol=1e-14)
    np.testing.assert_allclose(model.A @ P_post @ model.A.T + 0.01 * np.eye(2), P_prior,
                               atol=1e-14)                          # the time update closes


# -- consistency on the tank ----------------------------------------------------------------

N_SAMPLES, BURN_IN, NEES_STRIDE = 10_000, 1_000, 20


def _relative_se_of_variance(F: np.ndarray, P: np.ndarray, count: int) -> np.ndarray:
    """
    Relative standard error of each diagonal sample variance of a stationary Gauss-Markov
    error e(k+1) = F e(k) + noise with covariance P: sqrt(2/count * sum_j rho_j^2) over all
    lags j (Bartlett), rho_j = (F^j P)_ii / P_ii.
    """
    total, Fj = np.ones(P.shape[0]), np.eye(P.shape[0])
    for _ in range(1, 2000):
        Fj = F @ Fj
        total += 2 * (np.diag(Fj @ P) / np.diag(P)) ** 2
    return np.sqrt(2.0 * total / count)


@pytest.mark.parametrize('mode', ['time_varying', 'steady_state'])
def test_tank_filter_is_consistent(mode: str) -> None:
    model = tank()
    u = make_excitation('prbs', dt=0.1, level=0.0, amplitude=1.0, period=2.0).signal(N_SAMPLES)
    truth = simulate(model, u, TANK_Q, TANK_R, x0=[0.2, 0.0], seed=20261213)
    run = run_kalman(model, TANK_Q, TANK_R, u, truth.y, mode=mode)
    M, _, P_post = filter_gain(model, TANK_Q, TANK_R)
    err = (truth.x - run.x_post)[BURN_IN:]
    # Why 10 % is not flaky: the posterior error is the Gauss-Markov process
    # e(k+1) = (I - M C) A e(k) + ..., so its sample variance over 9000 correlated samples
    # has a relative standard error sqrt(2/N sum_j rho_j^2); it is computed here (2.4 % for
    # the level, 3.1 % for the outflow), so 10 % is more than 3 standard errors.
    rse = _relative_se_of_variance((np.eye(2) - M @ model.C) @ model.A, P_post, len(err))
    assert np.all(3 * rse < 0.10)
    np.testing.assert_allclose(np.diag(np.cov(err.T)), np.diag(P_post), rtol=0.10)
    if mode == 'time_varying':  # after the burn-in the Riccati recursion has converged
        np.testing.assert_allclose(run.P_post[BURN_IN:], np.broadcast_to(
            P_post, run.P_post[BURN_IN:].shape), rtol=1e-8)
    # NEES: the 95 % chi-square interval assumes independent terms, and successive errors
    # are correlated (|eig(F)| = 0.76 per sample), so use every 20th sample: the lag-20
    # correlation of the error is 0.76^20 < 0.005, and NEES correlates with its square.
    nees = np.einsum('ki,kij,kj->k', err, np.linalg.inv(run.P_post[BURN_IN:]), err)
    thin = nees[::NEES_STRIDE]
    dof = thin.size * model.n
    low, high = stats.chi2.ppf([0.025, 0.975], dof) / thin.size
    assert low < thin.mean() < high, (low, thin.mean(), high, nees.mean())


def test_nis_is_chi_square_with_p_dof() -> None:
    model = tank()
    u = np.zeros((5000, 1))
    truth = simulate(model, u, TANK_Q, TANK_R, seed=5)
    run = run_kalman(model, TANK_Q, TANK_R, u, truth.y, mode='steady_state')
    # Innovations of the optimal filter are white, so the 5000 NIS terms are independent.
    low, high = stats.chi2.ppf([0.025, 0.975], 5000) / 5000
    assert low < run.nis.mean() < high


# -- the FOPDT preset (31 states) -----------------------------------------------------------

def test_fopdt_gains_solve_the_riccati_equation() -> None:
    model = fopdt()
    assert model.n == 31
    Q, R = np.array([[1e-3]]), np.array([[1e-2]])
    M, P, P_post = filter_gain(model, Q, R)
    A, C, G = model.A, model.C, model.G
    S = C @ P @ C.T + R
    dare = A @ P @ A.T - A @ P @ C.T @ np.linalg.solve(S, C @ P @ A.T) + G @ Q @ G.T - P
    assert np.max(np.abs(dare)) < 1e-12 * max(1.0, np.max(np.abs(P)))
    L, P_dlqe = predictor_gain(model, Q, R)
    np.testing.assert_allclose(L, A @ M, atol=1e-10)
    np.testing.assert_allclose(P_dlqe, P, atol=1e-10)
    # Delay states are known from past inputs, so the filter never corrects them.
    np.testing.assert_allclose(M[1:], 0.0, atol=1e-12)
    assert np.max(np.abs(np.linalg.eigvals(A - L @ C))) < 1.0


@pytest.mark.parametrize('mode', ['time_varying', 'steady_state'])
def test_fopdt_run_kalman_equals_stepping_by_hand(mode: str) -> None:
    model = fopdt()
    Q, R = [[1e-3]], [[1e-2]]
    u = make_excitation('updown', dt=0.1, level=0.0, amplitude=1.0, period=20.0).signal(600)
    truth = simulate(model, u, Q, R, seed=9)
    y = truth.y
    run = run_kalman(model, Q, R, u, y, mode=mode)
    kf = KalmanFilter(model, Q, R, mode=mode)
    # run_kalman computes the covariances first and filters the record in one vectorized
    # pass (sysid.fastfilter): the same numbers up to round-off, 1e-9 of the signal scale.
    scale = float(np.max(np.abs(run.x_post)))
    for k in range(len(u)):
        step = kf.step(u[k], y[k])
        np.testing.assert_allclose(step.x_post, run.x_post[k], rtol=1e-9, atol=1e-9 * scale)
        np.testing.assert_allclose(step.P_post, run.P_post[k], rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(step.x_pred, run.x_pred[k], rtol=1e-9, atol=1e-9 * scale)
        np.testing.assert_allclose(step.innovation, run.innovation[k], rtol=1e-9,
                                   atol=1e-9 * scale)
        assert step.nis == pytest.approx(run.nis[k], rel=1e-9, abs=1e-9)
    assert run.x_post.shape == (600, 31) and run.P_post.shape == (600, 31, 31)
    # The estimate tracks the plant state through the 3 s delay: over the last 300 samples
    # its RMS error is close to the steady sqrt(P(k|k)); 1.3 leaves room for the ~10 %
    # sampling spread of an RMS over 300 correlated samples.
    _, _, P_post = filter_gain(model, Q, R)
    rms = np.sqrt(np.mean((truth.x[300:, 0] - run.x_post[300:, 0]) ** 2))
    assert rms < 1.3 * np.sqrt(P_post[0, 0])
    assert np.max(np.abs(truth.x[:, 0])) > 5.0  # the up-down input really moved the plant


def test_time_varying_gain_converges_to_steady_state() -> None:
    model = msd()
    Q, R = 0.01 * np.eye(2), [[0.01]]
    kf = KalmanFilter(model, Q, R, x0=[1.0, 0.0], P0=10 * np.eye(2))
    for _ in range(500):
        step = kf.step([0.0], [0.0])
    _, P_prior, P_post = filter_gain(model, Q, R)
    np.testing.assert_allclose(step.P_post, P_post, rtol=1e-9)
    np.testing.assert_allclose(kf.P_prior, P_prior, rtol=1e-9)


def test_set_noise_keeps_the_state_and_applies_next_step() -> None:
    model = msd()
    Q, R_new = 0.01 * np.eye(2), np.array([[1.0]])
    for mode in ('time_varying', 'steady_state'):
        kf = KalmanFilter(model, Q, [[0.01]], mode=mode)
        kf.step([1.0], [0.3])
        x_before, P_before = kf.x_prior, kf.P_prior
        kf.set_noise(Q, R_new)
        np.testing.assert_array_equal(kf.x_prior, x_before)
        # Time-varying: the propagated P is kept; steady state: P and M are recomputed.
        P_expect = P_before if mode == 'time_varying' else filter_gain(model, Q, R_new)[1]
        np.testing.assert_allclose(kf.P_prior, P_expect, rtol=1e-12)
        step = kf.step([0.0], [0.0])
        np.testing.assert_allclose(step.S, model.C @ P_expect @ model.C.T + R_new, rtol=1e-12)


# -- validation -----------------------------------------------------------------------------

def test_validation_errors_name_the_parameter() -> None:
    model = msd()
    Q, R = 0.01 * np.eye(2), [[0.01]]
    continuous = LinearModel.from_matrices(MSD_A, MSD_B, MSD_C)
    with pytest.raises(ConfigError, match='discrete model'):
        KalmanFilter(continuous, Q, R)
    with pytest.raises(ConfigError, match='discrete model'):
        predictor_gain(continuous, Q, R)
    with pytest.raises(ConfigError, match=r"mode must be one of time_varying, steady_state"):
        KalmanFilter(model, Q, R, mode='extended')
    with pytest.raises(DimensionError, match=r'noise\.Q must have shape \(2, 2\)'):
        KalmanFilter(model, np.eye(3), R)
    with pytest.raises(ConfigError, match=r'noise\.Q must be symmetric'):
        KalmanFilter(model, [[1.0, 0.5], [0.0, 1.0]], R)
    with pytest.raises(ConfigError, match=r'noise\.Q must be positive semi-definite'):
        KalmanFilter(model, np.diag([1.0, -0.1]), R)
    with pytest.raises(DimensionError, match=r'noise\.R must have shape \(1, 1\)'):
        KalmanFilter(model, Q, np.eye(2))
    with pytest.raises(ConfigError, match=r'noise\.R must be positive definite'):
        KalmanFilter(model, Q, [[0.0]])
    with pytest.raises(DimensionError, match='x0 must have 2 entries'):
        KalmanFilter(model, Q, R, x0=[0.0, 0.0, 0.0])
    with pytest.raises(DimensionError, match=r'P0 must have shape \(2, 2\)'):
        KalmanFilter(model, Q, R, P0=np.eye(3))
    with pytest.raises(ConfigError, match='P0 must be positive semi-definite'):
        KalmanFilter(model, Q, R, P0=-np.eye(2))
    with pytest.raises(ConfigError, match='noise.R must be positive definite'):
        continuous_kalman_gain(MSD_A, np.eye(2), MSD_C, Q, [[-1.0]])


def test_unobservable_model_is_rejected() -> None:
    # Two integrators, only the first measured, no coupling: x2 is invisible in y.
    model = LinearModel.from_matrices(np.eye(2), [[1.0], [1.0]], [[1.0, 0.0]], dt=0.1)
    for make in (lambda: KalmanFilter(model, np.eye(2), [[1.0]]),
                 lambda: predictor_gain(model, np.eye(2), [[1.0]]),
                 lambda: filter_gain(model, np.eye(2), [[1.0]])):
        with pytest.raises(ConfigError, match=r'rank 1 < n = 2.*cannot reconstruct the state'):
            make()


def test_dlqe_reference_is_python_control() -> None:
    # Guards the convention: dlqe returns the predictor gain A P C^T (C P C^T + R)^-1.
    model = msd()
    L_ref, P_ref, _ = control.dlqe(model.A, np.eye(2), model.C, 0.01 * np.eye(2), [[0.01]])
    S = model.C @ P_ref @ model.C.T + 0.01
    np.testing.assert_allclose(L_ref, model.A @ P_ref @ model.C.T / S, rtol=1e-9)
    P_scipy = scipy.linalg.solve_discrete_are(model.A.T, model.C.T, 0.01 * np.eye(2), [[0.01]])
    np.testing.assert_allclose(P_scipy, P_ref, rtol=1e-9)


def test_missing_measurement_predicts_without_correction() -> None:
    """Y = None (a NaN row offline) skips the correction; the prediction still uses u."""
    model = LinearModel.from_matrices([[0.0, -10.0], [0.0, 0.0]], [[0.02], [0.0]],
                                      [[1.0, 0.0]]).discretize(0.1)
    Q, R = np.diag([1e-4, 1e-6]), np.array([[1e-2]])
    for mode in ('time_varying', 'steady_state'):
        kf = KalmanFilter(model, Q, R, x0=[1.0, 0.0], mode=mode)
        prior, P_prior = kf.x_prior, kf.P_prior
        step = kf.step([3.0], None)
        np.testing.assert_array_equal(step.x_post, prior)
        np.testing.assert_array_equal(step.P_post, P_prior)
        np.testing.assert_allclose(step.x_pred, model.A @ prior + model.B @ [3.0])
        assert np.isnan(step.innovation).all() and np.isnan(step.nis)
    y = np.array([[1.0], [np.nan], [1.1]])
    run = run_kalman(model, Q, R, np.ones((3, 1)), y)
    kf = KalmanFilter(model, Q, R)
    by_hand = [kf.step([1.0], row if not np.isnan(row).any() else None) for row in y]
    # The record's vectorized pass and the steps round differently (an ulp).
    np.testing.assert_allclose(run.x_post, [s.x_post for s in by_hand], rtol=1e-12, atol=0)


def test_a_prepared_covariance_step_gives_the_same_numbers() -> None:
    """prepare() between steps (what the node does while it waits) changes no number."""
    model = fopdt()
    rng = np.random.default_rng(5)
    u = rng.standard_normal((300, model.m))
    y = rng.standard_normal((300, model.p))
    plain, prepared = (KalmanFilter(model, 1e-3 * np.eye(model.G.shape[1]), 0.01 * np.eye(model.p))
                       for _ in range(2))
    for k in range(300):
        y_k = None if k % 17 == 5 else y[k]  # missing measurements: not what was prepared
        if k % 3:  # prepared before a change of noise (k = 100) and of the prior (k = 200)
            prepared.prepare()
        if k == 100:
            for kf in (plain, prepared):
                kf.set_noise(2e-3 * np.eye(model.G.shape[1]), 0.02 * np.eye(model.p))
        if k == 200:
            for kf in (plain, prepared):
                kf.set_prior(np.ones(model.n), 0.5 * np.eye(model.n))
        a, b = plain.step(u[k], y_k), prepared.step(u[k], y_k)
        for field in ('x_post', 'P_post', 'x_pred', 'P_pred', 'innovation', 'S'):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        assert a.nis == b.nis or (np.isnan(a.nis) and np.isnan(b.nis))


def test_the_stepped_filter_freezes_its_covariance_where_the_schedule_does() -> None:
    """Once P has converged, a step's covariances are the offline schedule's, bit for bit."""
    model = tank()
    present = np.ones(400, dtype=bool)
    present[[150, 151, 300]] = False  # the recursion runs again after each, then freezes
    kf = KalmanFilter(model, 1e-4 * np.eye(model.G.shape[1]), 0.01 * np.eye(model.p))
    schedule = kalman_schedule(kf, present)
    frozen = schedule.label == FROZEN
    assert frozen[100:150].all() and not frozen[150:152].any() and frozen[250:300].all()
    u = np.ones(model.m)
    for k in range(present.size):
        if k % 2:
            kf.prepare()  # what the node does between samples: the same numbers
        step = kf.step(u, np.zeros(model.p) if present[k] else None)
        np.testing.assert_array_equal(step.P_post, schedule.P_post[k])
        np.testing.assert_array_equal(step.P_pred, schedule.P_pred[k])
        np.testing.assert_array_equal(step.S, schedule.S[k])
