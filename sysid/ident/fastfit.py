"""
The array-speed parts of :func:`sysid.ident.fopdt.fit_fopdt`: the delay search and the Jacobian.

Delay search: the ARX fits y[k+1] = a y[k] + b u[k-d], d = 0..d_max, on one common sample
set differ only in the lagged input column, so their normal equations come from a few
sums: y[k] y[k], y[k] y[k+1], y[k+1] y[k+1] once, and for every d the lagged products
y[k] u[k-d], y[k+1] u[k-d] (one BLAS pass per delay) and u[k-d]^2 (a cumulative sum),
instead of building and solving an N x 2 least squares per delay. The few best delays
are then refitted exactly, so the pick and the starting values are those of the per-delay
least squares.

Output error: the simulated output y_sim = x0 a^s + F_s, F_s = a F_(s-1) + f_(s-1) with
f = b1 u[k-d] + b2 u[k-d-1] (:func:`sysid.models.fopdt.simulate_fopdt`). Its derivatives are
recursive filters of the same kind (``scipy.signal.lfilter``): dF/da = a dF/da + F shifted
by one sample, dF/dbi the filtered input columns; the chain rule through
a = exp(-dt/T), b1 = K T (1 - g), b2 = K T (g - a), g = exp(-(dt - frac)/T) gives the
columns for T, K and tau (within one whole-sample delay d; tau's derivative there is the
right-hand one).
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import signal as sps

from sysid.models.fopdt import fopdt_coefficients

__all__ = ['arx_delay_costs', 'fopdt_oe_jacobian']

Array = NDArray[np.float64]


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


def fopdt_oe_jacobian(T: float, K: float, tau: float, x0: float, u: Array, dt: float,
                      start: int, fixed_tau: bool) -> Array:
    """
    Jacobian of the FOPDT simulation y_sim[start:] with respect to (T, K, tau, x0).

    Parameters
    ----------
    T, K, tau, x0 : float
        Parameters, as for :func:`sysid.models.fopdt.simulate_fopdt`.
    u : (N,) ndarray
        Input.
    dt : float
        Sample period [s].
    start : int
        First simulated sample.
    fixed_tau : bool
        Leave out the tau column (the delay is given).

    Returns
    -------
    (N - start, 4) or (N - start, 3) ndarray
        Columns dT, dK, [dtau,] dx0.

    """
    a, b1, b2, d = fopdt_coefficients(T, K, tau, dt)
    frac = max(tau - d * dt, 0.0)
    if frac < 1e-9 * dt:
        frac = 0.0
    g = math.exp(-(dt - frac) / T)
    padded = np.concatenate([np.zeros(d + 1), u])
    u1, u2 = padded[start + 1:u.size], padded[start:u.size - 1]  # u[k-d], u[k-d-1]
    length = u.size - start

    def forced(column: Array) -> Array:
        out = np.zeros(length)
        if column.size:
            out[1:] = sps.lfilter([1.0], [1.0, -a], column)
        return out

    F = forced(b1 * u1 + b2 * u2)
    dF_da = np.zeros(length)
    if length > 1:
        dF_da[1:] = sps.lfilter([1.0], [1.0, -a], F[:-1])
    steps = np.arange(length, dtype=float)
    powers = np.exp(steps * math.log(a))  # a^s, as in simulate_fopdt
    dy_da = dF_da
    dy_da[1:] += x0 * steps[1:] * powers[:-1]
    da_dT = a * dt / (T * T)
    dg_dT = g * (dt - frac) / (T * T)
    db1_dT = K * (1.0 - g) - K * T * dg_dT
    db2_dT = K * (g - a) + K * T * (dg_dT - da_dT)
    col_T = dy_da * da_dT + forced(db1_dT * u1 + db2_dT * u2)
    col_K = forced(T * (1.0 - g) * u1 + T * (g - a) * u2)
    jac = np.empty((length, 3 if fixed_tau else 4))
    jac[:, 0], jac[:, 1], jac[:, -1] = col_T, col_K, powers
    if not fixed_tau:
        # d/dtau of frac: db1/dtau = -K g, db2/dtau = K g.
        jac[:, 2] = forced(K * g * (u2 - u1))
    return jac
