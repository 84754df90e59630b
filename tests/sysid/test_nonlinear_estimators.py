"""
Tests of the nonlinear models, EKF and UKF: the linear special case, Jacobians, overflow,
accuracy over a large level change against the linear filter, and NEES consistency.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from sysid.errors import ConfigError
from sysid.estimators.base import run_estimator
from sysid.estimators.ekf import ExtendedKalmanFilter
from sysid.estimators.kalman import KalmanFilter, KalmanRun, run_kalman
from sysid.estimators.ukf import merwe_weights, UnscentedKalmanFilter
from sysid.models.nonlinear import linear_as_nonlinear, linearize, NonlinearModel
from sysid.models.statespace import LinearModel
from sysid.models.tanks import cascaded_tanks_model, model_factory, tank_model
from sysid.sim.nonlinear import simulate_nonlinear

DT = 1.0


def run_nonlinear(estimator: object, u: np.ndarray, y: np.ndarray) -> KalmanRun:
    return run_estimator(estimator, u, y, KalmanRun)  # type: ignore[arg-type]

HEIGHT = 1.0
TANK = {'dt': DT, 'area': 1.0, 'k_pump': 0.01, 'k_valve': 0.02, 'height': HEIGHT}
TANKS2 = {'dt': DT, 'area1': 1.0, 'area2': 1.0, 'k_pump': 0.01, 'k_valve1': 0.025,
          'k_valve2': 0.02, 'height': HEIGHT}


def _pump_for(level: float, k_valve: float = 0.02) -> float:
    """Steady pump input of a (lower) level: k_pump u = k_valve sqrt(h)."""
    return k_valve * np.sqrt(level) / 0.01


def _equilibrium(model: NonlinearModel, u: float) -> np.ndarray:
    if model.n == 1:
        return np.array([(0.01 * u / 0.02) ** 2])
    return np.array([(0.01 * u / 0.025) ** 2, (0.01 * u / 0.02) ** 2])


def _updown(N: int, hold: int) -> np.ndarray:
    """Pump between the 10 % and 90 % steady levels of the (lower) tank, `hold` each."""
    low, high = _pump_for(0.1 * HEIGHT), _pump_for(0.9 * HEIGHT)
    return np.where((np.arange(N) // hold) % 2 == 0, low, high)


# -- the linear special case -------------------------------------------------------------

def _linear_tank() -> LinearModel:
    return LinearModel.from_matrices([[0.0, -10.0], [0.0, 0.0]], [[0.02], [0.0]],
                                     [[1.0, 0.0]]).discretize(0.1)


def test_ekf_on_a_linear_model_equals_the_kalman_filter() -> None:
    model = _linear_tank()
    Q, R = np.diag([1e-4, 1e-5]), np.array([[1e-3]])
    rng = np.random.default_rng(11)
    u = rng.normal(size=(500, 1))
    y = rng.normal(size=(500, 1))
    y[::7] = np.nan                                 # missing measurements predicted through
    kf = run_kalman(model, Q, R, u, y, x0=[0.3, -0.1], P0=np.diag([2.0, 0.5]))
    ekf = run_nonlinear(ExtendedKalmanFilter(linear_as_nonlinear(model), Q, R, x0=[0.3, -0.1],
                                             P0=np.diag([2.0, 0.5])), u, y)
    for field in ('x_post', 'x_pred', 'P_post', 'P_pred'):
        np.testing.assert_allclose(getattr(ekf, field), getattr(kf, field), rtol=0, atol=1e-9,
                                   err_msg=field)
    np.testing.assert_allclose(ekf.innovation, kf.innovation, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ekf.nis, kf.nis, rtol=0, atol=1e-9)


def test_ukf_on_a_linear_model_equals_the_kalman_filter() -> None:
    # The unscented transform is exact for a linear map, so only round-off differs; with
    # alpha = 0.5 the weights are moderate and 1e-9 holds (alpha = 1e-3 gives weights of
    # order 1e6 and a 1e-9 difference would be round-off amplification, not a bug).
    model = _linear_tank()
    Q, R = np.diag([1e-4, 1e-5]), np.array([[1e-3]])
    rng = np.random.default_rng(12)
    u, y = rng.normal(size=(300, 1)), rng.normal(size=(300, 1))
    kf = run_kalman(model, Q, R, u, y, P0=np.eye(2))
    ukf = run_nonlinear(UnscentedKalmanFilter(linear_as_nonlinear(model), Q, R, P0=np.eye(2),
                                              alpha=0.5), u, y)
    np.testing.assert_allclose(ukf.x_post, kf.x_post, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ukf.P_post, kf.P_post, rtol=0, atol=1e-9)


def test_merwe_weights_sum_to_one_and_reject_bad_scaling() -> None:
    wm, wc, lam = merwe_weights(3, 1e-3, 2.0, 0.0)
    assert wm.sum() == pytest.approx(1.0, abs=1e-9)
    assert wc[0] == pytest.approx(wm[0] + 1.0 - 1e-6 + 2.0)
    assert lam == pytest.approx(1e-6 * 3 - 3)
    with pytest.raises(ConfigError, match='ukf.alpha'):
        merwe_weights(2, 0.0, 2.0, 0.0)
    with pytest.raises(ConfigError, match='ukf.kappa'):
        merwe_weights(2, 0.5, 2.0, -2.0)


# -- models ------------------------------------------------------------------------------

@pytest.mark.parametrize('factory, params', [(tank_model, TANK), (cascaded_tanks_model, TANKS2)])
def test_rk4_jacobian_matches_finite_differences(factory: object, params: dict) -> None:
    model = factory(params)  # type: ignore[operator]
    x = np.full(model.n, 0.37)
    analytic = model.state_jacobian(x, np.array([1.2]))
    numeric = linear_as_fd(model, x, np.array([1.2]))
    np.testing.assert_allclose(analytic, numeric, rtol=1e-7, atol=1e-10)


def linear_as_fd(model: NonlinearModel, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    jac = np.empty((model.n, model.n))
    for j in range(model.n):
        d = np.zeros(model.n)
        d[j] = 1e-6
        jac[:, j] = (model.step(x + d, u) - model.step(x - d, u)) / 2e-6
    return jac


def test_rk4_steady_state_and_integration_error() -> None:
    model = tank_model(TANK)
    u = _pump_for(0.5)
    np.testing.assert_allclose(model.step(np.array([0.5]), np.array([u])), [0.5], atol=1e-15)
    # Exact solution of the one tank from empty with u = 0 is not closed-form for u > 0,
    # but draining is: sqrt(h(t)) = sqrt(h0) - k_v t / (2 A).
    drained = model.step(np.array([0.81]), np.array([0.0]))
    assert drained[0] == pytest.approx((0.9 - 0.02 * DT / 2) ** 2, rel=1e-12)


def test_levels_clip_at_the_height_and_overflow_is_lost() -> None:
    model = cascaded_tanks_model(TANKS2)
    sim = simulate_nonlinear(model, np.full(2000, 10.0), [[0.0, 0.0], [0.0, 0.0]], [[0.0]],
                             x0=[0.0, 0.0])
    assert sim.x.max() == HEIGHT
    np.testing.assert_allclose(sim.x[-1], [HEIGHT, HEIGHT])
    # Full tanks: the lower one drains at k_v2 sqrt(H) and gets k_v1 sqrt(H) > that: it stays
    # full, and the upper one overflows the rest of the pump's flow.
    assert model.step(np.array([HEIGHT, HEIGHT]), np.array([10.0]))[1] == HEIGHT


def test_entry_point_model_is_a_named_module_file(tmp_path: Path) -> None:
    (tmp_path / 'my_plant.py').write_text(
        'import numpy as np\n'
        'from sysid.models.nonlinear import NonlinearModel\n'
        'def leaky(params):\n'
        '    a = params["a"]\n'
        '    return NonlinearModel(f=lambda x, u: np.array([-a * x[0] ** 3 + u[0]]),\n'
        '                          h=lambda x, u: x.copy(), n=1, m=1, p=1, dt=params["dt"])\n'
        'NOT_A_FUNCTION = 3\n')
    path = tmp_path / 'my_plant.py'
    model = model_factory(f'entry:{path}:leaky')({'dt': 0.1, 'a': 2.0})
    assert model.step(np.array([0.0]), np.array([1.0]))[0] == pytest.approx(0.1, rel=1e-3)
    with pytest.raises(ConfigError, match='PATH.py:FUNCTION'):
        model_factory('entry:my_plant:leaky')  # a module name: never imported
    with pytest.raises(ConfigError, match='no such file'):
        model_factory(f'entry:{tmp_path / "no_such_module_here.py"}:f')
    with pytest.raises(ConfigError, match='no function'):
        model_factory(f'entry:{path}:NOT_A_FUNCTION')
    with pytest.raises(ConfigError, match='__import__'):
        model_factory("entry:__import__('os'):system")


def test_tank_parameters_are_checked() -> None:
    with pytest.raises(ConfigError, match='k_valve is required|k_valve. is required'):
        tank_model({'dt': 1.0, 'k_pump': 0.1})
    with pytest.raises(ConfigError, match="unknown parameter 'kv'"):
        tank_model({'dt': 1.0, 'k_pump': 0.1, 'k_valve': 0.1, 'kv': 3})
    with pytest.raises(ConfigError, match='k_pump must be > 0'):
        tank_model({'dt': 1.0, 'k_pump': -0.1, 'k_valve': 0.1})


# -- accuracy over a large level change ------------------------------------------------

Q_SMALL = 1e-7     # process noise per sample on each level [m^2]
R_SMALL = 1e-5     # level sensor noise [m^2] (3 mm std)


def _filters(model: NonlinearModel, x0: np.ndarray) -> dict[str, object]:
    Q, R, P0 = Q_SMALL * np.eye(model.n), [[R_SMALL]], 1e-4 * np.eye(model.n)
    return {'ekf': ExtendedKalmanFilter(model, Q, R, x0=x0, P0=P0),
            'ukf': UnscentedKalmanFilter(model, Q, R, x0=x0, P0=P0)}


@pytest.mark.parametrize('family', ['tank', 'tanks2'])
def test_ekf_and_ukf_beat_the_linear_filter_over_10_to_90_percent(family: str,
                                                                  figures: list[str]) -> None:
    model = tank_model(TANK) if family == 'tank' else cascaded_tanks_model(TANKS2)
    u = _updown(3000, 600)
    x0 = _equilibrium(model, u[0])
    Q = Q_SMALL * np.eye(model.n)
    truth = simulate_nonlinear(model, u, Q, [[R_SMALL]], x0=x0, seed=2026)
    assert truth.x[:, -1].min() < 0.12 * HEIGHT and truth.x[:, -1].max() > 0.88 * HEIGHT
    lin = linearize(model, x0, [u[0]])      # the linear filter, linearized at the start
    y_op = model.output(x0, np.array([u[0]]))
    kf = run_kalman(lin, Q, [[R_SMALL]], u - u[0], truth.y - y_op, x0=np.zeros(model.n),
                    P0=1e-4 * np.eye(model.n))
    rmse_kf = np.sqrt(np.mean((kf.x_post + x0 - truth.x) ** 2, axis=0))
    for name, est in _filters(model, x0).items():
        run = run_nonlinear(est, u, truth.y)  # type: ignore[arg-type]
        rmse = np.sqrt(np.mean((run.x_post - truth.x) ** 2, axis=0))
        figures.append(f'{family} {name}: level RMSE {np.array2string(rmse, precision=3)} '
                       f'vs linear KF {np.array2string(rmse_kf, precision=3)} (ratio '
                       f'{np.array2string(rmse / rmse_kf, precision=3)})')
        # Claim of the issue: at least 30 % lower on every level.
        assert np.all(rmse <= 0.7 * rmse_kf), (name, rmse, rmse_kf)


# -- consistency (NEES) ----------------------------------------------------------------

N_NEES, BURN_IN = 10_000, 200


@pytest.mark.parametrize('family', ['tank', 'tanks2'])
@pytest.mark.parametrize('kind', ['ekf', 'ukf'])
def test_nees_is_inside_its_95_percent_band_for_small_noise(family: str, kind: str,
                                                            figures: list[str]) -> None:
    model = tank_model(TANK) if family == 'tank' else cascaded_tanks_model(TANKS2)
    u = _updown(N_NEES, 1000)
    x0 = _equilibrium(model, u[0])
    truth = simulate_nonlinear(model, u, Q_SMALL * np.eye(model.n), [[R_SMALL]], x0=x0,
                               seed=7 + model.n)
    est = _filters(model, x0)[kind]
    run = run_nonlinear(est, u, truth.y)  # type: ignore[arg-type]
    err = (truth.x - run.x_post)[BURN_IN:]
    nees = np.einsum('ki,kij,kj->k', err, np.linalg.inv(run.P_post[BURN_IN:]), err)
    # The chi-square band assumes independent terms, but successive errors are correlated:
    # e(k+1) ~ (I - M H) F e(k). Its slowest mode over the run (largest spectral radius of
    # that matrix, computed from the filter's own Jacobians and gains) fixes the thinning
    # stride at which the lag correlation is below 0.01.
    radius = _slowest_error_mode(model, run, u)
    stride = int(np.ceil(np.log(0.01) / np.log(radius)))
    thin = nees[::stride]
    dof = thin.size * model.n
    low, high = stats.chi2.ppf([0.025, 0.975], dof) / thin.size
    figures.append(f'{family} {kind}: mean NEES {thin.mean():.3f} over {thin.size} samples '
                   f'(stride {stride}), 95 % band [{low:.3f}, {high:.3f}]')
    assert low < thin.mean() < high, (kind, family, stride, low, thin.mean(), high)


def _slowest_error_mode(model: NonlinearModel, run: object, u: np.ndarray) -> float:
    worst = 0.0
    for k in range(BURN_IN, len(u), 50):
        x, P = run.x_post[k], run.P_pred[k]  # type: ignore[attr-defined]
        F = model.state_jacobian(x, u[k])
        H = model.output_jacobian(x, u[k])
        M = P @ H.T @ np.linalg.inv(H @ P @ H.T + R_SMALL)
        worst = max(worst, float(max(abs(np.linalg.eigvals((np.eye(model.n) - M @ H) @ F)))))
    return worst


def test_missing_measurement_is_predicted_through() -> None:
    model = tank_model(TANK)
    for name, est in _filters(model, np.array([0.3])).items():
        step = est.step([1.0], None)  # type: ignore[attr-defined]
        assert np.isnan(step.innovation).all() and np.isnan(step.nis)
        # The EKF propagates the mean through f exactly; the UKF adds the second-order term
        # f'' P / 2 (P = 1e-4, |f''| ~ 0.03 here: a few 1e-6).
        np.testing.assert_allclose(step.x_pred, model.step(np.array([0.3]), np.array([1.0])),
                                   rtol=1e-15 if name == 'ekf' else 1e-4)


def test_kalman_filter_and_nonlinear_filters_share_the_step_result() -> None:
    model = _linear_tank()
    kf_step = KalmanFilter(model, np.eye(2) * 1e-4, [[1e-3]]).step([0.0], [0.1])
    ekf_step = ExtendedKalmanFilter(linear_as_nonlinear(model), np.eye(2) * 1e-4,
                                    [[1e-3]]).step([0.0], [0.1])
    assert type(kf_step) is type(ekf_step)
