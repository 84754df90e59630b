"""
The matrix exponential by scaling and squaring with Pade approximants (Higham 2005), numpy only.

Written by hand instead of calling ``scipy.linalg.expm`` because a node discretizes its
continuous model at start-up, and importing scipy.linalg is most of what a node loads
beyond a bare rclpy node: about 0.2 s and 25 MB (bench/NOTES.md). It is the algorithm of
N. J. Higham, "The scaling and squaring method for the matrix exponential revisited",
SIAM J. Matrix Anal. Appl. 26 (2005), the one scipy's expm refines (Al-Mohy and Higham
2009); tests/sysid/test_startup_numerics.py compares the two.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ['expm']

Array = NDArray[np.float64]

# Largest 1-norm for which the degree-m Pade approximant is accurate to double precision
# (Higham 2005, table 2.3), and the approximants' coefficients b_0 ... b_m.
_THETA = {3: 1.495585217958292e-2, 5: 2.539398330063230e-1, 7: 9.504178996162932e-1,
          9: 2.097847961257068e0, 13: 5.371920351148152e0}
_PADE = {
    3: (120.0, 60.0, 12.0, 1.0),
    5: (30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0),
    7: (17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0),
    9: (17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0, 2162160.0,
        110880.0, 3960.0, 90.0, 1.0),
    13: (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
         129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
         40840800.0, 960960.0, 16380.0, 182.0, 1.0),
}


def expm(a: Array) -> Array:
    """
    Matrix exponential exp(a) of a square real matrix.

    Parameters
    ----------
    a : (n, n) ndarray
        The matrix.

    Returns
    -------
    (n, n) ndarray
        exp(a); non-finite entries if it overflows (the caller checks).

    """
    a = np.asarray(a, dtype=float)
    n = a.shape[0]
    if n == 0:
        return np.zeros((0, 0))
    norm = float(np.max(np.sum(np.abs(a), axis=0)))
    if not math.isfinite(norm):
        return np.full((n, n), np.nan)
    for degree in (3, 5, 7, 9):
        if norm <= _THETA[degree]:
            return _pade_quotient(*_odd_pade(a, degree))
    squarings = max(0, math.ceil(math.log2(norm / _THETA[13])))
    result = _pade_quotient(*_pade13(np.ldexp(a, -squarings)))
    for _ in range(squarings):
        result = result @ result
    return result


def _odd_pade(a: Array, degree: int) -> tuple[Array, Array]:
    """U (odd part) and V (even part) of the degree-3..9 Pade approximant."""
    b = _PADE[degree]
    ident = np.eye(a.shape[0])
    a2 = a @ a
    power = ident
    odd = b[1] * ident
    even = b[0] * ident
    for k in range(2, degree + 1, 2):
        power = power @ a2
        odd = odd + b[k + 1] * power
        even = even + b[k] * power
    return a @ odd, even


def _pade13(a: Array) -> tuple[Array, Array]:
    """U and V of the degree-13 approximant, with Higham's grouping (6 products)."""
    b = _PADE[13]
    ident = np.eye(a.shape[0])
    a2 = a @ a
    a4 = a2 @ a2
    a6 = a4 @ a2
    odd = a6 @ (b[13] * a6 + b[11] * a4 + b[9] * a2) + b[7] * a6 + b[5] * a4 + b[3] * a2 \
        + b[1] * ident
    even = a6 @ (b[12] * a6 + b[10] * a4 + b[8] * a2) + b[6] * a6 + b[4] * a4 + b[2] * a2 \
        + b[0] * ident
    return a @ odd, even


def _pade_quotient(odd: Array, even: Array) -> Array:
    """(V - U)^-1 (V + U)."""
    return np.asarray(np.linalg.solve(even - odd, even + odd), dtype=float)
