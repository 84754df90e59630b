"""
Kalman gains for x[k+1] = A x + B u + G w, y = C x + D u + v, w ~ N(0, Q), v ~ N(0, R).

Two steady-state gain forms are used, and every function says which one it returns:

- predictor gain L:  x(k+1|k) = A x(k|k-1) + B u + L (y - C x(k|k-1) - D u)
  (what ``control.dlqe`` and MathScript ``kalman`` return);
- filter gain M:     x(k|k) = x(k|k-1) + M (y - C x(k|k-1) - D u), and L = A M.

P(k|k-1) (a priori) solves the discrete Riccati equation
P = A P A^T - A P C^T (C P C^T + R)^-1 C P A^T + G Q G^T; P(k|k) = (I - M C) P(k|k-1).
"""
from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_matrix, check_pd, check_psd
from sysid.design.riccati import solve_dare
from sysid.errors import ConfigError
from sysid.models.statespace import LinearModel, noise_covariances, require_observable

__all__ = ['continuous_kalman_gain', 'filter_gain', 'joseph_update', 'measurement_gain',
           'predictor_gain', 'solve_small']

Array = NDArray[np.float64]


def _solve_dare(model: LinearModel, Q: Array, R: Array) -> Array:
    """A-priori steady-state P(k|k-1) of the dual DARE (:func:`solve_dare`, scipy's form)."""
    A, C, G = model.A, model.C, model.G
    try:
        P = solve_dare(A.T, C.T, G @ Q @ G.T, R)
    except (ValueError, np.linalg.LinAlgError) as err:
        raise ConfigError(
            'the discrete Riccati equation has no stabilising solution for this model and '
            f'noise.Q/noise.R ({err}); check that (A, G Q^(1/2)) has no unit-circle modes') \
            from err
    return np.asarray(0.5 * (P + P.T), dtype=float)


def predictor_gain(model: LinearModel, Q: Any, R: Any) -> tuple[Array, Array]:
    """
    Steady-state Kalman PREDICTOR gain L (``control.dlqe``).

    x(k+1|k) = A x(k|k-1) + B u + L (y - C x(k|k-1) - D u), with L = A P C^T (C P C^T + R)^-1.

    Parameters
    ----------
    model : LinearModel
        Discrete model (A, C, G used; D only enters the innovation).
    Q : (g, g) array_like
        Process-noise covariance of w, PSD.
    R : (p, p) array_like
        Measurement-noise covariance of v, positive definite.

    Returns
    -------
    L : (n, p) ndarray
        Predictor gain.
    P : (n, n) ndarray
        A-priori steady-state error covariance P(k|k-1).

    """
    model.require_discrete('the discrete Kalman predictor')
    q, r = noise_covariances(model, Q, R, r_definite=True)
    require_observable(model.A, model.C, 'Kalman filter', delay_states=model.delay_states)
    import control  # here, not at the top: a node needs only filter_gain (start-up)
    L, P, _ = control.dlqe(model.A, model.G, model.C, q, r)
    return np.asarray(L, dtype=float), np.asarray(P, dtype=float)


def filter_gain(model: LinearModel, Q: Any, R: Any) -> tuple[Array, Array, Array]:
    """
    Steady-state Kalman FILTER (measurement-update) gain M.

    x(k|k) = x(k|k-1) + M (y - C x(k|k-1) - D u), M = P C^T (C P C^T + R)^-1, with P the
    a-priori solution of the discrete Riccati equation (:func:`sysid.design.riccati.solve_dare`,
    equal to ``scipy.linalg.solve_discrete_are``).
    The predictor gain is L = A M.

    Parameters
    ----------
    model : LinearModel
        Discrete model.
    Q : (g, g) array_like
        Process-noise covariance of w, PSD.
    R : (p, p) array_like
        Measurement-noise covariance of v, positive definite.

    Returns
    -------
    M : (n, p) ndarray
        Filter gain.
    P_prior : (n, n) ndarray
        A-priori covariance P(k|k-1).
    P_post : (n, n) ndarray
        A-posteriori covariance P(k|k) = (I - M C) P(k|k-1).

    """
    model.require_discrete('the discrete Kalman filter')
    q, r = noise_covariances(model, Q, R, r_definite=True)
    require_observable(model.A, model.C, 'Kalman filter', delay_states=model.delay_states)
    P = _solve_dare(model, q, r)
    M = measurement_gain(P, model.C, r)
    return M, P, joseph_update(P, M, model.C, r)


def continuous_kalman_gain(A: Any, G: Any, C: Any, Q: Any, R: Any) -> tuple[Array, Array]:
    """
    Continuous-time steady-state Kalman gain (``control.lqe``).

    For dx/dt = A x + B u + G w, y = C x + D u + v with intensities Q, R:
    dx^/dt = A x^ + B u + L (y - C x^ - D u), L = P C^T R^-1, where P solves the continuous
    Riccati equation A P + P A^T - P C^T R^-1 C P + G Q G^T = 0.

    Parameters
    ----------
    A : (n, n) array_like
        State matrix.
    G : (n, g) array_like
        Noise input matrix.
    C : (p, n) array_like
        Output matrix.
    Q : (g, g) array_like
        Process-noise intensity, PSD.
    R : (p, p) array_like
        Measurement-noise intensity, positive definite.

    Returns
    -------
    L : (n, p) ndarray
        Continuous-time estimator gain.
    P : (n, n) ndarray
        Steady-state error covariance.

    """
    a = as_matrix('A', A)
    n = a.shape[0]
    g = as_matrix('G', G, rows=n)
    c = as_matrix('C', C, cols=n)
    q = check_psd('noise.Q', as_matrix('noise.Q', Q, rows=g.shape[1], cols=g.shape[1]))
    r = check_pd('noise.R', as_matrix('noise.R', R, rows=c.shape[0], cols=c.shape[0]))
    require_observable(a, c, 'Kalman filter')
    import control
    L, P, _ = control.lqe(a, g, c, q, r)
    return np.asarray(L, dtype=float), np.asarray(P, dtype=float)


def measurement_gain(P: Array, C: Array, R: Array, S: Array | None = None) -> Array:
    """Filter gain M = P C^T S^-1 for the a-priori covariance P; S = C P C^T + R if not given."""
    if S is None:
        S = C @ P @ C.T + R
    return np.asarray(solve_small(S, C @ P).T, dtype=float)


def solve_small(S: Array, b: Array) -> Array:
    """
    S^-1 b for the small innovation covariance S, once per sample in a node.

    numpy's solve, not scipy's: for the few-state models here scipy's checks and LAPACK
    set-up cost ten times the solve itself; and a division for one output, where numpy's
    wrapper costs as much again as the step's other arithmetic.

    """
    if S.shape == (1, 1):
        return np.asarray(b / S[0, 0], dtype=float)
    return np.asarray(np.linalg.solve(S, b), dtype=float)


def joseph_update(P: Array, M: Array, C: Array, R: Array) -> Array:
    """(I - M C) P (I - M C)^T + M R M^T: the update that stays symmetric PSD in round-off."""
    Imc = np.eye(P.shape[0]) - M @ C
    out = Imc @ P @ Imc.T + M @ R @ M.T
    return np.asarray(0.5 * (out + out.T), dtype=float)

