"""
Offline fast paths of the Kalman filter and the Luenberger observer: whole records at once.

Both estimators run in current (filter) form with a gain M: e_k = y_k - C x_k - D u_k,
x(k|k) = x_k + M_k e_k, x_{k+1} = A x(k|k) + B u_k, where x_k = x(k|k-1). With a fixed
gain M this is the innovation form, a linear time-invariant system driven by [u; y]:

    x_{k+1} = F x_k + H w_k,  F = A - L C,  H = [B - L D, L],  L = A M,  w_k = [u_k; y_k]

and a missing measurement makes that sample x_{k+1} = A x_k + B u_k. The gains and
covariances of the time-varying Kalman filter do not depend on the data, only on which
measurements are missing, so they are computed first
(:func:`sysid.estimators.kalman.kalman_schedule`) with the covariance step of
:class:`sysid.estimators.kalman.KalmanFilter`; once P(k+1|k) stops changing
(:data:`CONVERGED_RTOL`) the steady gain of the recursion is used until the next missing
measurement, from which the recursion runs again.

The LTI stretches are filtered in closed form over blocks of samples (:func:`lti_states`):
within a block the state is F^i s + sum_j F^(i-1-j) H w_j, one matrix product for all
blocks, and only the block boundaries are stepped. ``scipy.signal.lfilter`` works on
single-input single-output transfer functions; going through transfer functions of a
31-state model (the FOPDT plant with its delay chain) loses the 1e-9 agreement with the
step-by-step filter, while the blocked powers of a stable F keep it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ['CONVERGED_RTOL', 'FROZEN', 'KalmanSchedule', 'MISSING', 'converged', 'filter_record',
           'lti_states', 'normalized_innovations', 'steady_cholesky_nis']

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The time-varying recursion is frozen once max|P(k+1|k) - P(k|k-1)| <= CONVERGED_RTOL *
#: max|P(k|k-1)|, i.e. P has reached its floating-point fixed point up to ~50 ulp; the gain
#: error left is then below 1e-14 relative, far inside the 1e-9 agreement with stepping.
CONVERGED_RTOL = 1e-14


def converged(P_next: Array, P: Array) -> bool:
    """Whether the covariance recursion has converged from P(k|k-1) to P(k+1|k)."""
    return bool(np.max(np.abs(P_next - P)) <= CONVERGED_RTOL * np.max(np.abs(P)))


# Stretches shorter than this many blocks are stepped directly (the set-up costs more).
_MIN_BLOCKS = 2


def _block_size(n: int) -> int:
    # Work per sample grows with block * n; the stepped boundaries (a Python loop) with
    # N / block. Measured on the tank (n = 2) and the 31-state FOPDT model.
    return 64 if n <= 2 else 32 if n <= 4 else 16 if n <= 12 else 8


def lti_states(F: Array, H: Array, w: Array, x0: Array) -> Array:
    """
    States of x_{k+1} = F x_k + H w_k from x_0 over a whole record.

    Parameters
    ----------
    F : (n, n) ndarray
        Transition matrix; stable (spectral radius < 1) for the blocked evaluation.
    H : (n, q) ndarray
        Input matrix.
    w : (N, q) ndarray
        Inputs, time-major.
    x0 : (n,) ndarray
        Initial state.

    Returns
    -------
    (N + 1, n) ndarray
        x_0 .. x_N.

    """
    N, n = len(w), F.shape[0]
    out = np.empty((N + 1, n))
    out[0] = x0
    block = _block_size(n)
    nb = N // block if N >= _MIN_BLOCKS * block else 0
    if nb:
        q = H.shape[1]
        powers = np.empty((block + 1, n, n))
        powers[0] = np.eye(n)
        for i in range(1, block + 1):
            powers[i] = F @ powers[i - 1]
        impulse = powers[:block] @ H  # F^i H, (block, n, q)
        # Toeplitz map from a block's inputs (block * q) to its zero-state states (block * n).
        toeplitz = np.zeros((block, q, block, n))
        for i in range(1, block + 1):
            for j in range(i):
                toeplitz[j, :, i - 1, :] = impulse[i - 1 - j].T
        zero_state = (w[:nb * block].reshape(nb, block * q)
                      @ toeplitz.reshape(block * q, block * n)).reshape(nb, block, n)
        starts = np.empty((nb, n))
        s, jump = np.array(x0, dtype=float), powers[block]
        for b in range(nb):
            starts[b] = s
            s = jump @ s + zero_state[b, -1]
        free = (starts @ powers[1:].transpose(2, 0, 1).reshape(n, block * n))
        out[1:nb * block + 1] = (free.reshape(nb, block, n) + zero_state).reshape(-1, n)
    drive = w[nb * block:] @ H.T
    x = out[nb * block]
    for k in range(len(drive)):
        x = F @ x + drive[k]
        out[nb * block + k + 1] = x
    return out


def _runs(labels: IntArray) -> list[tuple[int, int, int]]:
    """Split labels into runs of equal values: (start, stop, label)."""
    if labels.size == 0:
        return []
    edges = np.flatnonzero(np.diff(labels)) + 1
    starts = np.concatenate([[0], edges])
    stops = np.concatenate([edges, [labels.size]])
    return [(int(a), int(b), int(labels[a])) for a, b in zip(starts, stops)]


# Gain labels of a sample: the frozen (steady) gain, a missing measurement, or >= 1 for a
# gain of the transient recursion (index into KalmanSchedule.gains).
FROZEN = 0
MISSING = -1


@dataclass(frozen=True)
class KalmanSchedule:
    """
    Gains and covariances of a Kalman filter over a record, from its missing-data pattern.

    Attributes
    ----------
    label : (N,) ndarray of int
        Per sample: 0 the frozen gain, -1 a missing measurement, j >= 1 transient gain j.
    gains : (J + 1, n, p) ndarray
        Filter gains M; ``gains[0]`` is the frozen one.
    P_prior, P_post, P_pred, S : (N, n, n), (N, n, n), (N, n, n), (N, p, p) ndarray
        P(k|k-1), P(k|k), P(k+1|k) and the innovation covariance C P(k|k-1) C^T + R.

    """

    label: IntArray
    gains: Array
    P_prior: Array
    P_post: Array
    P_pred: Array
    S: Array


def filter_record(A: Array, B: Array, C: Array, D: Array, label: IntArray, gains: Array,
                  u: Array, y: Array, x0: Array) -> tuple[Array, Array, Array]:
    """
    Run the current-form filter with scheduled gains over a record.

    Parameters
    ----------
    A, B, C, D : ndarray
        Discrete model matrices, (n, n), (n, m), (p, n), (p, m).
    label : (N,) ndarray of int
        Gain per sample, as :attr:`KalmanSchedule.label`.
    gains : (J + 1, n, p) ndarray
        Gains; ``gains[0]`` is used by the LTI stretches.
    u : (N, m) ndarray
        Inputs (held already).
    y : (N, p) ndarray
        Measurements; ignored where label is -1.
    x0 : (n,) ndarray
        x(0|-1).

    Returns
    -------
    x_prior, x_post, innovation : (N + 1, n), (N, n), (N, p) ndarray
        x(k|k-1) for k = 0..N (the last is x(N|N-1)), x(k|k) and e_k (NaN where the
        measurement is missing).

    """
    N, n = len(u), A.shape[0]
    x_prior = np.empty((N + 1, n))
    x_prior[0] = x0
    M0 = gains[0]
    L0 = A @ M0
    F0, H0 = A - L0 @ C, np.hstack([B - L0 @ D, L0])
    for start, stop, lab in _runs(label):
        x = x_prior[start]
        if lab == FROZEN and stop - start >= _MIN_BLOCKS * _block_size(n):
            w = np.hstack([u[start:stop], y[start:stop]])
            x_prior[start:stop + 1] = lti_states(F0, H0, w, x)
            continue
        for k in range(start, stop):
            if label[k] == MISSING:
                x = A @ x + B @ u[k]
            else:
                M = gains[label[k]]
                x = A @ (x + M @ (y[k] - C @ x - D @ u[k])) + B @ u[k]
            x_prior[k + 1] = x
    prior = x_prior[:-1]
    innovation = y - prior @ C.T
    if np.any(D):
        innovation -= u @ D.T
    innovation[label == MISSING] = np.nan
    x_post = prior.copy()
    present = label != MISSING
    if present.any():
        lab = label[present]
        if np.all(lab == FROZEN):
            x_post[present] += innovation[present] @ M0.T
        else:
            x_post[present] += np.einsum('kij,kj->ki', gains[lab], innovation[present])
    return x_prior, x_post, innovation


def normalized_innovations(innovation: Array, S: Array) -> Array:
    """
    NIS e_k^T S_k^-1 e_k per sample (NaN where e_k is NaN).

    Parameters
    ----------
    innovation : (N, p) ndarray
        Innovations.
    S : (N, p, p) ndarray
        Their covariances (positive definite).

    Returns
    -------
    (N,) ndarray
        Normalised innovation squared.

    """
    out = np.full(len(innovation), np.nan)
    ok = ~np.isnan(innovation).any(axis=1)
    if ok.any():
        e = innovation[ok]
        solved = np.linalg.solve(S[ok], e[:, :, None])[:, :, 0]
        out[ok] = np.einsum('ki,ki->k', e, solved)
    return out


def steady_cholesky_nis(innovation: Array, S: Array) -> Array:
    """NIS for one constant S (p, p): one Cholesky factor for the whole record."""
    out = np.full(len(innovation), np.nan)
    ok = ~np.isnan(innovation).any(axis=1)
    if ok.any():
        import scipy.linalg  # here: offline only; a node's start-up needs no scipy
        factor = scipy.linalg.cho_factor(S)
        e = innovation[ok]
        out[ok] = np.einsum('ki,ik->k', e, scipy.linalg.cho_solve(factor, e.T))
    return out
