"""
What the extended and the unscented Kalman filter share: the Gaussian prior and the noise.

Both hold x(k|k-1) and P(k|k-1) of a :class:`~sysid.models.nonlinear.NonlinearModel`
between samples, with process-noise covariance Q (through G) and measurement-noise
covariance R; they differ only in how a step propagates the mean and covariance.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from sysid.checks import initial_covariance, initial_state
from sysid.models.nonlinear import NonlinearModel
from sysid.sim.nonlinear import nonlinear_noise

__all__ = ['GaussianFilter']

Array = NDArray[np.float64]


class GaussianFilter:
    """
    Base of the nonlinear Kalman filters: prior x(k|k-1), P(k|k-1), Q and R.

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

    """

    def __init__(self, model: NonlinearModel, Q: Any, R: Any, x0: Any = None,
                 P0: Any = None) -> None:
        self.model = model
        self._x = initial_state(x0, model.n)
        self._P = initial_covariance(P0, model.n)
        self.set_noise(Q, R)

    @property
    def x_prior(self) -> Array:
        """Current prior estimate x(k|k-1), (n,)."""
        return self._x.copy()

    @property
    def P_prior(self) -> Array:
        """Current prior covariance P(k|k-1), (n, n)."""
        return self._P.copy()

    def noise_covariances(self) -> tuple[Array, Array]:
        """Return the process- and measurement-noise covariances in use, Q and R."""
        return self._Q, self._R

    def set_noise(self, Q: Any, R: Any) -> None:
        """Replace Q and R from the next step; the estimate is kept."""
        self._Q, self._R = nonlinear_noise(self.model, Q, R, r_definite=True)

    def set_model(self, model: NonlinearModel) -> None:
        """Run on another model of the same size from the next step; the estimate is kept."""
        nonlinear_noise(model, self._Q, self._R, r_definite=True)
        self.model = model
