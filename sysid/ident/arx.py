"""
ARX regressors: the general A(q) y = B(q) u[t - nk] + e, and the first-order special case.

:func:`arx_regressors` serves the polynomial fits and the order selection; the first-order
regression y[k+1] = a y[k] + b u[k-d] serves the FOPDT delay search, the start values of
its output-error fit and the course's Euler least squares (:mod:`sysid.ident.fopdt.euler`).
Both families build on it, so it sits beside them.

Delay search: the ARX fits y[k+1] = a y[k] + b u[k-d], d = 0..d_max, on one common sample
set differ only in the lagged input column, so their normal equations come from a few
sums: y[k] y[k], y[k] y[k+1], y[k+1] y[k+1] once, and for every d the lagged products
y[k] u[k-d], y[k+1] u[k-d] (one BLAS pass per delay) and u[k-d]^2 (a cumulative sum),
instead of building and solving an N x 2 least squares per delay. The few best delays
are then refitted exactly, so the pick and the starting values are those of the per-delay
least squares.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from numpy.typing import NDArray

__all__ = ['arx_delay_costs', 'arx_delay_scan', 'arx_regressors', 'first_order_arx',
           'first_order_regressor']

Array = NDArray[np.float64]
NDInt = NDArray[np.int_]
Progress = Callable[[float, str], None]


def arx_delay_costs(u: Array, y: Array, n_est: int, d_max: int) -> tuple[Array, Array]:
    """
    ARX y[k+1] = a y[k] + b u[k-d] for every d = 0..d_max on k = d_max..n_est-2.

    Parameters
    ----------
    u, y : (N,) ndarray
        Input and output.
    n_est : int
        Samples of the estimation part.
    d_max : int
        Longest delay [samples].

    Returns
    -------
    costs : (d_max + 1,) ndarray
        Residual sum of squares per delay (from the normal equations).
    theta : (d_max + 1, 2) ndarray
        (a, b) per delay.

    """
    y0, y1 = y[d_max:n_est - 1], y[d_max + 1:n_est]
    lagged = u[:n_est - 1]  # u[k-d] for k in the sample set and d in 0..d_max
    # One pass per delay over the lagged input: two products y[k] u[k-d], y[k+1] u[k-d]
    # as a (2, L) x (L,) matrix-vector product (BLAS). np.correlate in 'valid' mode is
    # no faster here, and an FFT correlation would round differently per delay.
    both = np.vstack([y0, y1])
    L = y0.size
    prods = np.empty((d_max + 1, 2))
    for d in range(d_max + 1):
        prods[d] = both @ lagged[d_max - d:d_max - d + L]
    yu, y1u = prods[:, 0], prods[:, 1]
    sq = np.concatenate([[0.0], np.cumsum(lagged * lagged)])
    lags = np.arange(d_max + 1)
    uu = sq[n_est - 1 - lags] - sq[d_max - lags]
    yy, yy1, y1y1 = float(y0 @ y0), float(y0 @ y1), float(y1 @ y1)
    det = yy * uu - yu * yu
    with np.errstate(divide='ignore', invalid='ignore'):
        a = (uu * yy1 - yu * y1u) / det
        b = (yy * y1u - yu * yy1) / det
    costs = y1y1 - a * yy1 - b * y1u
    costs[~np.isfinite(costs)] = np.inf
    return costs, np.column_stack([a, b])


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
    # Every delay from sufficient statistics (arx_delay_costs): no N x 2 least squares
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
