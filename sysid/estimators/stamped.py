"""
Estimators stepped on stamped samples: prediction over real intervals, live and offline.

:class:`StampedEstimator` steps a sysid estimator through the samples of
:class:`sysid.estimators.pairing.StampPairer` under the guard of
:mod:`sysid.estimators.guard`: a continuous-time model is predicted over the real interval
between two measurements (exact ZOH at that interval, cached by :class:`IntervalModels`),
anything else runs on the Ts grid. A node may begin a step with its measurement before
the input is known (:meth:`StampedEstimator.begin`; no feedthrough) and finish it when
the pairer releases the sample: the numbers are those of one step. The offline equivalent
of a node is :func:`sysid.estimators.session.run_stamped`: the session a node drives, fed
recorded events.
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np
from numpy.typing import NDArray

from sysid.errors import ConfigError
from sysid.estimators.guard import GuardedEstimator, GuardedStep, GuardSettings
from sysid.estimators.pairing import SNAP_NS, StampedSample, Timing
from sysid.models.statespace import LinearModel
from sysid.timebase import to_seconds

__all__ = ['IntervalModels', 'StampedEstimator', 'StampedRun']

Array = NDArray[np.float64]


class IntervalModels:
    """
    Exact ZOH discretizations of a continuous model at given intervals, cached.

    Parameters
    ----------
    continuous : LinearModel
        Continuous-time model (dt None); its G is the discrete noise input matrix.
    size : int
        How many intervals to keep (least recently used ones are dropped).

    """

    def __init__(self, continuous: LinearModel, size: int = 64) -> None:
        if continuous.is_discrete:
            raise ConfigError('IntervalModels needs a continuous-time model')
        self.continuous = continuous
        self.size = size
        self._cache: OrderedDict[int, LinearModel] = OrderedDict()

    def at(self, interval_ns: int) -> LinearModel:
        """Return the model discretized at ``interval_ns`` nanoseconds."""
        model = self._cache.get(interval_ns)
        if model is None:
            model = self.continuous.discretize(to_seconds(interval_ns))
            self._cache[interval_ns] = model
            if len(self._cache) > self.size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(interval_ns)
        return model


class SteppedEstimator(Protocol):
    """What :class:`StampedEstimator` needs of an estimator (the sysid estimator contract)."""

    model: LinearModel

    def step(self, u: Any, y: Any) -> Any:
        """Correct with y (None: predict through), then predict with u over Ts."""

    def set_prior(self, x: Any, P: Any = None) -> None:
        """Replace x(k|k-1) (and P(k|k-1) when it has one)."""


class StampedEstimator:
    """
    Run an estimator on :class:`StampedSample` steps, predicting over the real intervals.

    Parameters
    ----------
    make : callable
        Returns a fresh estimator at its initial state (called again at each restart).
    timing : Timing
        The timing the samples were made with.
    continuous : LinearModel or None
        The continuous model for real-interval prediction; None in grid mode.
    guard : GuardSettings, optional
        Gate and re-initialization settings; default no gating (numerical failures are
        still undone and counted).

    """

    def __init__(self, make: Callable[[], Any], timing: Timing,
                 continuous: LinearModel | None, guard: GuardSettings | None = None) -> None:
        self.make = make
        self.timing = timing
        self.models = None if continuous is None or timing.grid else IntervalModels(continuous)
        # Every step goes through the guard (sysid.estimators.guard): a numerical failure is
        # undone and counted, a measurement far outside its innovation covariance is gated.
        self.guard = GuardedEstimator(make(), make, guard or GuardSettings(gate_false_alarm=0.0))
        self._post: tuple[Any, Array] | None = None  # the last step result and its input
        self._begun_ns: int | None = None  # the stamp of a step begun without its input

    @property
    def estimator(self) -> Any:
        """The estimator running now (held by the guard)."""
        return self.guard.estimator

    @estimator.setter
    def estimator(self, estimator: Any) -> None:
        """Swap in another estimator; a step begun on the old one is undone (see begin)."""
        self._abandon()
        self.guard.estimator = estimator

    @property
    def can_begin(self) -> bool:
        """Whether steps may be begun before their input is known (no feedthrough)."""
        return self.guard.can_begin

    @property
    def begun_ns(self) -> int | None:
        """The stamp of the step :meth:`begin` began, until :meth:`step` finishes it."""
        return self._begun_ns

    def reset(self) -> None:
        """Back to the initial state (a fresh estimator)."""
        self.guard.reset()
        self._post = None
        self._begun_ns = None

    def begin(self, stamp_ns: int, y: Array, interval_ns: int) -> GuardedStep:
        """
        Correct with the measurement stamped ``stamp_ns`` before its input is known.

        For a measurement that :meth:`StampPairer.begin` admitted (``interval_ns`` is what
        it returned): the result has x(k|k) and the rest but ``x_pred`` None. The
        :meth:`step` of its sample, once the input is known, predicts and returns the
        whole result; the numbers are those of one step with both.

        """
        self._abandon()
        self._repredict_if_off_grid(interval_ns)
        self._begun_ns = stamp_ns
        return self.guard.begin(y)

    def step(self, sample: StampedSample) -> GuardedStep:
        """Take one step under the guard; its ``result`` is None when nothing can be published."""
        if self._begun_ns is not None:
            if self._begun_ns == sample.stamp_ns and not sample.restart:
                self._begun_ns = None
                guarded = self.guard.finish(sample.u)
                if guarded.result is not None:
                    self._post = (guarded.result, sample.u)
                return guarded
            self._abandon()  # not the sample begun (the pairer does not let that happen)
        if sample.restart:
            self.reset()
        self._repredict_if_off_grid(sample.interval_ns)
        guarded = self.guard.step(sample.u, sample.y)
        if guarded.result is not None:
            self._post = (guarded.result, sample.u)
        return guarded

    def _abandon(self) -> None:
        if self._begun_ns is not None:
            self.guard.abandon()
            self._begun_ns = None

    def _repredict_if_off_grid(self, interval_ns: int | None) -> None:
        """
        Replace the estimator's prediction over Ts by one over the real interval.

        Only for a continuous model, after a step, and when the interval is more than
        SNAP_NS off Ts (the prediction over Ts is then that over the interval).

        """
        if self.models is None or self._post is None or interval_ns is None or \
                abs(interval_ns - self.timing.dt_ns) <= SNAP_NS:
            return
        result, u = self._post
        x_post = np.asarray(result.x_post)
        P_post = getattr(result, 'P_post', None)
        model = self.models.at(interval_ns)
        x_prior = model.A @ x_post + model.B @ np.asarray(u, dtype=float)
        if P_post is None:
            self.estimator.set_prior(x_prior)
            return
        scale = interval_ns / self.timing.dt_ns
        GQG = model.G @ self.estimator.Q @ model.G.T
        P_prior = model.A @ np.asarray(P_post) @ model.A.T + scale * GQG
        self.estimator.set_prior(x_prior, 0.5 * (P_prior + P_prior.T))


@dataclass(frozen=True)
class StampedRun:
    """
    Stacked steps of :func:`run_stamped`, time-major.

    Attributes
    ----------
    stamp_ns : (N,) int ndarray
        Stamps of x(k|k).
    prediction_ns : (N,) int ndarray
        Stamps of x(k+1|k).
    fields : dict of str to ndarray
        Every array field of the estimator's step result, stacked: ``x_post`` (N, n),
        ``x_pred`` (N, n), ``innovation`` (N, p) and, for a Kalman filter, ``P_post``
        (N, n, n) and the rest.

    """

    stamp_ns: NDArray[np.int64]
    prediction_ns: NDArray[np.int64]
    fields: dict[str, Array]
