"""
Subspace identification of the innovation form x[k+1] = A x + B u + K e, y = C x + D u + e.

The three classic weightings of the oblique projection of the future outputs on the past
data along the future inputs (Van Overschee and De Moor, 1996):

- 'n4sid': W1 = I, W2 = I;
- 'moesp': W1 = I, W2 = the projection on the orthogonal complement of the future inputs;
- 'cva': W1 = (Y_f Pi Y_f^T)^(-1/2) (canonical correlations), W2 as for moesp.

Everything works on the triangular factor L of the LQ decomposition of the block Hankel
data matrix, never on the (j x j) projections: L comes from a QR factorization of the
transposed Hankel matrix built and reduced in chunks of rows (``numpy.linalg.qr``), so the
memory is a few chunks of the data, independent of how many samples there are. A and C
follow from the shift invariance of the extended observability matrix; B, D and the
initial state from one linear least-squares fit of the output equation; K from the
residual's innovations (a long AR model gives them, then K by linear least squares,
the Hannan-Rissanen idea applied to the stochastic part); noise covariances
R = cov(e), Q = K R K^T, S = K R. Written by hand: neither scipy nor python-control has
subspace identification.
"""
from __future__ import annotations

from functools import cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import linalg
from scipy import signal as sps
from scipy.linalg import lapack
from threadpoolctl import ThreadpoolController

from sysid.errors import ConfigError, IdentificationError
from sysid.ident.subspace.model import as_signals, filter_state_space, free_response, SubspaceModel
from sysid.models.statespace import LinearModel

__all__ = ['SUBSPACE_METHODS', 'fit_subspace', 'hankel_lq']

Array = NDArray[np.float64]

SUBSPACE_METHODS = ('n4sid', 'moesp', 'cva')
# Rows of the transposed Hankel matrix per QR step: bounds the working memory.
_CHUNK = 8192


@cache
def _blas() -> ThreadpoolController:
    """Return the BLAS libraries loaded in this process (found once: that scans them)."""
    return ThreadpoolController()


def hankel_lq(u: Array, y: Array, horizon: int) -> Array:
    """
    Return L (lower triangular) of [U_f; U_p; Y_p; Y_f] / sqrt(j) = L Q^T.

    The block Hankel rows have ``horizon`` blocks each (past and future), j = N - 2 i + 1
    columns. Its transpose is formed chunk by chunk and folded into the R factor of a QR
    factorization, so the peak memory is O(chunk x rows), not O(N x rows) or O(j^2).
    The QRs run on one BLAS thread (``threadpoolctl``, for the whole process while they
    run): a chunk of 8192 x 2 i (m + p) is too narrow for OpenBLAS's threads to gain, and
    on cores shared with other work they made it several times slower
    (bench/bench_subspace.py). :func:`fit_subspace` does the same for its least squares
    over the record.

    Parameters
    ----------
    u : (N, m) ndarray
        Inputs.
    y : (N, p) ndarray
        Outputs.
    horizon : int
        Block rows i of the past and of the future.

    Returns
    -------
    (2 i (m + p), 2 i (m + p)) ndarray
        L, with rows in the order U_f, U_p, Y_p, Y_f.

    """
    i = horizon
    N, m = u.shape
    p = y.shape[1]
    j = N - 2 * i + 1
    rows = 2 * i * (m + p)
    r_acc = np.zeros((0, rows))
    with _blas().limit(limits=1, user_api='blas'):
        r_acc = _fold_chunks(u, y, i, j, r_acc)
    # Pad to square when the first chunks had fewer rows than columns.
    if r_acc.shape[0] < rows:
        r_acc = np.vstack([r_acc, np.zeros((rows - r_acc.shape[0], rows))])
    return np.asarray(r_acc.T / np.sqrt(j), dtype=float)


def _fold_chunks(u: Array, y: Array, i: int, j: int, r_acc: Array) -> Array:
    """Fold the Hankel rows, chunk by chunk, into the R factor r_acc; return it."""
    rows = r_acc.shape[1]
    for start in range(0, j, _CHUNK):
        stop = min(start + _CHUNK, j)
        # Fortran order: LAPACK's QR then works in place (about 4x faster than a copy).
        work = np.empty((r_acc.shape[0] + stop - start, rows), order='F')
        work[:r_acc.shape[0]] = r_acc
        below = work[r_acc.shape[0]:]
        col = 0
        for sig, offset in ((u, i), (u, 0), (y, 0), (y, i)):
            for r in range(i):
                k = sig.shape[1]
                below[:, col:col + k] = sig[start + offset + r:stop + offset + r]
                col += k
        # LAPACK's geqrf itself: scipy.linalg.qr(mode='r') would also zero the whole
        # chunk below the diagonal (triu of chunk x rows) only for us to drop those rows.
        geqrf, = lapack.get_lapack_funcs(('geqrf',), (work,))
        factored = geqrf(work, overwrite_a=True)[0]
        r_acc = np.triu(factored[:min(factored.shape[0], rows)])
    return r_acc


def _choose_order(sv: Array, max_order: int) -> int:
    """Return the order where log10 of the singular values drops most (at least 1)."""
    top = min(max_order, sv.size - 1)
    if top < 1:
        return 1
    logs = np.log10(np.maximum(sv[:top + 1], 1e-300))
    return int(np.argmax(logs[:-1] - logs[1:])) + 1


def fit_subspace(u: ArrayLike, y: ArrayLike, *, dt: float, order: int | None = None,
                 method: str = 'n4sid', horizon: int | None = None, max_order: int = 10,
                 stable: bool = False, feedthrough: bool = True, u0: ArrayLike | None = None,
                 y0: ArrayLike | None = None) -> SubspaceModel:
    """
    Identify A, B, C, D, K and the noise covariances by a subspace method.

    Parameters
    ----------
    u : (N,) or (N, m) array_like
        Input deviations from the operating point.
    y : (N,) or (N, p) array_like
        Output deviations from the operating point.
    dt : float
        Sample period [s].
    order : int, optional
        Model order n; default: the largest drop of the singular values up to max_order.
    method : str
        'n4sid', 'moesp' or 'cva'.
    horizon : int, optional
        Block rows i of past and future (> n); default max(2 max_order, 10) // p.
    max_order : int
        Largest order considered by the automatic choice.
    stable : bool
        Guarantee |eig(A)| < 1 by Maciejowski's zero-padded shift (A = Gamma^+ [Gamma_down;
        0]) when the plain shift estimate is unstable.
    feedthrough : bool
        Estimate D; False fixes D = 0 (a sampled plant with at least one sample of delay,
        which keeps a model with delay states numerically observable).
    u0, y0 : array_like, optional
        Operating point stored with the model (default zeros).

    Returns
    -------
    SubspaceModel
        The model, gains, covariances, singular values and initial state.

    """
    if method not in SUBSPACE_METHODS:
        raise ConfigError(f'method must be one of {", ".join(SUBSPACE_METHODS)}; got {method!r}')
    uu, yy = as_signals(u, 'u'), as_signals(y, 'y')
    if uu.shape[0] != yy.shape[0]:
        raise IdentificationError(f'u and y must have the same number of samples; got '
                                  f'{uu.shape[0]} and {yy.shape[0]}')
    N, m = uu.shape
    p = yy.shape[1]
    i = horizon if horizon is not None else max(2 * max_order, 10) // p
    if order is not None and order < 1:
        raise ConfigError(f'order must be >= 1; got {order}')
    if order is not None and order >= i * p:
        raise ConfigError(f'order {order} needs a horizon above {order // p}; give a larger '
                          'horizon')
    if N - 2 * i + 1 < 2 * i * (m + p) + 10:
        raise IdentificationError(f'{N} samples are too few for horizon {i}: need more than '
                                  f'{2 * i * (m + p) + 2 * i + 9}')
    if np.all(np.ptp(uu, axis=0) == 0):
        raise IdentificationError('the input is constant, so it does not excite the plant: '
                                  'use a step, PRBS, multisine or chirp input')
    L = hankel_lq(uu, yy, i)
    r1, r2 = i * m, i * (m + p)
    L22 = L[r1:r1 + r2, r1:r1 + r2]
    L21 = L[r1:r1 + r2, :r1]
    L32 = L[r1 + r2:, r1:r1 + r2]
    L33 = L[r1 + r2:, r1 + r2:]
    proj = L32 @ np.linalg.pinv(L22, rcond=1e-12)
    w1_inv = np.eye(i * p)
    if method == 'n4sid':
        mat = proj @ np.hstack([L21, L22])
    else:
        mat = proj @ L22
        if method == 'cva':
            cov_f = L32 @ L32.T + L33 @ L33.T
            w1 = np.real(linalg.inv(linalg.sqrtm(cov_f)))
            w1_inv = np.real(linalg.sqrtm(cov_f))
            mat = w1 @ mat
    U, sv, _ = np.linalg.svd(mat)
    n = order if order is not None else _choose_order(sv, min(max_order, i * p - 1))
    gamma = w1_inv @ U[:, :n] * np.sqrt(sv[:n])
    C = gamma[:p]
    A = np.linalg.lstsq(gamma[:-p], gamma[p:], rcond=None)[0]
    notes: list[str] = []
    if stable and np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        A = np.linalg.lstsq(gamma, np.vstack([gamma[p:], np.zeros((p, n))]), rcond=None)[0]
        notes.append('A was unstable; re-estimated with the zero-padded shift (stable)')
    with _blas().limit(limits=1, user_api='blas'):  # N-long least squares: see hankel_lq
        B, D, x0 = _input_matrices(A, C, uu, yy, feedthrough)
        det = filter_state_space(A, B, C, D, uu) + free_response(A, C, x0, N)
        K, R = _innovation_gain(A, C, yy - det)
    model = LinearModel.from_matrices(A, B, C, D, dt=dt)
    return SubspaceModel(model=model, K=K, Q=K @ R @ K.T, R=R, S=K @ R, x0=x0,
                         singular_values=sv, order=n, method=method, horizon=i,
                         u0=np.zeros(m) if u0 is None else np.asarray(u0, float).reshape(m),
                         y0=np.zeros(p) if y0 is None else np.asarray(y0, float).reshape(p),
                         notes=tuple(notes))


def _input_matrices(A: Array, C: Array, u: Array, y: Array,
                    feedthrough: bool = True) -> tuple[Array, Array, Array]:
    """B, D and x0 from y = C A^k x0 + sum C A^(k-1-j) B u_j + D u_k by least squares."""
    N, m = u.shape
    n, p = A.shape[0], C.shape[0]
    cols: list[Array] = []
    eye = np.eye(n)
    for s in range(n):  # x0 entries
        cols.append(free_response(A, C, eye[s], N).reshape(-1))
    zero_d = np.zeros((p, 1))
    for s in range(n):  # B[s, c]
        num, den = sps.ss2tf(A, eye[:, [s]], C, zero_d)
        for c in range(m):
            cols.append(np.column_stack([sps.lfilter(num[q], den, u[:, c])
                                         for q in range(p)]).reshape(-1))
    for q in range(p if feedthrough else 0):  # D[q, c]
        for c in range(m):
            col = np.zeros((N, p))
            col[:, q] = u[:, c]
            cols.append(col.reshape(-1))
    phi = np.column_stack(cols)
    theta = np.linalg.lstsq(phi, y.reshape(-1), rcond=None)[0]
    x0 = theta[:n]
    B = theta[n:n + n * m].reshape(n, m)
    D = theta[n + n * m:].reshape(p, m) if feedthrough else np.zeros((p, m))
    return np.asarray(B, dtype=float), np.asarray(D, dtype=float), np.asarray(x0, dtype=float)


def _innovation_gain(A: Array, C: Array, r: Array) -> tuple[Array, Array]:
    """K and R = cov(e) for r = C x + e, x[k+1] = A x + K e (the stochastic part)."""
    N, p = r.shape
    n = A.shape[0]
    lags = max(2 * n + 2, 10)
    t = np.arange(lags, N)
    phi = np.hstack([r[t - k] for k in range(1, lags + 1)])
    coef = np.linalg.lstsq(phi, r[t], rcond=None)[0]
    e = np.zeros_like(r)
    e[t] = r[t] - phi @ coef
    eye = np.eye(n)
    zero_d = np.zeros((p, 1))
    cols = []
    for s in range(n):
        num, den = sps.ss2tf(A, eye[:, [s]], C, zero_d)
        for c in range(p):
            cols.append(np.column_stack([sps.lfilter(num[q], den, e[:, c])
                                         for q in range(p)])[lags:].reshape(-1))
    target = (r[lags:] - e[lags:]).reshape(-1)
    k_vec = np.linalg.lstsq(np.column_stack(cols), target, rcond=None)[0]
    K = k_vec.reshape(n, p)
    # A predictor A - K C outside the unit circle would diverge: shrink K until it is stable.
    for _ in range(20):
        if np.max(np.abs(np.linalg.eigvals(A - K @ C))) < 1.0:
            break
        K = 0.8 * K
    innov = r - filter_state_space(A - K @ C, K, C, np.zeros((p, p)), r)
    R = np.atleast_2d(np.cov(innov[lags:].T))
    return K, R
