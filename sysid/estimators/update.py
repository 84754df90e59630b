"""
The data update of a linear filter's step (Kalman filter, observer) as one product.

A step of either filter is e = y - C x - D u, x(k|k) = x + M e, x(k+1|k) = A x(k|k) + B u,
linear in z = [x(k|k-1); u_k; y_k]: [e; x(k|k); x(k+1|k)] = W z. For the few-state models a
node runs, each numpy call costs more than its arithmetic, and one product of a W kept
while the gain M does not change costs a sixth of the six products and sums. numpy has no
such fused small-matrix step, hence this module.

Without feedthrough (D = 0) e and x(k|k) do not depend on u_k: a node corrects with a
measurement as soon as it arrives, publishes x(k|k), and predicts once the input is known
(:class:`Deferred`); the two parts are the same rows of the same W, so the numbers are those
of one step.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_vector
from sysid.models.statespace import LinearModel

__all__ = ['DataUpdate', 'Deferred', 'DeferredPrediction', 'check_step_order',
           'data_update_matrix']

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


class Deferred(NamedTuple):
    """A step corrected before its input was known: what predicting it needs."""

    x_prior: Array
    y: Array | None
    gain: Array


def check_step_order(model: LinearModel, deferred: Deferred | None, u: object) -> None:
    """Refuse a step while one waits for its input, and one without u_k when D is not 0."""
    if deferred is not None:
        raise RuntimeError('a step waits for its input: finish() it before the next step')
    if u is None and model.has_feedthrough:
        raise ValueError('a step without its input needs a model without feedthrough (D = 0)')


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
        self._no_input = np.zeros(model.m)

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

    def correct(self, M: Array, x: Array, y: Array) -> tuple[Array, Array]:
        """
        Return e_k and x(k|k) without u_k (a model without feedthrough: D = 0).

        The rows of W that :meth:`__call__` uses for them, whose u_k columns are zero.

        """
        self.prepare(M)
        p, n = self.model.p, self.model.n
        out = self._W[:p + n] @ np.concatenate((x, self._no_input, y))
        return out[:p], out[p:]

    def begin(self, M: Array, x: Array, y: Array | None) -> tuple[Deferred, Array, Array]:
        """
        Begin a step whose u_k is not known yet: its :class:`Deferred`, e_k and x(k|k).

        Without the measurement (y None) x(k|k) is (a copy of) x(k|k-1) and e_k is NaN.

        """
        if y is None:
            e, x_post = np.full(self.model.p, np.nan), x.copy()
        else:
            e, x_post = self.correct(M, x, y)
        return Deferred(x, y, M), e, x_post

    def predict(self, deferred: Deferred, u: Array) -> Array:
        """Return x(k+1|k) of a step that :meth:`correct` began, now that u_k is known."""
        x, y, M = deferred
        model = self.model
        if y is None:  # no measurement: x(k|k) = x(k|k-1), as a step without one
            return model.A @ x + model.B @ u
        self.prepare(M)
        return self._W[model.p + model.n:] @ np.concatenate((x, u, y))


class DeferredPrediction:
    """
    A filter's :meth:`finish`: the prediction of a step that corrected before u_k came.

    For the Kalman filter and the observer, whose ``step(None, y)`` keeps a
    :class:`Deferred` in ``_deferred`` and leaves x(k|k-1) in ``_x`` until then.

    """

    _model: LinearModel
    _update: DataUpdate
    _x: Array
    _deferred: Deferred | None

    @property
    def defers_input(self) -> bool:
        """Whether a step may correct before its input is known (no feedthrough: D = 0)."""
        return not self._model.has_feedthrough

    def finish(self, u: Any) -> Array:
        """Predict x(k+1|k) with u_k for the step begun without it; return x(k+1|k)."""
        deferred = self._deferred
        if deferred is None:
            raise RuntimeError('finish: no step waits for its input')
        x_pred = self._update.predict(deferred, as_vector('u', u, self._model.m, copy=False))
        self._x, self._deferred = x_pred, None
        return x_pred.copy()
