"""
The discrete Kalman filter, stepped once per sample, and its offline runner.

x[k+1] = A x + B u + G w, y = C x + D u + v, w ~ N(0, Q), v ~ N(0, R). Each step corrects
with the filter gain M (x(k|k) = x(k|k-1) + M e_k) and predicts x(k+1|k) = A x(k|k) + B u_k;
the gains are those of :mod:`sysid.design.kalman_gains`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_matrix, as_vector, check_psd, initial_covariance, initial_state
from sysid.design.kalman_gains import filter_gain, joseph_update, measurement_gain, solve_small
from sysid.errors import ConfigError
from sysid.estimators.base import run_estimator
from sysid.estimators.update import check_step_order, DataUpdate, Deferred, DeferredPrediction
from sysid.estimators.whole_record import (
    converged,
    filter_record,
    FROZEN,
    KalmanSchedule,
    MISSING,
    normalized_innovations,
    steady_cholesky_nis,
)
from sysid.models.statespace import LinearModel, noise_covariances, require_observable

__all__ = ['KALMAN_MODES', 'KalmanFilter', 'KalmanRun', 'KalmanStep', 'kalman_schedule',
           'run_kalman']

Array = NDArray[np.float64]

KALMAN_MODES = ('time_varying', 'steady_state')


#: M, P(k|k), P(k+1|k) and S of one covariance step.
Covariances = tuple[Array, Array, Array, Array]


@dataclass(frozen=True)
class KalmanStep:
    """
    Result of one :meth:`KalmanFilter.step` (sample k).

    Attributes
    ----------
    x_post : (n,) ndarray
        Corrected estimate x(k|k).
    P_post : (n, n) ndarray
        Its error covariance P(k|k).
    x_pred : (n,) ndarray or None
        Prediction x(k+1|k); None for a step begun without its input (see
        :meth:`KalmanFilter.finish`).
    P_pred : (n, n) ndarray
        Its error covariance P(k+1|k).
    innovation : (p,) ndarray
        e_k = y_k - C x(k|k-1) - D u_k.
    S : (p, p) ndarray
        Innovation covariance C P(k|k-1) C^T + R.
    nis : float
        Normalised innovation squared e^T S^-1 e (chi-square with p dof if consistent).

    """

    x_post: Array
    P_post: Array
    x_pred: Array | None
    P_pred: Array
    innovation: Array
    S: Array
    nis: float

    def with_prediction(self, x_pred: Array) -> KalmanStep:
        """Return this step with x(k+1|k) (of a step begun without its input)."""
        return KalmanStep(self.x_post, self.P_post, x_pred, self.P_pred, self.innovation,
                          self.S, self.nis)


class KalmanFilter(DeferredPrediction):
    """
    Discrete Kalman filter, one correct-then-predict step per sample.

    Parameters
    ----------
    model : LinearModel
        Discrete, observable model.
    Q : (g, g) array_like
        Process-noise covariance, PSD.
    R : (p, p) array_like
        Measurement-noise covariance, positive definite.
    x0 : (n,) array_like, optional
        Prior estimate x(0|-1), default zeros.
    P0 : (n, n) array_like, optional
        Prior covariance P(0|-1), PSD, default identity (time-varying mode only).
    mode : str
        'time_varying' (gain from the propagated covariance) or 'steady_state' (fixed
        filter gain M of :func:`filter_gain`; P is reported as the steady values).

    """

    def __init__(self, model: LinearModel, Q: Any, R: Any, x0: Any = None, P0: Any = None,
                 mode: str = 'time_varying') -> None:
        model.require_discrete('the Kalman filter')
        if mode not in KALMAN_MODES:
            raise ConfigError(f'mode must be one of {", ".join(KALMAN_MODES)}; got {mode!r}')
        require_observable(model.A, model.C, 'Kalman filter', delay_states=model.delay_states)
        self._model, self._mode = model, mode
        self._x = initial_state(x0, model.n)
        self._P = initial_covariance(P0, model.n)
        self._update = DataUpdate(model)
        self._prepared: tuple[Array, Covariances] | None = None
        self._frozen: tuple[Array, Covariances] | None = None
        self._deferred: Deferred | None = None  # a step begun without its input
        self.set_noise(Q, R)

    @property
    def model(self) -> LinearModel:
        """The discrete model the filter runs on."""
        return self._model

    @property
    def mode(self) -> str:
        """'time_varying' or 'steady_state'."""
        return self._mode

    @property
    def x_prior(self) -> Array:
        """Current prior estimate x(k|k-1), (n,)."""
        return self._x.copy()

    @property
    def P_prior(self) -> Array:
        """Current prior covariance P(k|k-1), (n, n)."""
        return self._P.copy()

    @property
    def Q(self) -> Array:
        """Process-noise covariance in use, (g, g)."""
        return self._Q.copy()

    def noise_covariances(self) -> tuple[Array, Array]:
        """Return the noise covariances in use: Q (g, g) and R (p, p)."""
        return self._Q, self._R

    def set_prior(self, x: Any, P: Any = None) -> None:
        """
        Replace the prior x(k|k-1) (and P(k|k-1)) used by the next step.

        Parameters
        ----------
        x : (n,) array_like
            New prior estimate.
        P : (n, n) array_like, optional
            New prior covariance, PSD; ignored in steady-state mode (fixed gain).

        """
        self._x = as_vector('x', x, self._model.n)
        if P is not None and self._mode == 'time_varying':
            self._P = check_psd('P', as_matrix('P', P, rows=self._model.n, cols=self._model.n))

    def snapshot(self) -> tuple[Any, ...]:
        """Return what a step changes, for :meth:`restore` (the guard undoes a failed step)."""
        return self._x, self._P, self._prepared, self._frozen, self._deferred

    def restore(self, state: tuple[Any, ...]) -> None:
        """Go back to the state a :meth:`snapshot` returned (steps rebind, never write into)."""
        self._x, self._P, self._prepared, self._frozen, self._deferred = state

    def set_noise(self, Q: Any, R: Any) -> None:
        """
        Replace Q and R from the next step on; the estimate is kept.

        In steady-state mode the filter gain and the reported P are recomputed.

        Parameters
        ----------
        Q : (g, g) array_like
            Process-noise covariance, PSD.
        R : (p, p) array_like
            Measurement-noise covariance, positive definite.

        """
        q, r = noise_covariances(self._model, Q, R, r_definite=True)
        self._prepared = self._frozen = None
        mdl = self._model
        if self._mode == 'steady_state':
            M, P_prior, P_post = filter_gain(mdl, q, r)
            S = mdl.C @ P_prior @ mdl.C.T + r
            self._M, self._P, self._P_post_ss = M, P_prior, P_post
            self._S_ss = 0.5 * (S + S.T)
        # Computed once here, not per step: G Q G^T only changes with Q.
        self._Q, self._R, self._GQG = q, r, mdl.G @ q @ mdl.G.T

    def step(self, u: Any, y: Any) -> KalmanStep:
        """
        Correct with y_k, then predict with u_k.

        Parameters
        ----------
        u : (m,) array_like or None
            Input u_k of the same sample as y_k. None: not known yet (a model without
            feedthrough only, :attr:`defers_input`); the step corrects and leaves x_pred
            None until :meth:`finish` predicts with the input.
        y : (p,) array_like or None
            Measurement y_k; None when it is missing: no correction, x(k|k) = x(k|k-1),
            P(k|k) = P(k|k-1), innovation and NIS are NaN.

        Returns
        -------
        KalmanStep
            x(k|k), P(k|k), x(k+1|k), P(k+1|k), innovation, S and NIS.

        """
        mdl = self._model
        check_step_order(mdl, self._deferred, u)
        u_k = None if u is None else as_vector('u', u, mdl.m, copy=False)
        P = self._P
        if self._mode == 'steady_state':
            M, P_post, P_pred, S = self._M, self._P_post_ss, P, self._S_ss
            if y is None:
                P_post = P
        else:
            prepared, self._prepared = self._prepared, None
            if prepared is not None and prepared[0] is P and y is not None:
                M, P_post, P_pred, S = prepared[1]
            else:
                M, P_post, P_pred, S = self._covariances(P, y is not None)
        y_k = None if y is None else as_vector('y', y, mdl.p, copy=False)
        if u_k is None:
            self._deferred, e, x_post = self._update.begin(M, self._x, y_k)
            x_pred = None
        elif y_k is None:
            x_post, e = self._x, np.full(mdl.p, np.nan)
            x_pred = mdl.A @ x_post + mdl.B @ u_k
        else:
            e, x_post, x_pred = self._update(M, self._x, u_k, y_k)
        nis = np.nan if y_k is None else float(e @ solve_small(S, e))
        return self._result(x_post, P_post, x_pred, P_pred, e, S, nis)

    def prepare(self) -> None:
        """
        Compute the next step's covariance update before its data arrive (time-varying).

        Gains and covariances do not depend on the data: a node calls this after it has
        published a sample, so that the next measurement costs only the data update. The
        next :meth:`step` uses the result if P(k|k-1) is still the one it was prepared
        from and the measurement is there, and computes afresh otherwise. A numerical
        failure here prepares nothing (the step then meets it under its guard).

        """
        if self._mode != 'time_varying':
            return
        try:
            with np.errstate(over='raise', invalid='raise', divide='raise'):
                self._prepared = (self._P, self._covariances(self._P, True))
                self._update.prepare(self._prepared[1][0])
        except (FloatingPointError, np.linalg.LinAlgError):
            self._prepared = None

    def _covariances(self, P: Array, corrected: bool) -> Covariances:
        """
        Return the covariance step from P(k|k-1), frozen once converged (kalman_schedule).

        Once P(k+1|k) has converged, the step from it is computed once and used while
        measurements come (its own P(k+1|k) is the next P(k|k-1)); a missing measurement
        or a new prior runs the recursion again.

        """
        frozen = self._frozen
        if corrected and frozen is not None and (P is frozen[0] or P is frozen[1][2]):
            return frozen[1]
        step = self.covariance_step(P, corrected)
        if corrected and converged(step[2], P):
            self._frozen = (step[2], self.covariance_step(step[2], True))
        return step

    def covariance_step(self, P: Array, corrected: bool) -> Covariances:
        """
        One time-varying covariance step from P(k|k-1); the data do not enter.

        The one definition used by :meth:`step` and by the offline schedule of
        :func:`run_kalman`.

        Parameters
        ----------
        P : (n, n) ndarray
            P(k|k-1).
        corrected : bool
            Whether the measurement of sample k is there (else no correction).

        Returns
        -------
        M, P_post, P_pred, S : (n, p), (n, n), (n, n), (p, p) ndarray
            Filter gain (zeros without a measurement), P(k|k), P(k+1|k) and the
            innovation covariance C P C^T + R.

        """
        mdl = self._model
        S = mdl.C @ P @ mdl.C.T + self._R
        S = 0.5 * (S + S.T)
        if corrected:
            M = measurement_gain(P, mdl.C, self._R, S)
            P_post = joseph_update(P, M, mdl.C, self._R)
        else:
            M, P_post = np.zeros((mdl.n, mdl.p)), P
        P_pred = mdl.A @ P_post @ mdl.A.T + self._GQG
        return M, P_post, 0.5 * (P_pred + P_pred.T), S

    def _result(self, x_post: Array, P_post: Array, x_pred: Array | None, P_pred: Array, e: Array,
                S: Array, nis: float) -> KalmanStep:
        if x_pred is None:  # x(k|k-1) stays until finish predicts
            self._P = P_pred
            return KalmanStep(x_post=x_post.copy(), P_post=P_post.copy(), x_pred=None,
                              P_pred=P_pred.copy(), innovation=e, S=S, nis=nis)
        self._x, self._P = x_pred, P_pred
        return KalmanStep(x_post=x_post, P_post=P_post.copy(), x_pred=x_pred.copy(),
                          P_pred=P_pred.copy(), innovation=e, S=S, nis=nis)

    def run_record(self, u: Array, y: Array, run_type: type[Any]) -> Any:
        """
        Filter a whole record at once (the fast path of :func:`run_estimator`).

        The covariances and gains come first (:func:`kalman_schedule`), then the data pass
        is vectorized (:func:`sysid.estimators.whole_record.filter_record`). The filter's state is
        left where stepping would leave it.

        Parameters
        ----------
        u : (N, m) ndarray
            Inputs, missing ones already held.
        y : (N, p) ndarray
            Measurements, all-NaN rows missing.
        run_type : type
            :class:`KalmanRun` (anything else: None, and the runner steps).

        Returns
        -------
        KalmanRun or None
            None when the fast path does not apply (an LTI stretch with an unstable
            A - A M C, which a Kalman gain never gives).

        """
        if run_type is not KalmanRun:
            return None
        mdl = self._model
        schedule = kalman_schedule(self, np.asarray(~np.isnan(y).all(axis=1), dtype=bool))
        frozen = schedule.label == FROZEN
        if frozen.any():
            F = mdl.A - mdl.A @ schedule.gains[0] @ mdl.C
            if np.max(np.abs(np.linalg.eigvals(F))) >= 1.0 - 1e-9:
                return None
        x_prior, x_post, innovation = filter_record(mdl.A, mdl.B, mdl.C, mdl.D,
                                                    schedule.label, schedule.gains, u, y,
                                                    self._x)
        nis = np.full(len(u), np.nan)
        if frozen.any():
            nis[frozen] = steady_cholesky_nis(innovation[frozen],
                                              schedule.S[int(np.argmax(frozen))])
        rest = ~frozen & (schedule.label != MISSING)
        if rest.any():
            nis[rest] = normalized_innovations(innovation[rest], schedule.S[rest])
        if len(u):
            self._x, self._P = x_prior[-1].copy(), schedule.P_pred[-1].copy()
        return KalmanRun(x_post=x_post, P_post=schedule.P_post, x_pred=x_prior[1:],
                         innovation=innovation, nis=nis, P_pred=schedule.P_pred)


@dataclass(frozen=True)
class KalmanRun:
    """
    Stacked results of :func:`run_kalman`, time-major.

    Attributes
    ----------
    x_post : (N, n) ndarray
        x(k|k).
    P_post : (N, n, n) ndarray
        P(k|k).
    x_pred : (N, n) ndarray
        x(k+1|k).
    innovation : (N, p) ndarray
        e_k.
    nis : (N,) ndarray
        Normalised innovation squared.
    P_pred : (N, n, n) ndarray
        P(k+1|k).

    """

    x_post: Array
    P_post: Array
    x_pred: Array
    innovation: Array
    nis: Array
    P_pred: Array


def run_kalman(model: LinearModel, Q: Any, R: Any, u: Any, y: Any, x0: Any = None,
               P0: Any = None, mode: str = 'time_varying') -> KalmanRun:
    """
    Run :class:`KalmanFilter` over recorded arrays (the numbers of stepping it by hand).

    The covariances and gains are computed first (:func:`kalman_schedule`), then the data
    are filtered in one vectorized pass (:meth:`KalmanFilter.run_record`): the numbers of
    stepping the filter to 1e-9 relative (round-off of another summation order).

    Parameters
    ----------
    model : LinearModel
        Discrete, observable model.
    Q : (g, g) array_like
        Process-noise covariance, PSD.
    R : (p, p) array_like
        Measurement-noise covariance, positive definite.
    u : (N, m) array_like
        Inputs; (N,) accepted for one input. A row of NaN is a missing input: the previous
        one is held (:func:`sysid.estimators.base.hold_missing_inputs`), as the nodes do.
    y : (N, p) array_like
        Measurements; (N,) accepted for one output. A row of NaN is a missing
        measurement (predicted through, as the nodes do).
    x0, P0, mode
        As for :class:`KalmanFilter`.

    Returns
    -------
    KalmanRun
        Stacked estimates, covariances, innovations and NIS.

    """
    return run_estimator(KalmanFilter(model, Q, R, x0=x0, P0=P0, mode=mode), u, y, KalmanRun)


def kalman_schedule(kf: KalmanFilter, present: NDArray[np.bool_]) -> KalmanSchedule:
    """
    Gains and covariances of ``kf`` over a record with these measurements present.

    The covariance recursion does not depend on the data, so it is run here alone, with
    :meth:`KalmanFilter.covariance_step` (the filter's own step). Once P(k+1|k) has
    converged (:func:`sysid.estimators.whole_record.converged`) the gain is frozen until the next
    missing measurement, from which the recursion runs again, as in
    :meth:`KalmanFilter.step`. Steady-state mode uses its fixed gain throughout.

    Parameters
    ----------
    kf : KalmanFilter
        The filter, at its prior state (not stepped).
    present : (N,) ndarray of bool
        Whether the measurement of each sample is there.

    Returns
    -------
    KalmanSchedule
        Per-sample gain labels, the gains and the covariances (in steady-state mode
        read-only views of the constant matrices).

    """
    mdl = kf._model
    N, n, p = present.size, mdl.n, mdl.p
    label = np.where(present, FROZEN, MISSING).astype(np.int64)
    if kf.mode == 'steady_state':
        # Constant covariances: read-only broadcast views, not N copies (32 MB each for
        # 10^6 samples of the tank, 7.7 GB for the 31-state model).
        prior = np.broadcast_to(kf._P, (N, n, n))
        post = np.broadcast_to(kf._P_post_ss, (N, n, n))
        if not present.all():
            post = np.array(post)
            post[~present] = kf._P
        return KalmanSchedule(label, kf._M[None].copy(), prior, post, prior,
                              np.broadcast_to(kf._S_ss, (N, p, p)))
    P_prior, P_post = np.empty((N, n, n)), np.empty((N, n, n))
    P_pred, S = np.empty((N, n, n)), np.empty((N, p, p))
    gains = [np.zeros((n, p))]
    missing_at = np.flatnonzero(~present)
    P, k = kf._P, 0
    while k < N:
        M, P_k_post, P_k_pred, S_k = kf.covariance_step(P, bool(present[k]))
        P_prior[k], P_post[k], P_pred[k], S[k] = P, P_k_post, P_k_pred, S_k
        if present[k]:
            gains.append(M)
            label[k] = len(gains) - 1
        k += 1
        if present[k - 1] and converged(P_k_pred, P):
            # Frozen from sample k to the next missing measurement.
            M_inf, post_inf, pred_inf, S_inf = kf.covariance_step(P_k_pred, True)
            gains[0] = M_inf
            stop = int(missing_at[np.searchsorted(missing_at, k)]) \
                if np.searchsorted(missing_at, k) < missing_at.size else N
            P_prior[k:stop], P_post[k:stop] = P_k_pred, post_inf
            P_pred[k:stop], S[k:stop] = pred_inf, S_inf
            label[k:stop] = FROZEN
            P, k = (pred_inf if stop > k else P_k_pred), stop
        else:
            P = P_k_pred
    return KalmanSchedule(label, np.array(gains), P_prior, P_post, P_pred, S)
