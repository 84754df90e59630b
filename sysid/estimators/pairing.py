"""
Pair inputs and measurements as they arrive one by one: by sample index, or by real stamps.

Two pairers live here. :class:`StampPairer` (with :class:`StampedEstimator` and the
offline :func:`run_stamped`) is what the estimator nodes run: estimators on real stamps.
:class:`SamplePairer` pairs by sample index (stamp / Ts, rounded), the older policy.

Estimators on real stamps
-------------------------
Sensors stamp their messages with the time of the sample (ROS time, integer nanoseconds),
with jitter and gaps; command topics are often published only when the value changes.
This module turns such event streams into estimator steps, the same way live (the nodes)
and offline (:func:`run_stamped`), so that the two agree to the last bit.

The rules, written by hand because they are ours:

- **Input.** The input applied with a measurement stamped t is the last input stamped at or
  before t + ``input_tolerance`` * Ts (as a ZOH plant holds it; zeros before the first
  input). The tolerance admits an input clock slightly ahead of the measurement clock.
- **When a measurement is used.** Once an input stamped at or after t - tolerance has
  arrived, or a later measurement has (an event-driven input is assumed to arrive before
  the next measurement), or more than ``max_pending`` measurements wait.
- **Timing modes.** A continuous-time model without delay states is predicted over the
  real interval between two measurements: exact ZOH discretization at that interval
  (cached by interval), process noise G Q G^T scaled by interval / Ts (Q is the per-sample
  covariance at Ts); intervals within 1 us of Ts use the model at Ts unchanged. Models
  with delay states or given in discrete time run on the Ts grid anchored at the first
  measurement: a measurement more than ``grid_tolerance`` * Ts off the grid is dropped
  (counted ``off_grid``), and grid samples without a measurement are predicted through.
- **Gaps, late and restarts.** A gap of more than ``max_gap`` samples restarts the
  estimator at the next measurement; a measurement at or before the last one used is
  late (dropped, counted) unless it is more than ``max_late`` samples back, which means
  the source restarted (the estimator restarts from its initial state).

Pairing by sample index
-----------------------

Messages carry the time of their sample (header stamp). A sample's index is its stamp
divided by Ts, rounded. Estimators must use u_k and y_k together, so a sample is handed on
once both parts are there. The policy for parts that never come, written by hand because
it is ours (no library has it):

- A sample whose pair is still incomplete when a later sample completes, or when more than
  ``max_pending`` samples wait, is handed on as it is: without y (the estimator predicts
  through it) or without u (the previous input is held, as a ZOH plant holds it; zeros
  before the first input).
- Samples with neither part, skipped over by the stamps, are handed on as empty, so the
  estimator keeps its clock (at most ``max_gap`` of them; a longer gap restarts it).
- A part for a sample already handed on, at most ``max_late`` samples back, is late:
  dropped and counted.
- Stamps that jump back further than that mean the source restarted: the estimator
  restarts from that sample.

:func:`sysid.estimators.base.hold_missing_inputs` applies the same input rule to recorded
arrays, so offline runs (``run_kalman``, ``run_observer``) match the nodes.
"""
from __future__ import annotations

import bisect
from collections import OrderedDict
from dataclasses import dataclass, field, fields
from typing import Any, Callable, Literal, Protocol, Sequence

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_positive
from sysid.errors import ConfigError
from sysid.estimators.guard import GuardedEstimator, GuardedStep, GuardSettings
from sysid.models.statespace import LinearModel
from sysid.timebase import sample_index, sample_stamp_ns, to_ns, to_seconds

__all__ = ['IntervalModels', 'PairedSample', 'SNAP_NS', 'SamplePairer', 'StampPairer',
           'StampedEstimator', 'StampedRun', 'StampedSample', 'Timing',
           'run_stamped']

Array = NDArray[np.float64]
Part = Literal['u', 'y']


@dataclass(frozen=True)
class PairedSample:
    """
    One sample for the estimator.

    ``u`` is the input to use (the held previous one when ``u_held``); ``y`` is None when
    the measurement never arrived; ``restart`` says the source restarted at this sample.

    """

    index: int
    stamp_ns: int
    u: Array
    y: Array | None
    u_held: bool = False
    restart: bool = False


@dataclass
class SamplePairer:
    """
    Collect u and y parts by sample index and release samples in order.

    Parameters
    ----------
    dt : float
        Sample period [s].
    inputs : int
        Number of inputs m (the held input starts at m zeros).
    max_pending : int
        How many incomplete samples may wait before the oldest is released as it is.
    max_gap : int
        Longest run of samples with no part at all that is bridged; beyond, restart.
    max_late : int
        How far back [samples] a part counts as late; further back means a restart.

    """

    dt: float
    inputs: int = 1
    max_pending: int = 500
    max_gap: int = 100
    max_late: int = 10
    last_index: int | None = None
    late: int = 0
    restarts: int = 0
    _pending: dict[int, dict[str, Array | int]] = field(default_factory=dict)
    _restart_next: bool = False
    _held_u: Array = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        self.dt = as_positive('dt', self.dt, 's (the sample period)')
        self._held_u = np.zeros(self.inputs)

    def index_of(self, stamp_ns: int) -> int:
        """Return the sample index of a stamp in nanoseconds."""
        return sample_index(stamp_ns, self.dt)

    def add(self, part: Part, stamp_ns: int, values: Array) -> list[PairedSample]:
        """Add one part; return the samples that are ready, oldest first."""
        index = self.index_of(stamp_ns)
        if self.last_index is not None and index < self.last_index - self.max_late:
            self._restart()
        if self.last_index is not None and index <= self.last_index:
            self.late += 1
            return []
        entry = self._pending.setdefault(index, {'stamp': stamp_ns})
        entry[part] = values
        if 'u' in entry and 'y' in entry:
            return self._release_through(index)
        if len(self._pending) > self.max_pending:
            return self._release_through(min(self._pending))
        return []

    def _release_through(self, index: int) -> list[PairedSample]:
        ready: list[PairedSample] = []
        for pending in sorted(i for i in self._pending if i <= index):
            if self.last_index is not None and pending - self.last_index - 1 > self.max_gap:
                self._restart(keep_pending=True)
            restart, self._restart_next = self._restart_next, False
            if self.last_index is not None:
                ready += [PairedSample(i, sample_stamp_ns(i, self.dt), self._held_u, None,
                                       u_held=True)
                          for i in range(self.last_index + 1, pending)]
            entry = self._pending.pop(pending)
            u = entry.get('u')
            if u is not None:
                self._held_u = u  # type: ignore[assignment]
            ready.append(PairedSample(pending, int(entry['stamp']), self._held_u,
                                      entry.get('y'), u_held=u is None,  # type: ignore
                                      restart=restart))
            self.last_index = pending
        return ready

    def _restart(self, keep_pending: bool = False) -> None:
        if not keep_pending:
            self._pending.clear()
        self.last_index = None
        self._held_u = np.zeros(self.inputs)
        self._restart_next = True
        self.restarts += 1


#: Intervals within this many nanoseconds of Ts use the model at Ts (stamps are integer ns,
#: so a regular stream has intervals of Ts +- 1 ns).
SNAP_NS = 1000


@dataclass(frozen=True)
class Timing:
    """
    How measurements are put on the estimator's time axis.

    Attributes
    ----------
    dt : float
        Sample period Ts [s].
    grid : bool
        True: run on the Ts grid anchored at the first measurement (discrete models, delay
        states); False: predict over the real interval (continuous models).
    input_tolerance : float
        An input stamped up to this fraction of Ts after a measurement still applies to it.
    grid_tolerance : float
        Grid mode: how far [fraction of Ts] a measurement may lie off the grid.
    max_gap : int
        Longest gap [samples] that is predicted through; beyond, the estimator restarts.
    max_late : int
        How far back [samples] a measurement counts as late; further back is a restart.
    max_pending : int
        How many measurements may wait for their input before the oldest is used.

    """

    dt: float
    grid: bool
    input_tolerance: float = 0.1
    grid_tolerance: float = 0.5
    max_gap: int = 100
    max_late: int = 10
    max_pending: int = 500

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ConfigError(f'Ts must be positive; got {self.dt!r}')
        if not 0.0 <= self.input_tolerance < 0.5:
            raise ConfigError('input_tolerance must be in [0, 0.5) (a fraction of Ts); got '
                              f'{self.input_tolerance!r}')
        if not 0.0 <= self.grid_tolerance <= 0.5:
            raise ConfigError('grid_tolerance must be in [0, 0.5] (a fraction of Ts); got '
                              f'{self.grid_tolerance!r}')

    @property
    def dt_ns(self) -> int:
        """Ts in nanoseconds."""
        return to_ns(self.dt)


@dataclass(frozen=True)
class StampedSample:
    """
    One estimator step: what to correct with, and when.

    Attributes
    ----------
    stamp_ns : int
        Stamp of x(k|k): the measurement's stamp (a grid sample without one: its grid time).
    prediction_ns : int
        Stamp of the prediction x(k+1|k): the next grid time, or stamp + Ts.
    u : (m,) ndarray
        Input applied (the last at or before the stamp).
    y : (p,) ndarray or None
        Measurement; None for a grid sample without one.
    interval_ns : int or None
        Time since the previous step; None for the first step after a (re)start.
    u_held : bool
        The input is an earlier one (none stamped within the tolerance of this sample).
    restart : bool
        The estimator restarts from its initial state at this step.

    """

    stamp_ns: int
    prediction_ns: int
    u: Array
    y: Array | None
    interval_ns: int | None
    u_held: bool = False
    restart: bool = False


class StampPairer:
    """
    Collect stamped inputs and measurements; release estimator steps in stamp order.

    Parameters
    ----------
    timing : Timing
        Sample period, mode and tolerances.
    inputs : int
        Number of inputs m.

    """

    def __init__(self, timing: Timing, inputs: int) -> None:
        self.timing = timing
        self.inputs = inputs
        self.late = 0
        self.late_input = 0
        self.off_grid = 0
        self.restarts = 0
        self.reset()

    def reset(self, keep_inputs: bool = False) -> None:
        """
        Forget the measurements: the next one starts a new run (counters are kept).

        Parameters
        ----------
        keep_inputs : bool
            Keep the inputs received so far: an input published only on change still
            applies after the reset.

        """
        if not keep_inputs or not hasattr(self, '_u_stamps'):
            self._u_stamps: list[int] = []
            self._u_values: list[Array] = []
        self._pending: list[tuple[int, Array]] = []
        self._last_ns: int | None = None
        self._last_index = 0
        self._anchor_ns: int | None = None
        self._restart_next = True
        self._first = True

    @property
    def last_stamp_ns(self) -> int | None:
        """Stamp of the last measurement used, or None before the first."""
        return self._last_ns

    def _tol_ns(self) -> int:
        return to_ns(self.timing.input_tolerance * self.timing.dt)

    def add_input(self, stamp_ns: int, values: Array) -> list[StampedSample]:
        """Add one input; return the steps that are now ready, oldest first."""
        if self._last_ns is not None and stamp_ns <= self._last_ns + self._tol_ns():
            self.late_input += 1  # too late for the steps already taken; kept for later ones
        where = bisect.bisect_right(self._u_stamps, stamp_ns)
        self._u_stamps.insert(where, stamp_ns)
        self._u_values.insert(where, np.asarray(values, dtype=float))
        newest = self._u_stamps[-1]
        ready = [p for p in self._pending if p[0] <= newest + self._tol_ns()]
        return self._release(len(ready))

    def add_measurement(self, stamp_ns: int, values: Array) -> list[StampedSample]:
        """Add one measurement; return the steps that are now ready, oldest first."""
        dt_ns = self.timing.dt_ns
        seen = [p[0] for p in self._pending] + ([] if self._last_ns is None else [self._last_ns])
        newest = max(seen, default=stamp_ns)
        if stamp_ns < newest - self.timing.max_late * dt_ns:
            self._restart_from(stamp_ns)
        elif self._last_ns is not None and stamp_ns <= self._last_ns or \
                any(p[0] == stamp_ns for p in self._pending):
            self.late += 1
            return []
        if self.timing.grid:
            if self._anchor_ns is None:
                self._anchor_ns = stamp_ns
            offset = (stamp_ns - self._anchor_ns) / dt_ns
            if abs(offset - round(offset)) > self.timing.grid_tolerance + 1e-12:
                self.off_grid += 1
                return []
            index = self._grid_index(stamp_ns)
            if any(self._grid_index(p[0]) == index for p in self._pending) or \
                    (self._last_ns is not None and index <= self._last_index):
                self.late += 1
                return []
        bisect.insort(self._pending, (stamp_ns, np.asarray(values, dtype=float)),
                      key=lambda p: p[0])
        # Every earlier measurement is ready now; this one when its input is there.
        count = sum(p[0] < stamp_ns for p in self._pending)
        if self._u_stamps and self._u_stamps[-1] >= stamp_ns - self._tol_ns():
            count = sum(p[0] <= stamp_ns for p in self._pending)
        count = max(count, len(self._pending) - self.timing.max_pending)
        return self._release(count)

    def _grid_index(self, stamp_ns: int) -> int:
        return int(round((stamp_ns - (self._anchor_ns or 0)) / self.timing.dt_ns))

    def _grid_ns(self, index: int) -> int:
        return (self._anchor_ns or 0) + to_ns(index * self.timing.dt)

    def _restart_from(self, stamp_ns: int) -> None:
        """Restart (the source did): drop what waits and the inputs stamped after ``stamp_ns``."""
        keep = bisect.bisect_right(self._u_stamps, stamp_ns + self._tol_ns())
        u_stamps, u_values = self._u_stamps[:keep], self._u_values[:keep]
        self.reset()
        self._u_stamps, self._u_values = u_stamps, u_values
        self._first = False  # the next step carries restart=True
        self.restarts += 1

    def _input_at(self, stamp_ns: int) -> tuple[Array, bool]:
        where = bisect.bisect_right(self._u_stamps, stamp_ns + self._tol_ns())
        if where == 0:
            return np.zeros(self.inputs), True
        return self._u_values[where - 1], self._u_stamps[where - 1] < stamp_ns - self._tol_ns()

    def _release(self, count: int) -> list[StampedSample]:
        out: list[StampedSample] = []
        for _ in range(count):
            stamp, y = self._pending.pop(0)
            out += self._steps_for(stamp, y)
        if out and self._last_ns is not None:  # inputs before the last one used: not needed
            keep = max(bisect.bisect_right(self._u_stamps, self._last_ns + self._tol_ns()) - 1,
                       0)
            del self._u_stamps[:keep], self._u_values[:keep]
        return out

    def _steps_for(self, stamp: int, y: Array) -> list[StampedSample]:
        timing, dt_ns = self.timing, self.timing.dt_ns
        out: list[StampedSample] = []
        if timing.grid:
            index = self._grid_index(stamp)
            if self._last_ns is not None and index - self._last_index - 1 > timing.max_gap:
                self._restart_keeping(stamp)
                index = 0
            if self._last_ns is not None:
                for missing in range(self._last_index + 1, index):
                    at = self._grid_ns(missing)
                    u, _ = self._input_at(at)
                    out.append(StampedSample(at, self._grid_ns(missing + 1), u, None, dt_ns,
                                             u_held=True))
            interval = None if self._last_ns is None else dt_ns
            prediction = self._grid_ns(index + 1)
            self._last_index = index
        else:
            if self._last_ns is not None and stamp - self._last_ns > timing.max_gap * dt_ns:
                self._restart_keeping(stamp)
            interval = None if self._last_ns is None else stamp - self._last_ns
            prediction = stamp + dt_ns
        u, held = self._input_at(stamp)
        restart, self._restart_next = self._restart_next and not self._first, False
        self._first = False
        out.append(StampedSample(stamp, prediction, u, y, interval, u_held=held,
                                 restart=restart))
        self._last_ns = stamp
        return out

    def _restart_keeping(self, stamp: int) -> None:
        """Start again at ``stamp`` after a gap too long to predict through (inputs kept)."""
        self._last_ns = None
        self._anchor_ns = stamp
        self._restart_next = True
        self._first = False
        self.restarts += 1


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
        self._post: tuple[Array, Array | None, Array] | None = None

    @property
    def estimator(self) -> Any:
        """The estimator running now (held by the guard)."""
        return self.guard.estimator

    @estimator.setter
    def estimator(self, estimator: Any) -> None:
        self.guard.estimator = estimator

    def reset(self) -> None:
        """Back to the initial state (a fresh estimator)."""
        self.guard.reset()
        self._post = None

    def step(self, sample: StampedSample) -> GuardedStep:
        """Take one step under the guard; its ``result`` is None when nothing can be published."""
        if sample.restart:
            self.reset()
        interval = sample.interval_ns
        if self.models is not None and self._post is not None and interval is not None and \
                abs(interval - self.timing.dt_ns) > SNAP_NS:
            self._repredict(interval)
        guarded = self.guard.step(sample.u, sample.y)
        result = guarded.result
        if result is not None:
            P_post = getattr(result, 'P_post', None)
            self._post = (np.asarray(result.x_post), None if P_post is None else
                          np.asarray(P_post), np.asarray(sample.u, dtype=float))
        return guarded

    def _repredict(self, interval_ns: int) -> None:
        """Replace the estimator's prediction over Ts by one over the real interval."""
        assert self.models is not None and self._post is not None
        x_post, P_post, u = self._post
        model = self.models.at(interval_ns)
        x_prior = model.A @ x_post + model.B @ u
        if P_post is None:
            self.estimator.set_prior(x_prior)
            return
        scale = interval_ns / self.timing.dt_ns
        GQG = model.G @ self.estimator.Q @ model.G.T
        P_prior = model.A @ P_post @ model.A.T + scale * GQG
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


def run_stamped(make: Callable[[], Any], timing: Timing, continuous: LinearModel | None,
                u_stamps_ns: Sequence[int], u: Any, y_stamps_ns: Sequence[int],
                y: Any, guard: GuardSettings | None = None) -> StampedRun:
    """
    Run an estimator over stamped input and measurement events, exactly as the nodes do.

    Parameters
    ----------
    make : callable
        Returns a fresh estimator (e.g. ``lambda: kalman_from_params(params)``).
    timing : Timing
        Sample period, mode and tolerances (:func:`timing_from_params`).
    continuous : LinearModel or None
        Continuous model for real-interval prediction (:func:`continuous_model_from_params`).
    u_stamps_ns : (Nu,) sequence of int
        Input stamps [ns]; inputs may come at any times (only on change, say).
    u : (Nu, m) array_like
        Inputs.
    y_stamps_ns : (Ny,) sequence of int
        Measurement stamps [ns].
    y : (Ny, p) array_like
        Measurements.
    guard : GuardSettings, optional
        The node's gate settings (:func:`sysid.io.config.guard_settings_from_params`);
        default no gating.

    Returns
    -------
    StampedRun
        Every step that gave an estimate, in stamp order.

    """
    runner = StampedEstimator(make, timing, continuous, guard)
    m = runner.estimator.model.m
    us = np.asarray(u, dtype=float).reshape(len(u_stamps_ns), m)
    ys = np.asarray(y, dtype=float).reshape(len(y_stamps_ns), -1)
    pairer = StampPairer(timing, m)
    events = sorted([(int(t), 0, k) for k, t in enumerate(u_stamps_ns)] +
                    [(int(t), 1, k) for k, t in enumerate(y_stamps_ns)])
    samples: list[StampedSample] = []
    for stamp, kind, k in events:
        samples += pairer.add_input(stamp, us[k]) if kind == 0 else \
            pairer.add_measurement(stamp, ys[k])
    stepped = [(s, runner.step(s).result) for s in samples]
    samples = [s for s, result in stepped if result is not None]
    results = [result for _, result in stepped if result is not None]
    stacked: dict[str, Array] = {}
    if results:
        for item in fields(results[0]):
            values = [getattr(r, item.name) for r in results]
            if isinstance(values[0], np.ndarray) or np.isscalar(values[0]):
                stacked[item.name] = np.array(values, dtype=float)
    return StampedRun(np.array([s.stamp_ns for s in samples], dtype=np.int64),
                      np.array([s.prediction_ns for s in samples], dtype=np.int64), stacked)
