"""
The numpy-only numerics of a node's start-up against the scipy functions they replace.

A node discretizes its model (expm), tests observability (the staircase), solves the
Riccati equation (steady-state gain) and sets its innovation gate (a chi-square quantile)
before its first estimate; sysid does these with numpy and math so that the node imports
no scipy (bench/NOTES.md). Each must equal scipy's result: expm and the DARE to 1e-10
relative (Frobenius norm; both are backward stable, so they differ by their conditioning
times eps, measured below 2e-11 on these cases), the chi-square quantiles to 1e-10
relative (measured below 3e-14).
"""
from __future__ import annotations

from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats
import scipy.linalg

from sysid.design.riccati import _doubling, solve_dare
from sysid.estimators.chisquare import chi2_isf, chi2_ppf
from sysid.models.expm import expm
from sysid.models.fopdt import first_order_plus_dead_time
from sysid.models.statespace import LinearModel, observability_rank

RTOL = 1e-10
ROOT = Path(__file__).resolve().parents[2]

TANK = LinearModel.from_matrices([[0.0, -10.0], [0.0, 0.0]], [[0.02], [0.0]], [[1.0, 0.0]])
# Three tanks in cascade, the first and last measured: a two-output model.
CASCADE = LinearModel.from_matrices(
    [[-0.5, 0.0, 0.0], [0.5, -0.3, 0.0], [0.0, 0.3, -0.2]], [[1.0], [0.0], [0.0]],
    [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def _relative(value: np.ndarray, reference: np.ndarray) -> float:
    return float(np.linalg.norm(value - reference) / np.linalg.norm(reference))


def _zoh_block(model: LinearModel, dt: float) -> np.ndarray:
    n, m = model.n, model.m
    return np.vstack((np.hstack((model.A, model.B)), np.zeros((m, n + m)))) * dt


def _expm_cases() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    cases = {'tank ZOH block': _zoh_block(TANK, 0.1),
             'cascade ZOH block': _zoh_block(CASCADE, 0.1),
             'nilpotent shift 31': np.diag(np.ones(30), -1),
             'stiff diagonal': np.diag([-1e3, -1.0, -1e-3]),
             'zero': np.zeros((3, 3))}
    for scale in (1e-4, 0.1, 1.0, 4.0, 30.0, 150.0):  # every Pade degree and squarings
        cases[f'random 6x6, norm ~{scale:g}'] = rng.standard_normal((6, 6)) * scale / 6.0
    # Non-normal with a large condition number of the exponential.
    cases['non-normal'] = np.array([[-1.0, 1e4], [0.0, -2.0]])
    return cases


@pytest.mark.parametrize('name', list(_expm_cases()))
def test_expm_equals_scipy(name: str) -> None:
    matrix = _expm_cases()[name]
    reference = scipy.linalg.expm(matrix)
    error = _relative(expm(matrix), reference)
    print(f'{name}: {error:.1e}')
    assert error <= RTOL


def test_expm_overflow_is_not_finite() -> None:
    # discretize() checks for this and refuses the model with a ConfigError.
    with np.errstate(all='ignore'):
        assert not np.all(np.isfinite(expm(np.array([[800.0]]))))
        assert not np.all(np.isfinite(expm(np.array([[np.inf]]))))


def _dual(model: LinearModel, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, ...]:
    """The filter DARE in scipy's form, as sysid.design.kalman_gains poses it."""
    return model.A.T, model.C.T, model.G @ Q @ model.G.T, R


def _dare_cases() -> dict[str, tuple[np.ndarray, ...]]:
    tank = TANK.discretize(0.1)
    fopdt = first_order_plus_dead_time(5.0, 2.0, 3.0, 0.1)
    cascade = CASCADE.discretize(0.1)
    rng = np.random.default_rng(3)
    a, c = rng.standard_normal((10, 10)), rng.standard_normal((3, 10))
    q = rng.standard_normal((10, 10))
    # A badly scaled tank: level in m, disturbance in um/s (similarity T = diag(1, 1e6)).
    scaling = np.diag([1.0, 1e6])
    scaled = LinearModel.from_matrices(scaling @ tank.A @ np.linalg.inv(scaling),
                                       scaling @ tank.B, tank.C @ np.linalg.inv(scaling),
                                       dt=0.1)
    return {
        'tank': _dual(tank, np.diag([1e-4, 1e-7]), np.array([[0.01]])),
        'FOPDT 31 states': _dual(fopdt, np.array([[1e-4]]), np.array([[0.16]])),
        'two outputs': _dual(cascade, np.diag([1e-3, 1e-4, 1e-4]), np.diag([0.01, 0.04])),
        'random 10 states, 3 outputs': (a.T, c.T, q @ q.T, np.eye(3)),
        'tank, R = 1e-10': _dual(tank, np.diag([1e-4, 1e-7]), np.array([[1e-10]])),
        'tank, Q = 1e4': _dual(tank, np.diag([1e4, 1e1]), np.array([[0.01]])),
        'tank, disturbance Q = 1e-14 (slow mode)': _dual(tank, np.diag([1e-4, 1e-14]),
                                                         np.array([[0.01]])),
        'tank scaled by 1e6': _dual(scaled, np.diag([1e-4, 1e-7 * 1e12]),
                                    np.array([[0.01]])),
    }


@pytest.mark.parametrize('name', list(_dare_cases()))
def test_dare_by_doubling_equals_scipy(name: str) -> None:
    a, b, q, r = _dare_cases()[name]
    doubled = _doubling(a, b, q, r)
    assert doubled is not None, 'the doubling should settle this case without scipy'
    reference = scipy.linalg.solve_discrete_are(a, b, q, r)
    error = _relative(doubled, reference)
    print(f'{name}: {error:.1e}')
    assert error <= RTOL
    np.testing.assert_array_equal(solve_dare(a, b, q, r), doubled)


def test_dare_falls_back_to_scipy_where_doubling_does_not_settle() -> None:
    # q = 0 with an unstable a: the doubling stays at X = 0, which is not stabilizing.
    a, b, q, r = np.array([[1.2]]), np.array([[1.0]]), np.zeros((1, 1)), np.eye(1)
    assert _doubling(a, b, q, r) is None
    np.testing.assert_allclose(solve_dare(a, b, q, r), [[0.44]], rtol=1e-12)
    # An undriven integrator (tank disturbance with Q = 0): no stabilizing solution; the
    # answer is scipy's, as before the doubling.
    tank = TANK.discretize(0.1)
    args = _dual(tank, np.diag([1e-4, 0.0]), np.array([[0.01]]))
    assert _doubling(*args) is None
    np.testing.assert_array_equal(solve_dare(*args), scipy.linalg.solve_discrete_are(*args))


DOFS = [*range(1, 41), 50, 99, 100, 101, 200, 300, 1000, 3000]
PROBS = [1e-300, 1e-100, 1e-12, 1e-9, 1e-6, 1e-3, 0.025, 0.05, 0.5, 0.9, 0.975, 0.999]


@pytest.mark.parametrize('dof', DOFS)
def test_chi2_quantiles_equal_scipy_stats(dof: int) -> None:
    for prob in PROBS:
        isf, isf_ref = chi2_isf(prob, dof), stats.chi2.isf(prob, dof)
        assert abs(isf - isf_ref) <= RTOL * isf_ref, (prob, isf, isf_ref)
        ppf, ppf_ref = float(chi2_ppf(prob, dof)), stats.chi2.ppf(prob, dof)
        assert abs(ppf - ppf_ref) <= RTOL * ppf_ref, (prob, ppf, ppf_ref)
    # The NIS monitor's call: both ends of the 95 % interval at once.
    np.testing.assert_allclose(chi2_ppf([0.025, 0.975], dof),
                               stats.chi2.ppf([0.025, 0.975], dof), rtol=RTOL)


def test_observability_rank_finds_the_observable_dimension() -> None:
    # (A, C) with an observable part of known dimension r, hidden by a random orthogonal
    # change of coordinates: the staircase on numpy's SVD must find r. Well-posed cases
    # only: a random observable part of 10 or more states seen through one output has a
    # Krylov basis so ill-conditioned that no rank decision in double precision finds it
    # (the pivoted-QR staircase this replaces reports n there too; bench/NOTES.md).
    rng = np.random.default_rng(11)
    for n, p, r in ((2, 1, 1), (5, 1, 3), (8, 2, 5), (12, 3, 12), (31, 1, 5), (20, 2, 8)):
        a_obs = rng.standard_normal((r, r)) * 0.5
        a = np.zeros((n, n))
        a[:r, :r] = a_obs
        a[r:, :r] = rng.standard_normal((n - r, r))  # the hidden part is driven, not seen
        a[r:, r:] = rng.standard_normal((n - r, n - r)) * 0.5
        c = np.zeros((p, n))
        c[:, :r] = rng.standard_normal((p, r))
        basis, _ = np.linalg.qr(rng.standard_normal((n, n)))
        assert observability_rank(basis @ a @ basis.T, c @ basis.T) == r, (n, p, r)


def test_node_numerics_load_no_scipy() -> None:
    # What the kalman and observer nodes build at start-up, from their own configs: a
    # continuous model discretized, the time-varying and steady-state filters (DARE), the
    # 31-state FOPDT filter, the observer (Butterworth poles, Ackermann), the gate and
    # the NIS interval. None of it may import scipy, python-control or matplotlib.
    code = f'''
import sys
from sysid.estimators.monitor import NisMonitor
from sysid.estimators.guard import GuardedEstimator
from sysid.io.config import load_params, observer_from_params
from sysid.io.nonlinear import estimator_from_params
config = {str(ROOT / 'config')!r}
kalman = load_params(config + '/kalman.yaml', 'kalman')
for params in (kalman, dict(kalman, mode='steady_state'),
               load_params(config + '/kalman_fopdt.yaml', 'kalman')):
    guarded = GuardedEstimator(estimator_from_params(params), lambda: None)
    guarded.step([1.0], [0.5])
observer = observer_from_params(load_params(config + '/observer.yaml', 'observer'))
observer.step([1.0], [0.5])
monitor = NisMonitor(1)
monitor.add(1.0)
monitor.summary()
print(sorted(m for m in sys.modules if m.split('.')[0] in ('scipy', 'control', 'matplotlib')))
'''
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.strip().splitlines()[-1] == '[]'
