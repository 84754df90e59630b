"""
Pair inputs and measurements as they arrive one by one: by sample index, or by real stamps.

:class:`StampPairer` turns the u and y event streams into samples; the estimator that
steps through them, live (the nodes) and offline (:func:`sysid.estimators.stamped.
run_stamped`), is :class:`sysid.estimators.stamped.StampedEstimator`.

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

:func:`sysid.estimators.base.hold_missing_inputs` applies the same input rule to recorded
arrays, so offline runs (``run_kalman``, ``run_observer``) match the nodes.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from sysid.errors import ConfigError
from sysid.timebase import to_ns

__all__ = ['SNAP_NS', 'StampPairer', 'StampedSample', 'Timing']

Array = NDArray[np.float64]
Part = Literal['u', 'y']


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
