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

from sysid.ident.fastfit import arx_delay_costs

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


def first_order_arx(u: Array, y: Array, first: int, last: int, d: int
                    ) -> tuple[float, float, float]:
    """
    Least squares y[k+1] = a y[k] + b u[k-d] on k = first..last-1; return a, b and the SSR.

    Solved from the 2 x 2 normal equations, then one step of iterative refinement with the
    explicit residual (theta += G^-1 Phi^T r), which brings (a, b) to the accuracy of an
    orthogonal least-squares solve at a few passes over the samples (an SVD least squares
    on the N x 2 regressor takes several times as long at 10^6 samples); the SSR is that
    of the explicit residual.

    Parameters
    ----------
    u, y : (N,) ndarray
        Input and output samples.
    first, last : int
        The equations are k = first .. last-1, with d <= first and last <= N - 1.
    d : int
        Input delay [samples], >= 0.

    """
    y0, y1, lagged = y[first:last], y[first + 1:last + 1], u[first - d:last - d]
    cross = float(y0 @ lagged)
    gram = np.array([[float(y0 @ y0), cross], [cross, float(lagged @ lagged)]])

    def solve(rhs: Array) -> Array:
        return np.asarray(np.linalg.lstsq(gram, rhs, rcond=None)[0], dtype=float)

    def residual(theta: Array) -> Array:
        resid: Array = y1 - theta[0] * y0
        resid -= theta[1] * lagged
        return resid

    theta = solve(np.array([float(y0 @ y1), float(lagged @ y1)]))
    resid = residual(theta)
    theta = theta + solve(np.array([float(y0 @ resid), float(lagged @ resid)]))
    resid = residual(theta)
    return float(theta[0]), float(theta[1]), float(resid @ resid)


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
        ``progress(fraction, text)``, called once the delays are scanned.

    Returns
    -------
    d_best : int
        The delay with the smallest residual sum of squares.
    coefficients : dict of int to (a, b)
        The fit at every delay.

    """
    # Every delay from sufficient statistics (sysid.ident.fastfit): no N x 2 least squares
    # per delay. The three best, and the neighbours of the pick (the other start values of
    # the output-error fit), are refitted by least squares, so that round-off of the normal
    # equations can change neither the pick nor the start values.
    costs, theta = arx_delay_costs(u, y, n_est, d_max)
    coeffs = {d: (float(theta[d, 0]), float(theta[d, 1])) for d in range(d_max + 1)}
    exact: dict[int, float] = {}
    for d in np.argsort(costs, kind='stable')[:3].tolist():
        a, b, exact[d] = first_order_arx(u, y, d_max, n_est - 1, d)
        coeffs[d] = (a, b)
    d_best = min(exact, key=lambda d: (exact[d], d))
    for d in (d_best - 1, d_best + 1):
        if 0 <= d <= d_max and d not in exact:
            a, b, _ = first_order_arx(u, y, d_max, n_est - 1, d)
            coeffs[d] = (a, b)
    if progress is not None:
        progress(0.3, f'delay search: d = 0..{d_max} samples')
    return d_best, coeffs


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
