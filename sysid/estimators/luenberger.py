"""
The discrete Luenberger observer in current (filter) form, and its offline runner.

x(k|k) = x(k|k-1) + M (y - C x(k|k-1) - D u), x(k+1|k) = A x(k|k) + B u, L = A M, with the
plant poles placed by :func:`sysid.design.placement.luenberger_gain` so that the prior
error obeys e(k+1) = (A - L C) e(k).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_vector, initial_state
from sysid.design.placement import luenberger_gain
from sysid.design.poles import as_poles, check_stable
from sysid.errors import ConfigError
from sysid.estimators.base import run_estimator
from sysid.estimators.update import check_step_order, DataUpdate, Deferred, DeferredPrediction
from sysid.estimators.whole_record import filter_record, FROZEN, MISSING
from sysid.models.statespace import LinearModel, require_observable

__all__ = ['LuenbergerObserver', 'ObserverRun', 'ObserverStep', 'run_observer']

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]


@dataclass(frozen=True)
class ObserverStep:
    """
    Result of one :meth:`LuenbergerObserver.step`.

    Attributes
    ----------
    x_post : (n,) ndarray
        Corrected estimate x(k|k).
    x_pred : (n,) ndarray or None
        Prediction x(k+1|k); None for a step begun without its input (see
        :meth:`LuenbergerObserver.finish`).
    innovation : (p,) ndarray
        y_k - C x(k|k-1) - D u_k.

    """

    x_post: Array
    x_pred: Array | None
    innovation: Array

    def with_prediction(self, x_pred: Array) -> ObserverStep:
        """Return this step with x(k+1|k) (of a step begun without its input)."""
        return ObserverStep(self.x_post, x_pred, self.innovation)


class LuenbergerObserver(DeferredPrediction):
    """
    Discrete Luenberger observer in current (filter) form.

    Only the plant states (the first ``model.plant_order``) are corrected: M = [Mp; 0] with
    Mp = Ap^-1 Lp and Lp placing eig(Ap - Lp Cp) at the given poles. Input-delay states
    are not corrected; their error is shifted out in ``delay_states`` steps (poles at 0).
    L = A M is the equivalent predictor gain, eig(A - L C) = poles + delay_states zeros.

    Parameters
    ----------
    model : LinearModel
        Discrete model.
    poles : (plant_order,) array_like
        Discrete (z-plane) poles, |z| < 1, complex ones in conjugate pairs.
    x0 : (n,) array_like, optional
        Prior estimate x(0|-1), default zeros.

    """

    def __init__(self, model: LinearModel, poles: Any, x0: Any = None) -> None:
        model.require_discrete('the observer')
        require_observable(model.A, model.C, 'observer', delay_states=model.delay_states)
        self._model = model
        self._update = DataUpdate(model)
        self._x = initial_state(x0, model.n)
        self._deferred: Deferred | None = None  # a step begun without its input
        self.set_poles(poles)

    def set_poles(self, poles: Any) -> None:
        """
        Place the observer at new discrete poles from the next step on.

        Parameters
        ----------
        poles : (plant_order,) array_like
            Discrete poles, |z| < 1.

        """
        mdl = self._model
        npl = mdl.plant_order
        why = f' (one per plant state; the {mdl.delay_states} input-delay states are not ' \
              'corrected)' if mdl.delay_states else ' (one per state)'
        pl = as_poles('poles', poles, npl, why)
        check_stable('poles', pl, 'z')
        Ap, Cp = mdl.A[:npl, :npl], mdl.C[:, :npl]
        if np.linalg.matrix_rank(Ap) < npl:
            raise ConfigError('the plant part of A is singular, so the current-form observer '
                              'gain M = Ap^-1 Lp does not exist; use a model sampled by ZOH')
        Lp = luenberger_gain(Ap, Cp, pl)
        M = np.zeros((mdl.n, mdl.p))
        M[:npl] = np.linalg.solve(Ap, Lp)
        self._poles, self._M, self._L = pl, M, mdl.A @ M

    @property
    def model(self) -> LinearModel:
        """The discrete model the observer runs on."""
        return self._model

    def snapshot(self) -> tuple[Array, Deferred | None]:
        """Return what a step changes, for :meth:`restore` (the guard undoes a failed step)."""
        return self._x, self._deferred

    def restore(self, state: tuple[Array, Deferred | None]) -> None:
        """Go back to the state a :meth:`snapshot` returned (steps rebind, never write into)."""
        self._x, self._deferred = state

    def set_prior(self, x: Any, P: Any = None) -> None:
        """
        Replace the prior x(k|k-1) used by the next step.

        Parameters
        ----------
        x : (n,) array_like
            New prior estimate.
        P : None
            Unused (an observer has no covariance); accepted for the common interface.

        """
        self._x = as_vector('x', x, self._model.n)

    @property
    def poles(self) -> CArray:
        """Discrete poles of the plant part."""
        return self._poles.copy()

    @property
    def M(self) -> Array:
        """Filter (current-form) gain, (n, p)."""
        return self._M.copy()

    @property
    def L(self) -> Array:
        """Equivalent predictor gain L = A M, (n, p)."""
        return self._L.copy()

    @property
    def x_prior(self) -> Array:
        """Current prior estimate x(k|k-1), (n,)."""
        return self._x.copy()

    def step(self, u: Any, y: Any) -> ObserverStep:
        """
        Correct with y_k, then predict with u_k.

        Parameters
        ----------
        u : (m,) array_like or None
            Input u_k. None: not known yet (a model without feedthrough only,
            :attr:`defers_input`); the step corrects and leaves x_pred None until
            :meth:`finish` predicts with the input.
        y : (p,) array_like or None
            Measurement y_k; None when it is missing: no correction, x(k|k) = x(k|k-1),
            NaN innovation.

        Returns
        -------
        ObserverStep
            x(k|k), x(k+1|k) and the innovation.

        """
        mdl = self._model
        check_step_order(mdl, self._deferred, u)
        y_k = None if y is None else as_vector('y', y, mdl.p, copy=False)
        if u is None:
            self._deferred, e, x_post = self._update.begin(self._M, self._x, y_k)
            return ObserverStep(x_post=x_post, x_pred=None, innovation=e)
        u_k = as_vector('u', u, mdl.m, copy=False)
        if y_k is None:
            e = np.full(mdl.p, np.nan)
            x_post = self._x.copy()
            x_pred = mdl.A @ x_post + mdl.B @ u_k
        else:
            e, x_post, x_pred = self._update(self._M, self._x, u_k, y_k)
        self._x = x_pred
        return ObserverStep(x_post=x_post, x_pred=x_pred.copy(), innovation=e)


    def run_record(self, u: Array, y: Array, run_type: type[Any]) -> Any:
        """
        Run the observer over a whole record at once (the fast path of run_estimator).

        With its fixed gain the observer is LTI between missing measurements, so the record
        is filtered in one vectorized pass (:func:`sysid.estimators.whole_record.filter_record`);
        the numbers equal the steps to 1e-9 relative. The state is left where stepping
        would leave it.

        Parameters
        ----------
        u : (N, m) ndarray
            Inputs, missing ones already held.
        y : (N, p) ndarray
            Measurements, all-NaN rows missing.
        run_type : type
            :class:`ObserverRun` (anything else: None, and the runner steps).

        Returns
        -------
        ObserverRun or None
            None when A - L C is not stable (not reachable with stable poles).

        """
        mdl = self._model
        if run_type is not ObserverRun:
            return None
        if np.max(np.abs(np.linalg.eigvals(mdl.A - self._L @ mdl.C))) >= 1.0 - 1e-9:
            return None
        label = np.where(np.isnan(y).all(axis=1), MISSING, FROZEN).astype(np.int64)
        x_prior, x_post, innovation = filter_record(mdl.A, mdl.B, mdl.C, mdl.D, label,
                                                    self._M[None], u, y, self._x)
        self._x = x_prior[-1].copy()
        return ObserverRun(x_post=x_post, x_pred=x_prior[1:], innovation=innovation)


@dataclass(frozen=True)
class ObserverRun:
    """
    Stacked results of :func:`run_observer`, time-major.

    Attributes
    ----------
    x_post : (N, n) ndarray
        x(k|k).
    x_pred : (N, n) ndarray
        x(k+1|k).
    innovation : (N, p) ndarray
        Innovations.

    """

    x_post: Array
    x_pred: Array
    innovation: Array


def run_observer(model: LinearModel, poles: Any, u: Any, y: Any, x0: Any = None) -> ObserverRun:
    """
    Run :class:`LuenbergerObserver` over recorded arrays, in one vectorized pass.

    The fixed-gain observer is LTI between missing measurements
    (:meth:`LuenbergerObserver.run_record`); the numbers equal stepping it to 1e-9.

    Parameters
    ----------
    model : LinearModel
        Discrete model.
    poles : (plant_order,) array_like
        Discrete poles.
    u : (N, m) array_like
        Inputs; (N,) accepted for one input. A row of NaN is a missing input: the previous
        one is held (:func:`sysid.estimators.base.hold_missing_inputs`), as the nodes do.
    y : (N, p) array_like
        Measurements; (N,) accepted for one output. A row of NaN is a missing
        measurement (predicted through, as the nodes do).
    x0 : (n,) array_like, optional
        Prior estimate x(0|-1).

    Returns
    -------
    ObserverRun
        Stacked estimates and innovations.

    """
    return run_estimator(LuenbergerObserver(model, poles, x0=x0), u, y, ObserverRun)
