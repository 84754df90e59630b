"""
Parameter uncertainty of the FOPDT fits: covariances and 95 % intervals.

Output error: cov = sigma2 (J^T J)^-1 from the Jacobian at the optimum. Euler least
squares: the LS covariance of (a, b) carried to (T, K) by the delta method. Intervals use
the t quantile; the DC gain's comes from the delta method.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from sysid.errors import IdentificationError
from sysid.ident.fopdt.euler import EulerFit

__all__ = ['euler_covariance', 'intervals', 'oe_covariance']

Array = NDArray[np.float64]


def intervals(params: Array, cov: Array, dof: int, fixed_tau: bool
               ) -> tuple[dict[str, tuple[float, float]], dict[str, float]]:
    """95 % intervals (t quantile) of T, K, tau and, by the delta method, of K*T."""
    T, K = params[0], params[1]
    var = {'T': cov[0, 0], 'K': cov[1, 1], 'tau': 0.0 if fixed_tau else cov[2, 2]}
    grad = np.array([K, T])  # d(K T)/dT, d(K T)/dK
    var['dc_gain'] = float(grad @ cov[:2, :2] @ grad)
    quant = float(stats.t.ppf(0.975, dof))
    values = {'T': T, 'K': K, 'tau': params[2], 'dc_gain': K * T}
    std = {key: float(math.sqrt(max(v, 0.0))) for key, v in var.items()}
    ci = {key: (float(values[key] - quant * std[key]), float(values[key] + quant * std[key]))
          for key in values}
    return ci, std


def oe_covariance(jac: Array, sigma2: float, fixed_tau: bool) -> Array:
    """sigma2 (J^T J)^-1, expanded to (T, K, tau, x0) order with zeros for a fixed tau."""
    info = jac.T @ jac
    if not np.all(np.isfinite(info)) or np.linalg.cond(info) > 1e14:
        raise IdentificationError('the data do not determine T, K and tau separately (singular '
                                  'Jacobian); use a richer input such as PRBS or a chirp')
    cov = sigma2 * np.linalg.inv(info)
    if not fixed_tau:
        return np.asarray(cov, dtype=float)
    full = np.zeros((4, 4))
    keep = [0, 1, 3]
    full[np.ix_(keep, keep)] = cov
    return full


def euler_covariance(fit: EulerFit, dt: float) -> Array:
    """
    Covariance of (T, K) from the LS covariance of theta = (a, b) by the delta method.

    sysid.ident.fopdt.euler.euler_fopdt_ls fits y[k+1] = a y[k] + b u[k-d] with a = 1 - dt/T,
    b = K dt,
    so T = dt/(1 - a), dT/da = dt/(1 - a)^2 and K = b/dt, dK/db = 1/dt.
    """
    a = float(np.asarray(fit.result.theta, dtype=float)[0])
    cov = np.asarray(fit.result.covariance, dtype=float)
    jac = np.array([[dt / (1.0 - a) ** 2, 0.0], [0.0, 1.0 / dt]])
    full = np.zeros((4, 4))
    full[:2, :2] = jac @ cov @ jac.T
    return full
