"""
The identified innovation-form model :class:`SubspaceModel` and its simulation.

x[k+1] = A x + B u + K e, y = C x + D u + e; outputs are filtered with
:func:`filter_state_space` (compiled ``lfilter``), which the validation of every linear
model uses too (:mod:`sysid.ident.validation.compare`).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal as sps

from sysid.errors import ConfigError, IdentificationError
from sysid.models.statespace import LinearModel

__all__ = ['SubspaceModel', 'as_signals', 'filter_state_space', 'free_response']

Array = NDArray[np.float64]


def as_signals(x: ArrayLike, name: str) -> Array:
    """Return x as (N, k) finite floats; (N,) is one signal."""
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ConfigError(f'{name} must be (N,) or (N, k); got shape {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise IdentificationError(f'{name} must be finite; remove NaN samples first')
    return arr


def filter_state_space(A: Array, B: Array, C: Array, D: Array, u: Array) -> Array:
    """
    Output (N, p) of x[k+1] = A x + B u, y = C x + D u from x0 = 0, through ``lfilter``.

    ``scipy.signal.dlsim`` steps in a Python loop; converting each input channel to a
    transfer function (``scipy.signal.ss2tf``) and filtering is O(N) in compiled code.
    Fine for the small orders identified here (the ss2tf conversion loses accuracy for
    orders far above 10).

    """
    N = u.shape[0]
    out = np.zeros((N, C.shape[0]))
    for c in range(B.shape[1]):
        num, den = sps.ss2tf(A, B[:, [c]], C, D[:, [c]])
        for q in range(C.shape[0]):
            out[:, q] += sps.lfilter(num[q], den, u[:, c])
    return out


@dataclass(frozen=True)
class SubspaceModel:
    """
    An identified innovation-form model x[k+1] = A x + B u + K e, y = C x + D u + e.

    Attributes
    ----------
    model : LinearModel
        A, B, C, D at ``dt``, G = I (the process noise of the kalman node's model).
    K : (n, p) ndarray
        Innovation (predictor) gain.
    Q, R, S : ndarray
        Noise covariances of w = K e and v = e: Q = K R K^T (n, n), R = cov(e) (p, p),
        S = K R (n, p).
    x0 : (n,) ndarray
        Initial state estimated with B and D.
    singular_values : ndarray
        Singular values of the weighted projection (the order is read from their drop).
    order : int
        Chosen order n.
    method : str
        'n4sid', 'moesp' or 'cva'.
    horizon : int
        Block rows i.
    u0, y0 : (m,), (p,) ndarray
        Operating point.
    notes : tuple of str
        What was adjusted (stability).

    """

    model: LinearModel
    K: Array
    Q: Array
    R: Array
    S: Array
    x0: Array
    singular_values: Array
    order: int
    method: str
    horizon: int
    u0: Array
    y0: Array
    notes: tuple[str, ...] = ()

    def simulate(self, u: ArrayLike, x0: ArrayLike | None = None) -> Array:
        """Free-run output (N, p) in absolute units from x0 (default: the estimated one)."""
        uu = as_signals(u, 'u') - self.u0
        m = self.model
        start = self.x0 if x0 is None else np.asarray(x0, dtype=float)
        free = free_response(m.A, m.C, start, uu.shape[0])
        return np.asarray(filter_state_space(m.A, m.B, m.C, m.D, uu) + free + self.y0,
                          dtype=float)


    def rescaled(self, u_scale: ArrayLike, y_scale: ArrayLike) -> SubspaceModel:
        """
        Return the model of the signals diag(u_scale) u and diag(y_scale) y.

        With u = Su u_n, y = Sy y_n and e = Sy e_n (the state unchanged): B Su^-1,
        Sy C, Sy D Su^-1, K Sy^-1, R = Sy R Sy, S = K R (new), Q = K R K^T (unchanged);
        x0, the singular values (those of the normalized problem) and the operating point
        (already physical) are kept.

        Parameters
        ----------
        u_scale : (m,) array_like
            Positive factors the inputs were divided by.
        y_scale : (p,) array_like
            Positive factors the outputs were divided by.

        """
        m = self.model
        su = np.asarray(u_scale, dtype=float).reshape(-1)
        sy = np.asarray(y_scale, dtype=float).reshape(-1)
        if su.size != m.m or sy.size != m.p or np.any(su <= 0) or np.any(sy <= 0):
            raise ConfigError(f'scale factors must be {m.m} and {m.p} positive numbers; got '
                              f'{su.tolist()} and {sy.tolist()}')
        K = self.K / sy[None, :]
        R = self.R * np.outer(sy, sy)
        model = LinearModel.from_matrices(m.A, m.B / su[None, :], m.C * sy[:, None],
                                          m.D * sy[:, None] / su[None, :], m.G, dt=m.dt,
                                          state_names=m.state_names,
                                          input_names=m.input_names,
                                          output_names=m.output_names)
        return replace(self, model=model, K=K, R=R, S=K @ R, Q=K @ R @ K.T,
                       notes=self.notes + ('fitted on data divided by u '
                                           f'{", ".join(f"{v:.6g}" for v in su)}, y '
                                           f'{", ".join(f"{v:.6g}" for v in sy)}; scaled '
                                           'back',))


def free_response(A: Array, C: Array, x0: Array, N: int) -> Array:
    """C A^k x0 for k = 0..N-1, (N, p)."""
    impulse = np.zeros((N, 1))
    impulse[0, 0] = 1.0
    return filter_state_space(A, (A @ x0).reshape(-1, 1), C, (C @ x0).reshape(-1, 1),
                              impulse)


