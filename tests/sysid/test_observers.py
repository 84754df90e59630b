"""Tests of sysid.observers: course reference gain, pole placement, error decay, validation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sysid.design.placement import gain_from_polynomial, luenberger_gain
from sysid.design.poles import (
    butterworth_poles,
    butterworth_polynomial,
    discrete_poles,
    observer_poles,
)
from sysid.errors import ConfigError
from sysid.estimators.luenberger import LuenbergerObserver, run_observer
from sysid.models.fopdt import first_order_plus_dead_time
from sysid.models.statespace import LinearModel
from sysid.sim.plant import simulate

TANK_A = [[0.0, -10.0], [0.0, 0.0]]
TANK_C = [[1.0, 0.0]]


def tank() -> LinearModel:
    return LinearModel.from_matrices(TANK_A, [[0.02], [0.0]], TANK_C).discretize(0.1)


def fopdt() -> LinearModel:
    return first_order_plus_dead_time(5.0, 2.0, 3.0, 0.1)


def test_butterworth_polynomial_course_convention() -> None:
    # Tr = 2 s, n = 2: T = Tr/n = 1 s, omega = 1 rad/s, s^2 + sqrt(2) s + 1 (course: 1.41).
    np.testing.assert_allclose(butterworth_polynomial(2, 2.0), [1.0, math.sqrt(2), 1.0],
                               rtol=1e-14)
    poles = butterworth_poles(3, 6.0)        # omega = 0.5 rad/s
    np.testing.assert_allclose(np.abs(poles), 0.5, rtol=1e-14)
    assert np.all(poles.real < 0)
    np.testing.assert_allclose(butterworth_polynomial(3, 6.0), [1.0, 1.0, 0.5, 0.125],
                               rtol=1e-13)   # (s + w)(s^2 + w s + w^2), w = 0.5


def test_tank_observer_gain_reference() -> None:
    L = gain_from_polynomial(TANK_A, TANK_C, [1.0, 1.41, 1.0])
    np.testing.assert_allclose(L[:, 0], [1.41, -0.1], rtol=1e-12)
    exact = luenberger_gain(TANK_A, TANK_C, butterworth_poles(2, 2.0))
    np.testing.assert_allclose(exact[:, 0], [1.41421, -0.1], rtol=1e-5)
    np.testing.assert_allclose(exact, gain_from_polynomial(TANK_A, TANK_C,
                                                           butterworth_polynomial(2, 2.0)),
                               rtol=1e-12)


def test_luenberger_gain_places_poles_one_and_two_outputs() -> None:
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -3.0]])
    repeated = [-2.0, -2.0, -2.0]            # acker handles repeated poles for one output
    L = luenberger_gain(A, [[1.0, 0.0, 0.0]], repeated)
    np.testing.assert_allclose(np.poly(A - L @ [[1.0, 0.0, 0.0]]), np.poly(repeated),
                               rtol=1e-9)
    C2 = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    L2 = luenberger_gain(A, C2, [-1.0, -2.0 + 1j, -2.0 - 1j], domain='s')
    assert L2.shape == (3, 2)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A - L2 @ C2)),
                               np.sort_complex([-2.0 - 1j, -2.0 + 1j, -1.0]), atol=1e-9)


def test_discrete_poles_and_observer_poles() -> None:
    np.testing.assert_allclose(discrete_poles([-1.0, -0.5 + 2j, -0.5 - 2j], 0.1),
                               np.exp(np.array([-1.0, -0.5 + 2j, -0.5 - 2j]) * 0.1))
    np.testing.assert_allclose(observer_poles(design='butterworth', dt=0.1, order=2, Tr=2.0),
                               np.exp(butterworth_poles(2, 2.0) * 0.1))
    np.testing.assert_allclose(observer_poles(design='poles', dt=0.2, poles_real=[-1.0, -3.0]),
                               np.exp([-0.2, -0.6]))
    np.testing.assert_allclose(observer_poles(design='poles', dt=0.2, poles_real=[-1.0, -1.0],
                                              poles_imag=[1.0, -1.0]),
                               np.exp(np.array([-1 + 1j, -1 - 1j]) * 0.2))


def test_observer_gain_structure_and_closed_loop_eigenvalues() -> None:
    model = fopdt()
    z = observer_poles(design='poles', dt=0.1, poles_real=[-1.0])
    obs = LuenbergerObserver(model, z)
    np.testing.assert_array_equal(obs.M[1:], 0.0)           # delay states not corrected
    np.testing.assert_allclose(obs.L, model.A @ obs.M, atol=0)
    # A - L C = A (I - M C) is block triangular: plant pole + 30 nilpotent shift states.
    F = model.A - obs.L @ model.C
    assert F[0, 0] == pytest.approx(z[0].real, rel=1e-12)
    np.testing.assert_array_equal(np.linalg.matrix_power(F[1:, 1:], 30), 0.0)


def _settle_time(poles_s: np.ndarray, F: np.ndarray, plant: int, delay: int, dt: float) -> float:
    """
    Time after which ||e_k|| <= 2 % ||e_0|| is guaranteed by the poles.

    ln(50)/sigma_min from the slowest pole, plus two allowances: delay*dt for the nilpotent
    delay-state block to shift out (it has no decay rate, it is gone after `delay` steps),
    and ln(kappa)/sigma_min for non-normal transient growth, where kappa = cond(V_p) *
    ||F^delay|| bounds ||F^k|| / rho^(k - delay) (V_p: eigenvectors of the plant block;
    the tank's cond(V) is 15.3 because its states differ in scale by the factor 10 in A).
    """
    sigma = float(np.min(np.abs(poles_s.real)))
    _, vecs = np.linalg.eig(F[:plant, :plant])
    kappa = np.linalg.cond(vecs) * np.linalg.norm(np.linalg.matrix_power(F, delay), 2)
    return delay * dt + (math.log(50.0) + math.log(max(1.0, kappa))) / sigma


@pytest.mark.parametrize('case', ['tank_butterworth', 'fopdt_delay_states'])
def test_noise_free_error_follows_closed_loop_and_settles(case: str) -> None:
    if case == 'tank_butterworth':
        model, poles_s = tank(), butterworth_poles(2, 2.0)
        x0 = np.array([0.5, -0.05])                   # level and outflow both wrong
        u = np.ones((200, 1))
    else:
        model, poles_s = fopdt(), np.array([-1.0])
        x0 = np.concatenate([[2.0], np.full(30, 0.5)])  # 0.5 applied before the start
        u = np.full((200, 1), 0.5)
    dt = model.dt
    z = discrete_poles(poles_s, dt)
    truth = simulate(model, u, np.zeros((model.G.shape[1],) * 2), np.zeros((1, 1)), x0=x0)
    run = run_observer(model, z, u, truth.y)            # observer starts at zeros
    prior = np.vstack([np.zeros(model.n), run.x_pred[:-1]])
    err = truth.x - prior
    obs = LuenbergerObserver(model, z)
    F = model.A - obs.L @ model.C
    expect = np.array([np.linalg.matrix_power(F, k) @ x0 for k in range(len(u))])
    # Errors are O(1); 1e-9 leaves round-off of 200 steps far behind.
    np.testing.assert_allclose(err, expect, rtol=0, atol=1e-9)
    t_settle = _settle_time(poles_s, F, model.plant_order, model.delay_states, dt)
    k_settle = math.ceil(t_settle / dt - 1e-9)
    norms = np.linalg.norm(err, axis=1)
    assert k_settle < len(u)
    assert np.all(norms[k_settle:] <= 0.02 * norms[0]), (t_settle, norms[k_settle])
    assert norms[k_settle // 4] > 0.02 * norms[0]       # not trivially settled


def test_run_observer_equals_stepping_by_hand_on_fopdt() -> None:
    model = fopdt()
    z = observer_poles(design='poles', dt=0.1, poles_real=[-0.5])
    u = np.sin(np.arange(300) * 0.05)[:, None]
    y = simulate(model, u, [[1e-3]], [[1e-2]], seed=2).y
    run = run_observer(model, z, u, y)
    obs = LuenbergerObserver(model, z)
    for k in range(len(u)):
        step = obs.step(u[k], y[k])
        np.testing.assert_array_equal(step.x_post, run.x_post[k])
        np.testing.assert_array_equal(step.x_pred, run.x_pred[k])
        np.testing.assert_array_equal(step.innovation, run.innovation[k])
    assert run.x_post.shape == (300, 31)


def test_set_poles_applies_from_the_next_step() -> None:
    model = tank()
    obs = LuenbergerObserver(model, observer_poles(design='butterworth', dt=0.1, order=2,
                                                   Tr=2.0))
    obs.step([0.0], [1.0])
    x_before = obs.x_prior
    fast = observer_poles(design='butterworth', dt=0.1, order=2, Tr=1.0)
    obs.set_poles(fast)
    np.testing.assert_array_equal(obs.x_prior, x_before)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(model.A - obs.L @ model.C)),
                               np.sort_complex(fast), atol=1e-12)
    step = obs.step([0.0], [0.0])
    np.testing.assert_allclose(step.x_post, x_before + obs.M @ step.innovation, atol=0)


def test_validation_errors_name_the_parameter() -> None:
    model = fopdt()
    with pytest.raises(ConfigError, match=r'poles must list exactly 1 pole \(one per plant '
                                          r'state; the 30 input-delay states'):
        LuenbergerObserver(model, [0.5, 0.5])
    with pytest.raises(ConfigError, match=r'poles must list exactly 2 poles \(one per state'):
        LuenbergerObserver(tank(), [0.5])
    with pytest.raises(ConfigError, match=r'poles must be stable discrete-time poles'):
        LuenbergerObserver(tank(), [0.5, 1.0])
    with pytest.raises(ConfigError, match=r'poles must come in complex-conjugate pairs'):
        LuenbergerObserver(tank(), [0.5 + 0.1j, 0.5 + 0.1j])
    with pytest.raises(ConfigError, match=r'poles must be stable continuous-time poles'):
        discrete_poles([-1.0, 0.0], 0.1)
    with pytest.raises(ConfigError, match=r'poles must be stable continuous-time poles'):
        observer_poles(design='poles', dt=0.1, poles_real=[1.0])
    with pytest.raises(ConfigError, match=r'poles must be stable continuous-time poles'):
        luenberger_gain(TANK_A, TANK_C, [-1.0, 2.0], domain='s')
    with pytest.raises(ConfigError, match=r'Tr must be a positive response time'):
        butterworth_poles(2, 0.0)
    with pytest.raises(ConfigError, match=r'Tr must be a positive response time'):
        observer_poles(design='butterworth', dt=0.1, order=2, Tr=-1.0)
    with pytest.raises(ConfigError, match=r'order must be an integer >= 1'):
        butterworth_polynomial(0, 2.0)
    with pytest.raises(ConfigError, match=r"design must be one of butterworth, poles"):
        observer_poles(design='lqr', dt=0.1)
    with pytest.raises(ConfigError, match=r'poles_imag must have 2 entries'):
        observer_poles(design='poles', dt=0.1, poles_real=[-1.0, -1.0], poles_imag=[1.0])
    with pytest.raises(ConfigError, match='discrete model'):
        LuenbergerObserver(LinearModel.from_matrices(TANK_A, [[0.0], [1.0]], TANK_C), [0.5, 0.5])


def test_unobservable_and_singular_models_are_rejected() -> None:
    hidden = LinearModel.from_matrices(np.eye(2), [[1.0], [1.0]], [[1.0, 0.0]], dt=0.1)
    with pytest.raises(ConfigError, match=r'rank 1 < n = 2.*cannot reconstruct the state'):
        LuenbergerObserver(hidden, [0.5, 0.6])
    with pytest.raises(ConfigError, match=r'rank 1 < n = 2'):
        luenberger_gain(np.eye(2), [[1.0, 0.0]], [-1.0, -2.0])
    with pytest.raises(ConfigError, match=r'rank 1 < n = 2'):
        gain_from_polynomial(np.eye(2), [[1.0, 0.0]], [1.0, 3.0, 2.0])
    singular = LinearModel.from_matrices([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]],
                                         [[1.0, 0.0]], dt=0.1)
    with pytest.raises(ConfigError, match='singular'):
        LuenbergerObserver(singular, [0.5, 0.6])


def test_observer_missing_measurement_keeps_the_prior() -> None:
    model = LinearModel.from_matrices([[0.0, -10.0], [0.0, 0.0]], [[0.02], [0.0]],
                                      [[1.0, 0.0]]).discretize(0.1)
    poles = observer_poles(design='butterworth', dt=0.1, order=2, Tr=2.0)
    obs = LuenbergerObserver(model, poles, x0=[1.0, 0.5])
    step = obs.step([2.0], None)
    np.testing.assert_array_equal(step.x_post, [1.0, 0.5])
    np.testing.assert_allclose(step.x_pred, model.A @ [1.0, 0.5] + model.B @ [2.0])
    run = run_observer(model, poles, np.ones((2, 1)), np.array([[np.nan], [1.0]]))
    assert np.isnan(run.innovation[0]).all() and not np.isnan(run.innovation[1]).any()
