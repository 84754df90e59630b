"""
Kalman filters for x[k+1] = A x + B u + G w, y = C x + D u + v, w ~ N(0, Q), v ~ N(0, R).

Two steady-state gain forms are used, and every function says which one it returns:

- predictor gain L:  x(k+1|k) = A x(k|k-1) + B u + L (y - C x(k|k-1) - D u)
  (what ``control.dlqe`` and MathScript ``kalman`` return);
- filter gain M:     x(k|k) = x(k|k-1) + M (y - C x(k|k-1) - D u), and L = A M.

P(k|k-1) (a priori) solves the discrete Riccati equation
P = A P A^T - A P C^T (C P C^T + R)^-1 C P A^T + G Q G^T; P(k|k) = (I - M C) P(k|k-1).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import control
import numpy as np
from numpy.typing import NDArray
import scipy.linalg

from sysid.checks import as_matrix, as_vector, check_pd, check_psd
from sysid.errors import ConfigError
from sysid.models import LinearModel, noise_covariances, require_observable
from sysid.pairing import hold_missing_inputs
from sysid.simulate import input_array

__all__ = ['KALMAN_MODES', 'KalmanFilter', 'KalmanRun', 'KalmanStep',
           'continuous_kalman_gain', 'filter_gain', 'predictor_gain', 'run_kalman']

Array = NDArray[np.float64]

KALMAN_MODES = ('time_varying', 'steady_state')


def _require_discrete(model: LinearModel, what: str) -> None:
    if not model.is_discrete:
        raise ConfigError(f'the {what} needs a discrete model (set its sample period Ts); '
                          'discretize the continuous model first')


def _solve_dare(model: LinearModel, Q: Array, R: Array) -> Array:
    """A-priori steady-state P(k|k-1) from ``scipy.linalg.solve_discrete_are`` (dual form)."""
    A, C, G = model.A, model.C, model.G
    try:
        P = scipy.linalg.solve_discrete_are(A.T, C.T, G @ Q @ G.T, R)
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
    _require_discrete(model, 'discrete Kalman predictor')
    q, r = noise_covariances(model, Q, R, r_definite=True)
    require_observable(model.A, model.C, 'Kalman filter')
    L, P, _ = control.dlqe(model.A, model.G, model.C, q, r)
    return np.asarray(L, dtype=float), np.asarray(P, dtype=float)


def filter_gain(model: LinearModel, Q: Any, R: Any) -> tuple[Array, Array, Array]:
    """
    Steady-state Kalman FILTER (measurement-update) gain M.

    x(k|k) = x(k|k-1) + M (y - C x(k|k-1) - D u), M = P C^T (C P C^T + R)^-1, with P the
    a-priori solution of the discrete Riccati equation (``scipy.linalg.solve_discrete_are``).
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
    _require_discrete(model, 'discrete Kalman filter')
    q, r = noise_covariances(model, Q, R, r_definite=True)
    require_observable(model.A, model.C, 'Kalman filter')
    P = _solve_dare(model, q, r)
    M = _measurement_gain(P, model.C, r)
    return M, P, _joseph(P, M, model.C, r)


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
    L, P, _ = control.lqe(a, g, c, q, r)
    return np.asarray(L, dtype=float), np.asarray(P, dtype=float)


def _measurement_gain(P: Array, C: Array, R: Array) -> Array:
    S = C @ P @ C.T + R
    return np.asarray(scipy.linalg.solve(S, C @ P, assume_a='pos').T, dtype=float)


def _joseph(P: Array, M: Array, C: Array, R: Array) -> Array:
    """(I - M C) P (I - M C)^T + M R M^T: the update that stays symmetric PSD in round-off."""
    Imc = np.eye(P.shape[0]) - M @ C
    out = Imc @ P @ Imc.T + M @ R @ M.T
    return np.asarray(0.5 * (out + out.T), dtype=float)


@dataclass(frozen=True)
class KalmanStep:
    """
    Result of one :meth:`KalmanFilter.step` (sample k).

    Attributes
    ----------
    x_post : (n,) ndarray
        Corrected estimate x(k|k).
    P_post : (n, n) ndarray
        Its error covariance P(k|k).
    x_pred : (n,) ndarray
        Prediction x(k+1|k).
    P_pred : (n, n) ndarray
        Its error covariance P(k+1|k).
    innovation : (p,) ndarray
        e_k = y_k - C x(k|k-1) - D u_k.
    S : (p, p) ndarray
        Innovation covariance C P(k|k-1) C^T + R.
    nis : float
        Normalised innovation squared e^T S^-1 e (chi-square with p dof if consistent).

    """

    x_post: Array
    P_post: Array
    x_pred: Array
    P_pred: Array
    innovation: Array
    S: Array
    nis: float


class KalmanFilter:
    """
    Discrete Kalman filter, one correct-then-predict step per sample.

    Parameters
    ----------
    model : LinearModel
        Discrete, observable model.
    Q : (g, g) array_like
        Process-noise covariance, PSD.
    R : (p, p) array_like
        Measurement-noise covariance, positive definite.
    x0 : (n,) array_like, optional
        Prior estimate x(0|-1), default zeros.
    P0 : (n, n) array_like, optional
        Prior covariance P(0|-1), PSD, default identity (time-varying mode only).
    mode : str
        'time_varying' (gain from the propagated covariance) or 'steady_state' (fixed
        filter gain M of :func:`filter_gain`; P is reported as the steady values).

    """

    def __init__(self, model: LinearModel, Q: Any, R: Any, x0: Any = None, P0: Any = None,
                 mode: str = 'time_varying') -> None:
        _require_discrete(model, 'Kalman filter')
        if mode not in KALMAN_MODES:
            raise ConfigError(f'mode must be one of {", ".join(KALMAN_MODES)}; got {mode!r}')
        require_observable(model.A, model.C, 'Kalman filter')
        self._model, self._mode = model, mode
        self._x = np.zeros(model.n) if x0 is None else as_vector('x0', x0, model.n)
        self._P = np.eye(model.n) if P0 is None else \
            check_psd('P0', as_matrix('P0', P0, rows=model.n, cols=model.n))
        self.set_noise(Q, R)

    @property
    def mode(self) -> str:
        """'time_varying' or 'steady_state'."""
        return self._mode

    @property
    def x_prior(self) -> Array:
        """Current prior estimate x(k|k-1), (n,)."""
        return self._x.copy()

    @property
    def P_prior(self) -> Array:
        """Current prior covariance P(k|k-1), (n, n)."""
        return self._P.copy()

    @property
    def model(self) -> LinearModel:
        """The discrete model the filter runs on."""
        return self._model

    @property
    def Q(self) -> Array:
        """Process-noise covariance in use, (g, g)."""
        return self._Q.copy()

    def set_prior(self, x: Any, P: Any = None) -> None:
        """
        Replace the prior x(k|k-1) (and P(k|k-1)) used by the next step.

        Parameters
        ----------
        x : (n,) array_like
            New prior estimate.
        P : (n, n) array_like, optional
            New prior covariance, PSD; ignored in steady-state mode (fixed gain).

        """
        self._x = as_vector('x', x, self._model.n)
        if P is not None and self._mode == 'time_varying':
            self._P = check_psd('P', as_matrix('P', P, rows=self._model.n, cols=self._model.n))

    def set_noise(self, Q: Any, R: Any) -> None:
        """
        Replace Q and R from the next step on; the estimate is kept.

        In steady-state mode the filter gain and the reported P are recomputed.

        Parameters
        ----------
        Q : (g, g) array_like
            Process-noise covariance, PSD.
        R : (p, p) array_like
            Measurement-noise covariance, positive definite.

        """
        q, r = noise_covariances(self._model, Q, R, r_definite=True)
        if self._mode == 'steady_state':
            M, P_prior, P_post = filter_gain(self._model, q, r)
            self._M, self._P, self._P_post_ss = M, P_prior, P_post
        self._Q, self._R = q, r

    def step(self, u: Any, y: Any) -> KalmanStep:
        """
        Correct with y_k, then predict with u_k.

        Parameters
        ----------
        u : (m,) array_like
            Input u_k of the same sample as y_k.
        y : (p,) array_like or None
            Measurement y_k; None when it is missing: no correction, x(k|k) = x(k|k-1),
            P(k|k) = P(k|k-1), innovation and NIS are NaN.

        Returns
        -------
        KalmanStep
            x(k|k), P(k|k), x(k+1|k), P(k+1|k), innovation, S and NIS.

        """
        mdl = self._model
        u_k = as_vector('u', u, mdl.m)
        P = self._P
        S = mdl.C @ P @ mdl.C.T + self._R
        S = 0.5 * (S + S.T)
        if y is None:
            return self._predict(u_k, self._x, P, np.full(mdl.p, np.nan), S, np.nan, P)
        y_k = as_vector('y', y, mdl.p)
        e = y_k - mdl.C @ self._x - mdl.D @ u_k
        if self._mode == 'steady_state':
            M, P_post = self._M, self._P_post_ss
        else:
            M = _measurement_gain(P, mdl.C, self._R)
            P_post = _joseph(P, M, mdl.C, self._R)
        nis = float(e @ scipy.linalg.solve(S, e, assume_a='pos'))
        return self._predict(u_k, self._x + M @ e, P_post, e, S, nis, P)

    def _predict(self, u_k: Array, x_post: Array, P_post: Array, e: Array, S: Array,
                 nis: float, P_prior: Array) -> KalmanStep:
        mdl = self._model
        x_pred = mdl.A @ x_post + mdl.B @ u_k
        if self._mode == 'steady_state':
            P_pred = P_prior
        else:
            P_pred = mdl.A @ P_post @ mdl.A.T + mdl.G @ self._Q @ mdl.G.T
            P_pred = 0.5 * (P_pred + P_pred.T)
        self._x, self._P = x_pred, P_pred
        return KalmanStep(x_post=x_post, P_post=P_post.copy(), x_pred=x_pred.copy(),
                          P_pred=P_pred.copy(), innovation=e, S=S, nis=nis)


@dataclass(frozen=True)
class KalmanRun:
    """
    Stacked results of :func:`run_kalman`, time-major.

    Attributes
    ----------
    x_post : (N, n) ndarray
        x(k|k).
    P_post : (N, n, n) ndarray
        P(k|k).
    x_pred : (N, n) ndarray
        x(k+1|k).
    innovation : (N, p) ndarray
        e_k.
    nis : (N,) ndarray
        Normalised innovation squared.
    P_pred : (N, n, n) ndarray
        P(k+1|k).

    """

    x_post: Array
    P_post: Array
    x_pred: Array
    innovation: Array
    nis: Array
    P_pred: Array


def run_kalman(model: LinearModel, Q: Any, R: Any, u: Any, y: Any, x0: Any = None,
               P0: Any = None, mode: str = 'time_varying') -> KalmanRun:
    """
    Run :class:`KalmanFilter` over recorded arrays (same numbers as stepping it by hand).

    Parameters
    ----------
    model : LinearModel
        Discrete, observable model.
    Q : (g, g) array_like
        Process-noise covariance, PSD.
    R : (p, p) array_like
        Measurement-noise covariance, positive definite.
    u : (N, m) array_like
        Inputs; (N,) accepted for one input. A row of NaN is a missing input: the previous
        one is held (:func:`sysid.pairing.hold_missing_inputs`), as the nodes do.
    y : (N, p) array_like
        Measurements; (N,) accepted for one output. A row of NaN is a missing
        measurement (predicted through, as the nodes do).
    x0, P0, mode
        As for :class:`KalmanFilter`.

    Returns
    -------
    KalmanRun
        Stacked estimates, covariances, innovations and NIS.

    """
    kf = KalmanFilter(model, Q, R, x0=x0, P0=P0, mode=mode)
    us = hold_missing_inputs(input_array(u, model.m, 'u', missing_rows=True))
    ys = input_array(y, model.p, 'y', missing_rows=True)
    if len(us) != len(ys):
        raise ConfigError(f'u and y must have the same number of samples; got {len(us)} '
                          f'and {len(ys)}')
    steps = [kf.step(u_k, None if np.isnan(y_k).all() else y_k) for u_k, y_k in zip(us, ys)]
    n, p = model.n, model.p
    return KalmanRun(
        x_post=np.array([s.x_post for s in steps]).reshape(-1, n),
        P_post=np.array([s.P_post for s in steps]).reshape(-1, n, n),
        x_pred=np.array([s.x_pred for s in steps]).reshape(-1, n),
        innovation=np.array([s.innovation for s in steps]).reshape(-1, p),
        nis=np.array([s.nis for s in steps], dtype=float),
        P_pred=np.array([s.P_pred for s in steps]).reshape(-1, n, n))
