"""
The discrete Kalman filter, stepped once per sample, and its offline runner.

x[k+1] = A x + B u + G w, y = C x + D u + v, w ~ N(0, Q), v ~ N(0, R). Each step corrects
with the filter gain M (x(k|k) = x(k|k-1) + M e_k) and predicts x(k+1|k) = A x(k|k) + B u_k;
the gains are those of :mod:`sysid.design.kalman_gains`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
import scipy.linalg

from sysid.checks import as_matrix, as_vector, check_psd
from sysid.design.kalman_gains import filter_gain, joseph_update, measurement_gain
from sysid.errors import ConfigError
from sysid.estimators.base import run_estimator
from sysid.models.statespace import LinearModel, noise_covariances, require_observable

__all__ = ['KALMAN_MODES', 'KalmanFilter', 'KalmanRun', 'KalmanStep', 'run_kalman']

Array = NDArray[np.float64]

KALMAN_MODES = ('time_varying', 'steady_state')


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
        model.require_discrete('the Kalman filter')
        if mode not in KALMAN_MODES:
            raise ConfigError(f'mode must be one of {", ".join(KALMAN_MODES)}; got {mode!r}')
        require_observable(model.A, model.C, 'Kalman filter')
        self._model, self._mode = model, mode
        self._x = np.zeros(model.n) if x0 is None else as_vector('x0', x0, model.n)
        self._P = np.eye(model.n) if P0 is None else \
            check_psd('P0', as_matrix('P0', P0, rows=model.n, cols=model.n))
        self.set_noise(Q, R)

    @property
    def model(self) -> LinearModel:
        """The discrete model the filter runs on."""
        return self._model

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
            M = measurement_gain(P, mdl.C, self._R)
            P_post = joseph_update(P, M, mdl.C, self._R)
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
        one is held (:func:`sysid.estimators.pairing.hold_missing_inputs`), as the nodes do.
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
    return run_estimator(KalmanFilter(model, Q, R, x0=x0, P0=P0, mode=mode), u, y, KalmanRun)
