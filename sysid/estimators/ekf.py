"""
Extended Kalman filter on a :class:`~sysid.models.nonlinear.NonlinearModel`.

Model: x[k+1] = f_d(x[k], u[k]) + G w, y = h(x, u) + v, w ~ N(0, Q), v ~ N(0, R). Each
step corrects with y_k, then predicts with u_k (as :class:`sysid.estimators.kalman.KalmanFilter`):

    H = dh/dx at x(k|k-1),  S = H P H^T + R,  M = P H^T S^-1  (filter gain),
    x(k|k) = x(k|k-1) + M (y - h(x(k|k-1), u)),  P(k|k) Joseph form,
    F = df_d/dx at x(k|k),  x(k+1|k) = f_d(x(k|k), u),  P(k+1|k) = F P(k|k) F^T + G Q G^T.

On a linear model (f_d = A x + B u, F = A, H = C) these are the linear filter's operations
in the same order, so the two agree to round-off.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
import scipy.linalg

from sysid.checks import as_vector
from sysid.design.kalman_gains import joseph_update, measurement_gain
from sysid.estimators.gaussian import GaussianFilter
from sysid.estimators.kalman import KalmanStep

__all__ = ['ExtendedKalmanFilter']

Array = NDArray[np.float64]


class ExtendedKalmanFilter(GaussianFilter):
    """
    Extended Kalman filter (first-order linearization, time-varying covariance).

    Parameters
    ----------
    model : NonlinearModel
        The model (its Jacobians analytic or by finite differences).
    Q : (g, g) array_like
        Process-noise covariance, PSD.
    R : (p, p) array_like
        Measurement-noise covariance, positive definite.
    x0 : (n,) array_like, optional
        Prior estimate x(0|-1), default zeros.
    P0 : (n, n) array_like, optional
        Prior covariance P(0|-1), PSD, default identity.

    """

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
        P = self._P
        H = mdl.output_jacobian(self._x, u_k)
        S = H @ P @ H.T + self._R
        S = 0.5 * (S + S.T)
        if y is None:
            x_post, P_post = self._x, P
            e, nis = np.full(mdl.p, np.nan), np.nan
        else:
            y_k = as_vector('y', y, mdl.p)
            e = y_k - mdl.output(self._x, u_k)
            M = measurement_gain(P, H, self._R)
            P_post = joseph_update(P, M, H, self._R)
            x_post = self._x + M @ e
            nis = float(e @ scipy.linalg.solve(S, e, assume_a='pos'))
        x_pred, F = mdl.step_with_jacobian(x_post, u_k)
        assert F is not None
        P_pred = F @ P_post @ F.T + mdl.G @ self._Q @ mdl.G.T
        P_pred = 0.5 * (P_pred + P_pred.T)
        self._x, self._P = x_pred, P_pred
        return KalmanStep(x_post=x_post, P_post=P_post.copy(), x_pred=x_pred.copy(),
                          P_pred=P_pred.copy(), innovation=e, S=S, nis=nis)
