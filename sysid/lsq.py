"""
Linear least squares and the course's Euler-discretised FOPDT fit.

theta = Phi \\ Y by ``numpy.linalg.lstsq``; the covariance sigma2 (Phi^T Phi)^-1 uses the
dof-corrected residual variance sigma2 = |r|^2 / (N - q).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sysid.errors import IdentificationError

__all__ = ['EulerFit', 'LeastSquaresResult', 'euler_fopdt_ls', 'least_squares']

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
    if not (math.isfinite(dt) and dt > 0):
        raise IdentificationError(f'dt must be a positive sample period in seconds; got {dt!r}')
    d = _delay_samples(tau, dt)
    rows = uu.size - 1 - d
    if rows < 2:
        raise IdentificationError(f'the Euler FOPDT fit needs at least 2 rows after the '
                                  f'{d}-sample delay; {uu.size} samples leave {max(rows, 0)}')
    k = np.arange(d, uu.size - 1)
    result = least_squares(np.column_stack([yy[k], uu[k - d]]), yy[k + 1])
    a, b = (float(v) for v in result.theta)
    if a >= 1.0:
        raise IdentificationError(f'the fitted pole a = {a:.6g} is >= 1, so the data show no '
                                  'positive time constant T; check the delay and the data')
    return EulerFit(T=dt / (1.0 - a), K=b / dt, result=result)


def _delay_samples(tau: float, dt: float) -> int:
    if not (math.isfinite(tau) and tau >= 0):
        raise IdentificationError(f'tau must be a non-negative delay in seconds; got {tau!r}')
    d = round(tau / dt)
    if abs(tau / dt - d) > 1e-9 * max(1.0, tau / dt):
        raise IdentificationError(f'tau = {tau!r} s is not a whole number of samples of '
                                  f'dt = {dt!r} s; the Euler fit needs tau = d*dt')
    return int(d)
