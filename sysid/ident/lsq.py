r"""
Linear least squares with the covariance of the estimate.

theta = Phi \ Y (MATLAB's notation) by ``numpy.linalg.lstsq``; the covariance
sigma2 (Phi^T Phi)^-1 uses the dof-corrected residual variance sigma2 = |r|^2 / (N - q).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sysid.errors import IdentificationError

__all__ = ['LeastSquaresResult', 'least_squares']

Array = NDArray[np.float64]


@dataclass(frozen=True)
class LeastSquaresResult:
    """
    Result of :func:`least_squares`.

    Attributes
    ----------
    theta : (q,) or (q, r) ndarray
        Parameter estimate (one column per column of Y).
    residuals : (N,) or (N, r) ndarray
        Y - Phi theta.
    sigma2 : float or (r,) ndarray
        Residual variance |r|^2 / (N - q); NaN when N == q (no degrees of freedom left).
    covariance : (q, q) or (r, q, q) ndarray
        sigma2 (Phi^T Phi)^-1, the covariance of theta under white residuals.
    rank : int
        Rank of Phi (always q: a rank-deficient Phi raises).

    """

    theta: Array
    residuals: Array
    sigma2: Any
    covariance: Array
    rank: int


def least_squares(Phi: Any, Y: Any) -> LeastSquaresResult:
    """
    Solve min |Y - Phi theta|^2 with ``numpy.linalg.lstsq``.

    Parameters
    ----------
    Phi : (N, q) array_like
        Regressor matrix, one row per equation.
    Y : (N,) or (N, r) array_like
        Targets.

    Returns
    -------
    LeastSquaresResult
        Estimate, residuals, residual variance, covariance and rank.

    """
    phi, y = np.asarray(Phi, dtype=float), np.asarray(Y, dtype=float)
    if phi.ndim != 2 or y.ndim not in (1, 2) or y.shape[0] != phi.shape[0]:
        raise IdentificationError(f'Phi must be (N, q) and Y (N,) or (N, r) with the same N; '
                                  f'got {phi.shape} and {y.shape}')
    if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(y))):
        raise IdentificationError('Phi and Y must be finite (the data contain NaN or inf)')
    N, q = phi.shape
    if N < q:
        raise IdentificationError(f'least squares needs at least as many rows as parameters: '
                                  f'{N} rows for {q} parameters; use more data')
    theta, _, rank, _ = np.linalg.lstsq(phi, y, rcond=None)
    if rank < q:
        raise IdentificationError(f'the regressor matrix Phi is rank deficient (rank {rank} < '
                                  f'{q} parameters): the data do not excite every parameter, '
                                  'e.g. the input is constant')
    residuals = y - phi @ theta
    dof = N - q
    sigma2 = np.sum(residuals ** 2, axis=0) / dof if dof else np.full(y.shape[1:], np.nan)
    inv = np.linalg.inv(phi.T @ phi)
    cov = inv * sigma2 if y.ndim == 1 else np.asarray(sigma2)[:, None, None] * inv
    return LeastSquaresResult(theta=theta, residuals=residuals,
                              sigma2=float(sigma2) if y.ndim == 1 else sigma2,
                              covariance=cov, rank=int(rank))
