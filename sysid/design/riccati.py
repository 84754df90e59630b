"""
The discrete algebraic Riccati equation by the structure-preserving doubling algorithm.

X = a^T X a - a^T X b (r + b^T X b)^-1 b^T X a + q, in the convention of
``scipy.linalg.solve_discrete_are(a, b, q, r)``. The doubling algorithm (SDA: E. K.-W. Chu,
H.-Y. Fan and W.-W. Lin, "A structure-preserving doubling algorithm for continuous-time
algebraic Riccati equations", Linear Algebra Appl. 396 (2005); the discrete form is its
eq. (2.4)) needs only products and solves, so it is written here with numpy: a Kalman
node solves the equation at start-up, and importing scipy.linalg there costs about 0.2 s
and 25 MB, most of what the node loads beyond a bare rclpy node (bench/NOTES.md).

Where the iteration does not converge, or its result is not the stabilizing solution to
round-off (unit-circle or nearly unobservable modes, q = 0 with an unstable a), the
equation goes to scipy.linalg.solve_discrete_are, imported only then.
tests/sysid/test_startup_numerics.py compares the two.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ['solve_dare']

Array = NDArray[np.float64]

#: Doubling steps before giving up: the error shrinks like rho^(2^k) for the closed-loop
#: spectral radius rho, so 64 steps cover rho up to 1 - 1e-17.
MAX_DOUBLINGS = 64
#: Converged when a step changes X by at most this, relative to |X|.
STEP_RTOL = 1e-14
#: Accepted when the equation's residual is at most this, relative to the size of its terms.
RESIDUAL_RTOL = 1e-11


def solve_dare(a: Array, b: Array, q: Array, r: Array) -> Array:
    """
    Stabilizing solution X of the discrete Riccati equation (``solve_discrete_are``).

    Parameters
    ----------
    a : (n, n) ndarray
        State matrix.
    b : (n, m) ndarray
        Input matrix.
    q : (n, n) ndarray
        Symmetric positive semi-definite weight.
    r : (m, m) ndarray
        Symmetric positive definite weight.

    Returns
    -------
    (n, n) ndarray
        X, symmetric.

    Raises
    ------
    ValueError, numpy.linalg.LinAlgError
        From scipy.linalg.solve_discrete_are when no stabilizing solution exists.

    """
    solution = _doubling(a, b, q, r)
    if solution is not None:
        return solution
    import scipy.linalg  # here: only the cases the doubling does not settle
    return np.asarray(scipy.linalg.solve_discrete_are(a, b, q, r), dtype=float)


def _doubling(a: Array, b: Array, q: Array, r: Array) -> Array | None:
    """X by SDA, or None unless it converged to the stabilizing solution."""
    n = a.shape[0]
    ident = np.eye(n)
    try:
        g_k = b @ np.linalg.solve(r, b.T)
        g_k = 0.5 * (g_k + g_k.T)
        h_k, a_k = np.array(q, dtype=float), np.array(a, dtype=float)
        with np.errstate(all='ignore'):
            for _ in range(MAX_DOUBLINGS):
                w = ident + g_k @ h_k
                w_a = np.linalg.solve(w, a_k)
                w_g = np.linalg.solve(w, g_k)
                h_next = h_k + a_k.T @ h_k @ w_a
                h_next = 0.5 * (h_next + h_next.T)
                g_k = a_k @ w_g @ a_k.T + g_k
                g_k = 0.5 * (g_k + g_k.T)
                a_k = a_k @ w_a
                step = float(np.linalg.norm(h_next - h_k))
                h_k = h_next
                if not np.all(np.isfinite(h_k)):
                    return None
                if step <= STEP_RTOL * float(np.linalg.norm(h_k)):
                    break
            else:
                return None
    except np.linalg.LinAlgError:
        return None
    return h_k if _is_stabilizing(a, b, q, r, h_k) else None


def _is_stabilizing(a: Array, b: Array, q: Array, r: Array, x: Array) -> bool:
    """Return whether x solves the equation to round-off and a - b K is stable (Schur)."""
    s = r + b.T @ x @ b
    try:
        gain = np.linalg.solve(s, b.T @ x @ a)
    except np.linalg.LinAlgError:
        return False
    axa = a.T @ x @ a
    residual = axa - a.T @ x @ b @ gain + q - x
    size = float(np.linalg.norm(axa)) + float(np.linalg.norm(q)) + float(np.linalg.norm(x))
    if not float(np.linalg.norm(residual)) <= RESIDUAL_RTOL * max(size, np.finfo(float).tiny):
        return False
    return bool(np.max(np.abs(np.linalg.eigvals(a - b @ gain)), initial=0.0) < 1.0)
