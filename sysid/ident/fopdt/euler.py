"""
The course's least squares on the Euler-discretised FOPDT model, with a GIVEN delay.

y[k+1] = (1 - dt/T) y[k] + K dt u[k - d]: biased by output noise (y[k] is a regressor) and by
the Euler approximation (1 - dt/T instead of exp(-dt/T)); kept for comparison with the
output-error fit of :mod:`sysid.ident.fopdt.fit`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sysid.checks import as_positive
from sysid.errors import ConfigError, IdentificationError
from sysid.ident.arx import first_order_regressor
from sysid.ident.lsq import least_squares, LeastSquaresResult
from sysid.timebase import whole_samples

__all__ = ['EulerFit', 'euler_fopdt_ls']


@dataclass(frozen=True)
class EulerFit:
    """
    FOPDT parameters from :func:`euler_fopdt_ls`.

    Attributes
    ----------
    T : float
        Time constant [s] (from a = 1 - dt/T).
    K : float
        Input gain [output units per input unit per s]; the DC gain is K*T.
    result : LeastSquaresResult
        The fit of theta = [a, K dt].

    """

    T: float
    K: float
    result: LeastSquaresResult


def euler_fopdt_ls(u: Any, y: Any, dt: float, tau: float) -> EulerFit:
    """
    Fit dx/dt = -x/T + K u(t - tau) with the course's Euler model and a GIVEN delay.

    y[k+1] = (1 - dt/T) y[k] + K dt u[k - d], d = tau/dt, fitted by least squares on the
    rows k = d .. N-2 (theta = [a, b], T = dt/(1 - a), K = b/dt).

    Parameters
    ----------
    u : (N,) array_like
        Input samples.
    y : (N,) array_like
        Output samples.
    dt : float
        Sample period [s], > 0.
    tau : float
        Delay [s], a whole number of samples (>= 0).

    Returns
    -------
    EulerFit
        T [s], K and the least-squares result.

    """
    uu, yy = np.asarray(u, dtype=float).reshape(-1), np.asarray(y, dtype=float).reshape(-1)
    if uu.size != yy.size:
        raise IdentificationError(f'u and y must have the same length; got {uu.size} and '
                                  f'{yy.size}')
    dt = as_positive('dt', dt, 's (the sample period)')
    if not (np.isfinite(tau) and tau >= 0):
        raise IdentificationError(f'tau must be a non-negative delay in seconds; got {tau!r}')
    try:
        d = whole_samples('tau', tau, dt)
    except ConfigError as err:
        raise IdentificationError(f'tau = {tau!r} s is not a whole number of samples of '
                                  f'dt = {dt!r} s; the Euler fit needs tau = d*dt') from err
    rows = uu.size - 1 - d
    if rows < 2:
        raise IdentificationError(f'the Euler FOPDT fit needs at least 2 rows after the '
                                  f'{d}-sample delay; {uu.size} samples leave {max(rows, 0)}')
    result = least_squares(*first_order_regressor(uu, yy, np.arange(d, uu.size - 1), d))
    a, b = (float(v) for v in result.theta)
    if a >= 1.0:
        raise IdentificationError(f'the fitted pole a = {a:.6g} is >= 1, so the data show no '
                                  'positive time constant T; check the delay and the data')
    return EulerFit(T=dt / (1.0 - a), K=b / dt, result=result)
