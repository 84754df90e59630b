"""
The data update of a linear filter's step (Kalman filter, observer) as one product.

A step of either filter is e = y - C x - D u, x(k|k) = x + M e, x(k+1|k) = A x(k|k) + B u,
linear in z = [x(k|k-1); u_k; y_k]: [e; x(k|k); x(k+1|k)] = W z. For the few-state models a
node runs, each numpy call costs more than its arithmetic, and one product of a W kept
while the gain M does not change costs a sixth of the six products and sums. numpy has no
such fused small-matrix step, hence this module.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sysid.models.statespace import LinearModel

__all__ = ['DataUpdate', 'data_update_matrix']

Array = NDArray[np.float64]


def data_update_matrix(model: LinearModel, M: Array) -> Array:
    """
    Return W, (p + 2n, n + m + p), with [e; x(k|k); x(k+1|k)] = W [x(k|k-1); u_k; y_k].

    Parameters
    ----------
    model : LinearModel
        The discrete model (A, B, C, D).
    M : (n, p) ndarray
        Filter gain: x(k|k) = x(k|k-1) + M e_k.

    """
    n, m, p = model.n, model.m, model.p
    innovation = np.hstack((-model.C, -model.D, np.eye(p)))
    x_post = np.hstack((np.eye(n), np.zeros((n, m + p)))) + M @ innovation
    x_pred = model.A @ x_post + np.hstack((np.zeros((n, n)), model.B, np.zeros((n, p))))
    return np.vstack((innovation, x_post, x_pred))


class DataUpdate:
    """
    The data update of one model, its W rebuilt only when the gain is another array.

    Parameters
    ----------
    model : LinearModel
        The discrete model.

    """

    def __init__(self, model: LinearModel) -> None:
        self.model = model
        self._gain: Array | None = None
        self._W = np.zeros((0, 0))

    def prepare(self, M: Array) -> None:
        """Build W for gain ``M`` now (a node: after publishing, before the next sample)."""
        if M is not self._gain:
            self._W, self._gain = data_update_matrix(self.model, M), M

    def __call__(self, M: Array, x: Array, u: Array, y: Array) -> tuple[Array, Array, Array]:
        """
        Return e_k, x(k|k) and x(k+1|k) for gain ``M`` from x(k|k-1), u_k and y_k.

        The three are views of one new array.

        """
        self.prepare(M)
        p, n = self.model.p, self.model.n
        out = self._W @ np.concatenate((x, u, y))
        return out[:p], out[p:p + n], out[p + n:]
