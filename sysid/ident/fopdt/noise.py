"""
Noise variances of the FOPDT model from its output-error residuals, by maximum likelihood.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize
from scipy import signal as sps

from sysid.checks import as_vector

__all__ = ['fopdt_noise_from_residuals']

Array = NDArray[np.float64]


def _innovations(r: Array, a: float, ratio: float) -> tuple[Array, float]:
    """Steady-state Kalman innovations of r = x_w + v for q/R = ratio; and S/R."""
    # P/R solves the scalar Riccati equation p^2 + p (1 - a^2 - ratio) - ratio = 0.
    b = 1.0 - a * a - ratio
    p = 0.5 * (-b + math.sqrt(b * b + 4.0 * ratio))
    gain = p / (p + 1.0)
    x_hat = sps.lfilter([0.0, a * gain], [1.0, -a * (1.0 - gain)], r)
    return r - x_hat, p + 1.0


def fopdt_noise_from_residuals(residuals: ArrayLike, a: float
                               ) -> tuple[float, float, Array, tuple[str, ...]]:
    """
    Maximum-likelihood process and measurement noise of the FOPDT model from its residuals.

    With x[k+1] = a x + b u + w (var w = q) and y = x + v (var v = R), the output error of
    the fitted model is r = x_w + v with x_w[k+1] = a x_w + w. A steady-state Kalman filter
    for that pair turns r into innovations e with variance S = R (p + 1), where p = P/R
    depends on q/R only. Maximizing the Gaussian likelihood over R gives
    R = mean(e^2)/(p + 1), which leaves a one-dimensional search of q/R minimizing mean(e^2)
    (the one-step prediction error); done with scipy's bounded scalar minimizer over
    log10(q/R) in [-10, 2]. This uses every lag of the residual autocovariance, so q is
    found even when it is small against R (a moment estimate from the lag-1 covariance is
    then mostly noise). A ratio at the lower bound is reported as q = 0.

    Parameters
    ----------
    residuals : (N,) array_like
        Output error y - y_sim of the fitted model [output units].
    a : float
        Discrete pole exp(-dt/T), in (0, 1).

    Returns
    -------
    q : float
        Process-noise variance of w (on the state x) [output units^2].
    R : float
        Measurement-noise variance [output units^2].
    innovations : (N,) ndarray
        One-step prediction errors of the model with these noise variances; white when
        the model, its noise part included, describes the data.
    notes : tuple of str
        Whether q was found to be zero.

    """
    r = as_vector('residuals', residuals)
    r = r - r.mean()

    def cost(log_ratio: float) -> float:
        e, _ = _innovations(r, a, 10.0 ** log_ratio)
        return float(np.mean(e * e))

    best = optimize.minimize_scalar(cost, bounds=(-10.0, 2.0), method='bounded',
                                    options={'xatol': 1e-3})
    ratio = 10.0 ** float(best.x)
    e, s_over_r = _innovations(r, a, ratio)
    big_r = float(np.mean(e * e)) / s_over_r
    if best.x < -9.9:
        return 0.0, big_r, e, ('noise.Q: the residuals show no process noise; set to 0',)
    return ratio * big_r, big_r, e, ()
