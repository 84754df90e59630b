"""
ARX regressors: the general A(q) y = B(q) u[t - nk] + e, and the first-order special case.

:func:`arx_regressors` serves the polynomial fits and the order selection; the first-order
regression y[k+1] = a y[k] + b u[k-d] serves the FOPDT delay search, the start values of
its output-error fit and the course's Euler least squares (:mod:`sysid.ident.euler`).
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from numpy.typing import NDArray

__all__ = ['arx_delay_scan', 'arx_regressors', 'first_order_arx', 'first_order_regressor']

Array = NDArray[np.float64]
NDInt = NDArray[np.int_]
Progress = Callable[[float, str], None]


def first_order_regressor(u: Array, y: Array, k: NDInt, d: int) -> tuple[Array, Array]:
    """
    Return Phi = [y[k], u[k-d]] and the target y[k+1] of the first-order ARX model.

    Parameters
    ----------
    u, y : (N,) ndarray
        Input and output samples.
    k : (M,) ndarray of int
        The sample indices of the M equations, each in d .. N-2.
    d : int
        Input delay [samples], >= 0.

    """
    return np.column_stack([y[k], u[k - d]]), y[k + 1]


def first_order_arx(u: Array, y: Array, k: NDInt, d: int) -> tuple[float, float, float]:
    """Least squares y[k+1] = a y[k] + b u[k-d] on the samples k; return a, b and the SSR."""
    phi, target = first_order_regressor(u, y, k, d)
    theta, *_ = np.linalg.lstsq(phi, target, rcond=None)
    return float(theta[0]), float(theta[1]), float(np.sum((target - phi @ theta) ** 2))


def arx_delay_scan(u: Array, y: Array, n_est: int, d_max: int, progress: Progress | None
                   ) -> tuple[int, dict[int, tuple[float, float]]]:
    """
    Fit the first-order ARX model for every delay d = 0..d_max on one common sample set.

    Parameters
    ----------
    u, y : (N,) ndarray
        Input and output; samples 0 .. n_est-1 are used.
    n_est : int
        Number of estimation samples.
    d_max : int
        Largest delay [samples].
    progress : callable or None
        ``progress(fraction, text)``, called every 25 delays.

    Returns
    -------
    d_best : int
        The delay with the smallest residual sum of squares.
    coefficients : dict of int to (a, b)
        The fit at every delay.

    """
    k = np.arange(d_max, n_est - 1)
    costs, coeffs = np.empty(d_max + 1), {}
    for d in range(d_max + 1):
        a, b, costs[d] = first_order_arx(u, y, k, d)
        coeffs[d] = (a, b)
        if progress is not None and d % 25 == 0:
            progress(0.3 * d / max(d_max, 1), f'delay search: d = {d} of {d_max} samples')
    return int(np.argmin(costs)), coeffs


def arx_regressors(u: Array, y: Array, na: int, nb: int, nk: int,
                   start: int) -> tuple[Array, Array]:
    """
    Return Phi and the target of A(q) y[t] = B(q) u[t - nk] + e for t = start .. N-1.

    Rows are [-y[t-1] .. -y[t-na], u[t-nk] .. u[t-nk-nb+1]]; start must be at least
    max(na, nk + nb - 1).

    """
    t = np.arange(start, y.size)
    cols = [-y[t - i] for i in range(1, na + 1)] + [u[t - nk - j] for j in range(nb)]
    return np.column_stack(cols), y[t]
