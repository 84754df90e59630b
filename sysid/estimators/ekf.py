"""
Extended Kalman filter on a :class:`~sysid.models.nonlinear.NonlinearModel`.

Model: x[k+1] = f_d(x[k], u[k]) + G w, y = h(x, u) + v, w ~ N(0, Q), v ~ N(0, R). Each
step corrects with y_k, then predicts with u_k (as :class:`sysid.kalman.KalmanFilter`):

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

from sysid.checks import as_matrix, as_vector, check_psd
from sysid.design.kalman_gains import joseph_update, measurement_gain
from sysid.estimators.kalman import KalmanStep
from sysid.models.nonlinear import NonlinearModel
from sysid.sim.nonlinear import nonlinear_noise

__all__ = ['ExtendedKalmanFilter']

Array = NDArray[np.float64]


class ExtendedKalmanFilter:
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

    def __init__(self, model: NonlinearModel, Q: Any, R: Any, x0: Any = None,
                 P0: Any = None) -> None:
        self.model = model
        self._x = np.zeros(model.n) if x0 is None else as_vector('x0', x0, model.n)
        self._P = np.eye(model.n) if P0 is None else \
            check_psd('P0', as_matrix('P0', P0, rows=model.n, cols=model.n))
        self.set_noise(Q, R)

    @property
    def x_prior(self) -> Array:
        """Current prior estimate x(k|k-1), (n,)."""
        return self._x.copy()

    @property
    def P_prior(self) -> Array:
        """Current prior covariance P(k|k-1), (n, n)."""
        return self._P.copy()

    def set_noise(self, Q: Any, R: Any) -> None:
        """Replace Q and R from the next step; the estimate is kept."""
        self._Q, self._R = nonlinear_noise(self.model, Q, R, r_definite=True)

    def set_model(self, model: NonlinearModel) -> None:
        """Run on another model of the same size from the next step; the estimate is kept."""
        nonlinear_noise(model, self._Q, self._R, r_definite=True)
        self.model = model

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
