"""
The output error of the FOPDT model in array form: its Jacobian and the compressed problem.

What :func:`sysid.ident.fopdt.methods.fit_oe` hands ``scipy.optimize.least_squares``.

Output error: the simulated output y_sim = x0 a^s + F_s, F_s = a F_(s-1) + f_(s-1) with
f = b1 u[k-d] + b2 u[k-d-1] (:func:`sysid.models.fopdt.simulate_fopdt`). Its derivatives are
recursive filters of the same kind (``scipy.signal.lfilter``): dF/da = a dF/da + F shifted
by one sample, dF/dbi the filtered input columns; the chain rule through
a = exp(-dt/T), b1 = K T (1 - g), b2 = K T (g - a), g = exp(-(dt - frac)/T) gives the
columns for T, K and tau (within one whole-sample delay d; tau's derivative there is the
right-hand one). All of them come from three filter passes per evaluation.

Refinement: :class:`OutputErrorProblem` hands ``scipy.optimize.least_squares`` the output
error compressed to n + 1 rows with the same J^T J, J^T r and r^T r, so that the optimizer
takes the same steps without an SVD of the N x n Jacobian per iteration.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import linalg
from scipy import signal as sps

from sysid.models.fopdt import fopdt_coefficients

__all__ = ['OutputErrorProblem', 'fopdt_oe_jacobian']

Array = NDArray[np.float64]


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
    inp = np.asarray(u, dtype=float)
    rows = np.empty((4 if fixed_tau else 5, inp.size - start))
    _fill_rows(rows, T, K, tau, x0, inp, np.zeros(inp.size - start), dt, start, fixed_tau)
    return np.ascontiguousarray(rows[:-1].T)


class OutputErrorProblem:
    """
    The FOPDT output error on samples start..stop-1, compressed for ``least_squares``.

    ``scipy.optimize.least_squares`` ('trf', exact trust-region solver) uses the residual
    vector r and its Jacobian J only through J^T J, J^T r and r^T r: its steps, its
    predicted and actual reductions and its stopping tests all follow from these. So
    instead of the N-row problem it is given n + 1 rows with the same three quantities:
    J_c = [R; 0] with R^T R = J^T J (Cholesky, columns scaled to unit norm first) and
    r_c = [q; rho] with R^T q = J^T r and rho^2 = r^T r - q^T q. The optimizer takes the
    same path as on the full problem (up to round-off) while the per-iteration SVD and
    vector work shrink from N rows to n + 1: written by hand because the measured goal
    (10^6 samples in under 2 s and 250 MB) rules out the N x n problem, whose SVD, and
    copies of J and r, least_squares would otherwise make at every iteration.

    One evaluation fills the n Jacobian columns and the residual into one reused
    (n + 1, N) buffer and takes their Gram matrix in one BLAS call; ``residuals`` and
    ``jacobian`` at the same point share it.

    Parameters
    ----------
    u, y : (N,) ndarray
        Input and output of the whole record.
    dt : float
        Sample period [s].
    start, stop : int
        Samples start..stop-1 are compared; x0 is the state at ``start``.
    tau_fixed : float or None
        A given delay [s]: the parameters are then (T, K, x0), else (T, K, tau, x0).
    offset : bool
        Add an output offset c, y_sim = c + x: the parameters end with c (then u should
        be the input's deviation from its operating point, so that c is the output's).

    """

    def __init__(self, u: Array, y: Array, dt: float, start: int, stop: int,
                 tau_fixed: float | None, offset: bool = False) -> None:
        self._u, self._y = u[:stop], y[start:stop]
        self._dt, self._start, self._tau = dt, start, tau_fixed
        self._offset = offset
        n = (3 if tau_fixed is not None else 4) + offset
        self._rows = np.empty((n + 1, stop - start))
        # With the offset, its column of ones sits before the x0 column in the buffer
        # (_fill_rows addresses x0 and the residual from the end) and is moved to the
        # end of the parameter order (T, K, [tau,] x0, c) in the Gram matrix.
        self._order = np.r_[np.arange(n - 2), n - 1, n - 2, n] if offset else np.arange(n + 1)
        self._at: Array | None = None
        self._compressed: tuple[Array, Array] = (np.empty(n + 1), np.empty((n + 1, n)))
        self.information = np.empty((n, n))

    def full_parameters(self, p: Array) -> tuple[float, float, float, float]:
        """(T, K, tau, x0) of the optimizer's parameters p (an offset c is p[-1])."""
        if self._tau is None:
            return float(p[0]), float(p[1]), float(p[2]), float(p[3])
        return float(p[0]), float(p[1]), self._tau, float(p[2])

    def residuals(self, p: Array) -> Array:
        """Compressed residual r_c at p: r_c^T r_c = r^T r, with J_c^T r_c = J^T r."""
        return self._evaluate(p)[0]

    def jacobian(self, p: Array) -> Array:
        """Compressed Jacobian J_c at p: J_c^T J_c = J^T J."""
        return self._evaluate(p)[1]

    def _evaluate(self, p: Array) -> tuple[Array, Array]:
        if self._at is None or not np.array_equal(p, self._at):
            T, K, tau, x0 = self.full_parameters(p)
            _fill_rows(self._rows, T, K, tau, x0, self._u, self._y, self._dt, self._start,
                       self._tau is not None)
            if self._offset:
                self._rows[-3] = 1.0
                self._rows[-1] += float(p[-1])
            gram = self._rows @ self._rows.T
            gram = gram[np.ix_(self._order, self._order)]
            n = gram.shape[0] - 1
            self.information = gram[:n, :n].copy()
            self._compressed = _compress(self.information, gram[:n, n], float(gram[n, n]))
            self._at = np.array(p, dtype=float)
        return self._compressed


def _compress(info: Array, grad: Array, rr: float) -> tuple[Array, Array]:
    """(r_c, J_c) with J_c^T J_c = info, J_c^T r_c = grad, r_c^T r_c = rr."""
    n = info.shape[0]
    if not (np.all(np.isfinite(info)) and np.all(np.isfinite(grad)) and math.isfinite(rr)):
        return np.full(n + 1, np.nan), np.full((n + 1, n), np.nan)
    norms = np.sqrt(np.diag(info))
    norms[norms == 0.0] = 1.0
    scaled = info / np.outer(norms, norms)
    try:
        root = np.linalg.cholesky(scaled).T * norms  # upper R, R^T R = info
        q = linalg.solve_triangular(root, grad, trans='T')
    except np.linalg.LinAlgError:
        # A singular J^T J: any square root serves, and grad lies in its range.
        w, V = np.linalg.eigh(scaled)
        w = np.clip(w, 0.0, None)
        root = np.sqrt(w)[:, None] * V.T * norms
        keep = w > n * np.finfo(float).eps * max(float(w.max()), 1e-300)
        proj = V.T @ (grad / norms)
        q = np.where(keep, proj / np.where(keep, np.sqrt(w), 1.0), 0.0)
    jac = np.zeros((n + 1, n))
    jac[:n] = root
    res = np.empty(n + 1)
    res[:n] = q
    res[n] = math.sqrt(max(rr - float(q @ q), 0.0))
    return res, jac


def _fill_rows(rows: Array, T: float, K: float, tau: float, x0: float, u: Array, y: Array,
               dt: float, start: int, fixed_tau: bool) -> None:
    """
    Write the Jacobian columns dT, dK, [dtau,] dx0 and the residual y_sim - y into rows.

    ``rows`` is (5, L), or (4, L) with ``fixed_tau``, L = the samples start..stop-1 of y.

    Everything is a combination of three recursive filters of the input,
    Fu = 1/(1 - a q^-1) u[k-d], Dv = 1/(1 - a q^-1) (u[k-d-1] - u[k-d]) and dF/da, the
    filter of the forced response: f = b1 u[k-d] + b2 u[k-d-1] = (b1 + b2) u[k-d] +
    b2 (u[k-d-1] - u[k-d]), so F = (b1 + b2) Fu + b2 Dv, with b1 + b2 = K T (1 - a).
    """
    a, b1, b2, d = fopdt_coefficients(T, K, tau, dt)
    frac = max(tau - d * dt, 0.0)
    if frac < 1e-9 * dt:
        frac = 0.0
    g = math.exp(-(dt - frac) / T)
    length = rows.shape[1]
    lagged = u if d + 1 <= start else np.concatenate([np.zeros(d + 1 - start), u])
    first = start if d + 1 <= start else d + 1
    u1 = lagged[first - d:lagged.size - 1 - d]  # u[k-d] for k = start .. stop-2
    u2 = lagged[first - d - 1:lagged.size - 2 - d]  # u[k-d-1]
    den = [1.0, -a]
    fu = sps.lfilter([1.0], den, u1)
    dv = sps.lfilter([1.0], den, u2 - u1)
    # a^s as exp(s log a), as in simulate_fopdt; 0 once it underflows (s log a < -745).
    # a = 0 when exp(-dt/T) underflows (T below dt/745): a^0 = 1, every later power 0.
    reach = length if a >= 1.0 else min(length, 1) if a <= 0.0 else \
        min(length, int(746.0 / -math.log(a)) + 2)
    steps = np.arange(reach, dtype=float)
    powers = np.exp(steps * math.log(a)) if a > 0.0 else np.ones(reach)
    col_x0 = rows[-2]
    col_x0[:reach] = powers
    col_x0[reach:] = 0.0
    # The residual row holds the forced response F first: dF/da filters it.
    res = rows[-1]
    res[0] = 0.0
    np.multiply(fu, K * T * (1.0 - a), out=res[1:])
    tmp = np.multiply(dv, b2)
    res[1:] += tmp
    col_t = rows[0]
    col_t[:2] = 0.0
    col_t[2:] = sps.lfilter([1.0], den, res[1:-1])  # dF/da
    if x0 != 0.0 and reach > 1:  # d(x0 a^s)/da = x0 s a^(s-1)
        col_t[1:reach] += x0 * steps[1:] * powers[:-1]
    col_t *= a * dt / (T * T)  # da/dT
    # db1/dT + db2/dT = K (1 - a) - K T da/dT; db2/dT below.
    dg_dT = g * (dt - frac) / (T * T)
    db2_dT = K * (g - a) + K * T * (dg_dT - a * dt / (T * T))
    np.multiply(fu, K * (1.0 - a) - K * a * dt / T, out=tmp)
    col_t[1:] += tmp
    np.multiply(dv, db2_dT, out=tmp)
    col_t[1:] += tmp
    col_k = rows[1]
    col_k[0] = 0.0
    np.multiply(fu, T * (1.0 - a), out=col_k[1:])
    np.multiply(dv, T * (g - a), out=tmp)
    col_k[1:] += tmp
    if not fixed_tau:
        # d/dtau of frac: db1/dtau = -K g, db2/dtau = K g.
        rows[2, 0] = 0.0
        np.multiply(dv, K * g, out=rows[2, 1:])
    res[:reach] += x0 * powers
    res -= y
