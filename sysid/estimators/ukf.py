"""
Unscented Kalman filter with Van der Merwe's scaled sigma points.

Model: x[k+1] = f_d(x, u) + G w, y = h(x, u) + v with additive noise (w ~ N(0, Q),
v ~ N(0, R)). Sigma points of a mean x and covariance P (n states):

    lambda = alpha^2 (n + kappa) - n,   X_0 = x,   X_{+-i} = x +- (sqrt((n + lambda) P))_i,
    Wm_0 = lambda / (n + lambda),  Wc_0 = Wm_0 + 1 - alpha^2 + beta,
    Wm_i = Wc_i = 1 / (2 (n + lambda)),

with the matrix square root a lower Cholesky factor (columns i). Defaults alpha = 1e-3,
beta = 2 (optimal for Gaussian priors), kappa = 0 (Wan and van der Merwe, 2000). Each step
corrects with y_k (sigma points of the prior through h), then predicts with u_k (sigma
points of the posterior through f_d). Written by hand: scipy has no unscented transform,
and filterpy is only a benchmark baseline here.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
import scipy.linalg

from sysid.checks import as_number, as_vector
from sysid.errors import ConfigError
from sysid.estimators.gaussian import GaussianFilter
from sysid.estimators.kalman import KalmanStep
from sysid.models.nonlinear import NonlinearModel

__all__ = ['UKF_DEFAULTS', 'UnscentedKalmanFilter', 'merwe_weights', 'sigma_points']

Array = NDArray[np.float64]

#: Default scaling of the sigma points: alpha, beta, kappa.
UKF_DEFAULTS = (1e-3, 2.0, 0.0)


def merwe_weights(n: int, alpha: float, beta: float, kappa: float) -> tuple[Array, Array, float]:
    """
    Mean and covariance weights (2n+1 each) and lambda of the scaled sigma points.

    Parameters
    ----------
    n : int
        State dimension.
    alpha : float
        Spread of the points around the mean, 0 < alpha <= 1.
    beta : float
        Prior-distribution knowledge (2 for a Gaussian), >= 0.
    kappa : float
        Secondary scaling, with n + kappa > 0.

    """
    if not 0 < alpha <= 1:
        raise ConfigError(f'ukf.alpha must be in (0, 1]; got {alpha!r}')
    if beta < 0:
        raise ConfigError(f'ukf.beta must be >= 0; got {beta!r}')
    if n + kappa <= 0:
        raise ConfigError(f'ukf.kappa must make n + kappa > 0 (n = {n}); got {kappa!r}')
    lam = alpha ** 2 * (n + kappa) - n
    wm = np.full(2 * n + 1, 0.5 / (n + lam))
    wc = wm.copy()
    wm[0] = lam / (n + lam)
    wc[0] = wm[0] + 1.0 - alpha ** 2 + beta
    return wm, wc, lam


def sigma_points(x: Array, P: Array, lam: float) -> Array:
    """
    Return the 2n+1 scaled sigma points of (x, P) as rows, (2n+1, n).

    Parameters
    ----------
    x : (n,) ndarray
        Mean.
    P : (n, n) ndarray
        Covariance, PSD (a singular one takes the symmetric root instead of Cholesky).
    lam : float
        lambda of :func:`merwe_weights`.

    """
    n = x.shape[0]
    scaled = (n + lam) * 0.5 * (P + P.T)
    try:
        root = np.linalg.cholesky(scaled)
    except np.linalg.LinAlgError:
        # A PSD but singular P (a state clipped at its bound): the symmetric root works.
        vals, vecs = np.linalg.eigh(scaled)
        root = vecs * np.sqrt(np.clip(vals, 0.0, None))
    return np.vstack([x, x + root.T, x - root.T])


class UnscentedKalmanFilter(GaussianFilter):
    """
    Unscented Kalman filter (additive noise), one correct-then-predict step per sample.

    Parameters
    ----------
    model : NonlinearModel
        The model.
    Q : (g, g) array_like
        Process-noise covariance, PSD.
    R : (p, p) array_like
        Measurement-noise covariance, positive definite.
    x0 : (n,) array_like, optional
        Prior estimate x(0|-1), default zeros.
    P0 : (n, n) array_like, optional
        Prior covariance P(0|-1), PSD, default identity.
    alpha, beta, kappa : float
        Sigma-point scaling (defaults :data:`UKF_DEFAULTS`).

    """

    def __init__(self, model: NonlinearModel, Q: Any, R: Any, x0: Any = None,
                 P0: Any = None, alpha: Any = UKF_DEFAULTS[0], beta: Any = UKF_DEFAULTS[1],
                 kappa: Any = UKF_DEFAULTS[2]) -> None:
        self.alpha = as_number('ukf.alpha', alpha)
        self.beta = as_number('ukf.beta', beta)
        self.kappa = as_number('ukf.kappa', kappa)
        self._wm, self._wc, self._lam = merwe_weights(model.n, self.alpha, self.beta,
                                                      self.kappa)
        super().__init__(model, Q, R, x0=x0, P0=P0)

    def sigma_points(self, x: Array, P: Array) -> Array:
        """Return the 2n+1 sigma points of (x, P) as rows, (2n+1, n)."""
        return sigma_points(x, P, self._lam)

    def step(self, u: Any, y: Any) -> KalmanStep:
        """
        Correct with y_k (None: missing, no correction), then predict with u_k.

        Parameters
        ----------
        u : (m,) array_like
            Input u_k.
        y : (p,) array_like or None
            Measurement y_k.

        Returns
        -------
        KalmanStep
            x(k|k), P(k|k), x(k+1|k), P(k+1|k), innovation, S and NIS.

        """
        mdl = self.model
        u_k = as_vector('u', u, mdl.m)
        wm, wc = self._wm, self._wc
        X = self.sigma_points(self._x, self._P)
        Y = np.array([mdl.output(xi, u_k) for xi in X])
        y_mean = wm @ Y
        dy = Y - y_mean
        S = (wc[:, None] * dy).T @ dy + self._R
        S = 0.5 * (S + S.T)
        if y is None:
            x_post, P_post = self._x, self._P
            e, nis = np.full(mdl.p, np.nan), np.nan
        else:
            y_k = as_vector('y', y, mdl.p)
            e = y_k - y_mean
            Pxy = (wc[:, None] * (X - self._x)).T @ dy
            gain = scipy.linalg.solve(S, Pxy.T, assume_a='pos').T
            x_post = self._x + gain @ e
            P_post = self._P - gain @ S @ gain.T
            P_post = 0.5 * (P_post + P_post.T)
            nis = float(e @ scipy.linalg.solve(S, e, assume_a='pos'))
        Xp = np.array([mdl.step(xi, u_k) for xi in self.sigma_points(x_post, P_post)])
        x_pred = wm @ Xp
        dx = Xp - x_pred
        P_pred = (wc[:, None] * dx).T @ dx + mdl.G @ self._Q @ mdl.G.T
        P_pred = 0.5 * (P_pred + P_pred.T)
        self._x, self._P = x_pred, P_pred
        return KalmanStep(x_post=x_post, P_post=P_post.copy(), x_pred=x_pred.copy(),
                          P_pred=P_pred.copy(), innovation=e, S=S, nis=nis)
