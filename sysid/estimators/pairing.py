"""
Pair inputs and measurements as they arrive one by one: by sample index, or by real stamps.

:class:`StampPairer` turns the u and y event streams into samples; the estimator that
steps through them, live (the nodes) and offline (:func:`sysid.estimators.stamped.
run_stamped`), is :class:`sysid.estimators.stamped.StampedEstimator`.

Estimators on real stamps
-------------------------
Sensors stamp their messages with the time of the sample (ROS time, integer nanoseconds),
with jitter and gaps; command topics are often published only when the value changes, and
a busy node may hear one topic well behind the other. This module turns such event
streams into estimator steps, the same way live and offline, so that the two agree to the
last bit whenever nothing had to be given up on.

The rules, written by hand because they are ours:

- **Input.** The input applied with a measurement stamped t is the last input stamped at or
  before t + ``input_tolerance`` * Ts (as a ZOH plant holds it; zeros before the first
  input). The tolerance admits an input clock slightly ahead of the measurement clock.
- **When a measurement is used.** Measurements are used in stamp order. ``input_mode``
  'periodic' (an input stamped with every sample, the plant's own): once an input stamped
  at or after t - tolerance has arrived. 'on_change' (an input published only when it
  changes): also once a later measurement has arrived. Either way at the latest
  ``input_wait`` seconds after the measurement arrived (the arrival clock is the caller's;
  offline there is none, and the end of the data releases what waits) or when
  ``max_pending`` wait; then the last input before it applies, and in periodic mode the
  sample is counted (``input_timeouts``). An input that arrives after the measurements it
  would have applied to is counted (``late_input``) and applies from the next one on; an
  input never restarts anything.
- **Timing modes.** A continuous-time model without delay states is predicted over the
  real interval between two measurements: exact ZOH discretization at that interval
  (cached by interval), process noise G Q G^T scaled by interval / Ts (Q is the per-sample
  covariance at Ts); intervals within 1 us of Ts use the model at Ts unchanged. Models
  with delay states or given in discrete time run on the Ts grid anchored at the first
  measurement: a measurement more than ``grid_tolerance`` * Ts off the grid is dropped
  (counted ``off_grid``), and grid samples without a measurement are predicted through.
- **The time line.** A measurement belongs to the running time line when it lies no more
  than ``max_late`` samples before the last one used and no more than ``max_gap``
  samples after the newest one. Within it, a stamp equal to one already taken is a
  duplicate and one at or before the last used is late (both dropped and counted), so
  the stamps of one run strictly increase and none is used twice. A measurement off the
  time line is held apart: ``restart_after`` consecutive ones, each within ``max_gap``
  samples after the one before, are a new time line (a restarted plant or bag, a pause
  longer than ``max_gap``), and the estimator restarts from its initial state at the
  first of them (``restarts``); an in-line measurement arriving first shows they were
  stray stamps (0, negative, far future): dropped and counted (``stray``). Inputs off the
  time line are kept aside (``off_line_inputs``) for such a restart.
- **Begun early.** Without feedthrough a measurement can be corrected before its input
  comes (:meth:`StampPairer.begin`: the first one waiting, when it is the next step);
  its step is still released by the rules above, and from the begin it counts as used
  for lateness.

:func:`sysid.estimators.base.hold_missing_inputs` applies the same input rule to recorded
arrays, so offline runs (``run_kalman``, ``run_observer``) match the nodes.
"""
from __future__ import annotations

import bisect
from collections import deque
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from sysid.errors import ConfigError
from sysid.timebase import to_ns

__all__ = ['INPUT_MODES', 'SNAP_NS', 'StampPairer', 'StampedSample', 'Timing']

Array = NDArray[np.float64]
Part = Literal['u', 'y']

SNAP_NS = 1000
INPUT_MODES = ('periodic', 'on_change')
#: Stray stamps remembered so that a later gap does not count them again as missing.
MAX_STRAYS_KEPT = 1000
#: Inputs off the time line kept for a restart (the newest ones).
OFF_LINE_INPUTS = 1000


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
        Longest gap [samples] within one time line; beyond, a new time line (a restart).
    max_late : int
        How far back [samples] a measurement counts as late; further back is off the line.
    max_pending : int
        How many measurements may wait for their input before the oldest is used.
    input_wait : float
        Longest wait [s] of a measurement for its input, on the caller's arrival clock.
    input_mode : {'periodic', 'on_change'}
        'periodic': an input is stamped with every sample; 'on_change': a later
        measurement also releases one (an input published only when it changes).
    restart_after : int
        Consecutive measurements on a new time line needed to restart there.

    """

    dt: float
    grid: bool
    input_tolerance: float = 0.1
    grid_tolerance: float = 0.5
    max_gap: int = 100
    max_late: int = 10
    max_pending: int = 10_000
    input_wait: float = 0.5
    input_mode: str = 'periodic'
    restart_after: int = 5

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ConfigError(f'Ts must be positive; got {self.dt!r}')
        if not 0.0 <= self.input_tolerance < 0.5:
            raise ConfigError('input_tolerance must be in [0, 0.5) (a fraction of Ts); got '
                              f'{self.input_tolerance!r}')
        if not 0.0 <= self.grid_tolerance <= 0.5:
            raise ConfigError('grid_tolerance must be in [0, 0.5] (a fraction of Ts); got '
                              f'{self.grid_tolerance!r}')
        if not (np.isfinite(self.input_wait) and 0.0 <= self.input_wait <= 3600.0):
            raise ConfigError('input_wait must be in [0, 3600] s (how long a measurement '
                              f'waits for its input); got {self.input_wait!r}')
        if self.input_mode not in INPUT_MODES:
            raise ConfigError(f'input_mode must be one of {", ".join(INPUT_MODES)}; got '
                              f'{self.input_mode!r}')
        for name, low in (('max_gap', 1), ('max_late', 0), ('max_pending', 1),
                          ('restart_after', 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ConfigError(f'{name} must be a whole number >= {low}; got {value!r}')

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
    input_timeout : bool
        Periodic input: the measurement was used without its input (it waited
        ``input_wait`` or ``max_pending`` were waiting, or a restart came first).

    """

    stamp_ns: int
    prediction_ns: int
    u: Array
    y: Array | None
    interval_ns: int | None
    u_held: bool = False
    restart: bool = False
    input_timeout: bool = False


class _Waiting(NamedTuple):
    stamp_ns: int
    values: Array
    arrival_ns: int | None


def _stamp_of(waiting: _Waiting) -> int:
    return waiting.stamp_ns


class StampPairer:
    """
    Collect stamped inputs and measurements; release estimator steps in stamp order.

    Every ``add_*`` call takes the arrival time ``now_ns`` (any monotonic clock, or None
    offline) and returns the steps that are ready, oldest first; :meth:`expire` releases
    what has waited ``input_wait`` and :meth:`flush` everything (the end of the data).

    Parameters
    ----------
    timing : Timing
        Sample period, mode and tolerances.
    inputs : int
        Number of inputs m.

    Attributes
    ----------
    late, duplicates, stray, off_grid : int
        Measurements dropped: at or before the last one used, a stamp already taken, off
        the time line without the evidence of a restart, off the Ts grid.
    late_input, off_line_inputs : int
        Inputs that came after the steps they would have applied to; inputs off the time
        line (kept aside for a restart).
    input_timeouts : int
        Periodic input: measurements used without their input.
    missing : int
        Measurements missing between two used ones: grid times predicted through, or in
        real-interval mode intervals over 1.5 Ts, rounded to whole samples.
    restarts : int
        New time lines the estimator restarted on.

    """

    def __init__(self, timing: Timing, inputs: int) -> None:
        self.timing = timing
        self.inputs = inputs
        self.late = 0
        self.duplicates = 0
        self.late_input = 0
        self.off_grid = 0
        self.restarts = 0
        self.stray = 0
        self.off_line_inputs = 0
        self.input_timeouts = 0
        self.missing = 0
        self._dt_ns = timing.dt_ns
        self._tol_ns = to_ns(timing.input_tolerance * timing.dt)
        self._wait_ns = to_ns(timing.input_wait)
        self._periodic = timing.input_mode == 'periodic'
        self._aside: deque[tuple[int, Array]] = deque(maxlen=OFF_LINE_INPUTS)
        self._u_stamps: list[int] = []
        self._u_values: list[Array] = []
        self._strays: list[int] = []  # stamps counted stray, sorted, not yet in a gap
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
        if not keep_inputs:
            self._u_stamps, self._u_values = [], []
            self._aside.clear()
        self._pending: list[_Waiting] = []
        self._candidates: list[_Waiting] = []
        self._last_ns: int | None = None
        self._last_index = 0
        self._anchor_ns: int | None = None
        self._restart_next = False
        self._begun_ns: int | None = None

    @property
    def last_stamp_ns(self) -> int | None:
        """Stamp of the last measurement used, or None before the first."""
        return self._last_ns

    @property
    def waiting(self) -> int:
        """Measurements waiting now: for their input, or as evidence of a new time line."""
        return len(self._pending) + len(self._candidates)

    def begin(self) -> tuple[int, Array, int] | None:
        """
        Let the next waiting measurement be corrected before its input has come.

        Possible when the first measurement waiting is the next step after the last one
        used (in grid mode at the next grid time), no restart is due and none is begun.
        From then on it counts as used for lateness: a measurement stamped before it that
        arrives later is late, since its step cannot come first any more. Its step is
        released by the usual rules.

        Returns
        -------
        tuple or None
            Its stamp [ns], its values and the interval [ns] its step will have; None when
            none can begin.

        """
        pending, last = self._pending, self._last_ns
        if not pending or last is None or self._restart_next or self._begun_ns is not None:
            return None
        head = pending[0]
        if self.timing.grid:
            if self._grid_index(head.stamp_ns) != self._last_index + 1:
                return None
            interval = self._dt_ns
        else:
            interval = head.stamp_ns - last
        self._begun_ns = head.stamp_ns
        return head.stamp_ns, head.values, interval

    # -- events ---------------------------------------------------------------------------
    def add_input(self, stamp_ns: int, values: Array,
                  now_ns: int | None = None) -> list[StampedSample]:
        """Add one input; return the steps that are now ready, oldest first."""
        values = np.asarray(values, dtype=float)
        if not self._input_in_line(stamp_ns):
            self.off_line_inputs += 1
            self._aside.append((stamp_ns, values))
            return self.expire(now_ns)
        if self._last_ns is not None and stamp_ns <= self._last_ns + self._tol_ns:
            self.late_input += 1  # too late for the steps already taken; kept for later ones
        where = bisect.bisect_right(self._u_stamps, stamp_ns)
        self._u_stamps.insert(where, stamp_ns)
        self._u_values.insert(where, values)
        return self._release_ready(now_ns)

    def add_measurement(self, stamp_ns: int, values: Array,
                        now_ns: int | None = None) -> list[StampedSample]:
        """Add one measurement; return the steps that are now ready, oldest first."""
        values = np.asarray(values, dtype=float)
        last = self._last_ns
        if last is not None and last < stamp_ns and not self._pending and \
                not self._candidates and not self.timing.grid and \
                self._measurement_in_line(stamp_ns):
            if self._covered(stamp_ns):
                # The usual measurement (after the last, nothing waiting, its input in): the
                # step that queueing it would release at once, without the queue.
                out = self._steps_for(stamp_ns, values, False)
                self._trim_inputs()
                return out
            # Its input not in yet (a node may begin it): the queue's insert, without the
            # checks that cannot fail here.
            self._pending.append(_Waiting(stamp_ns, values, now_ns))
            return self._release_ready(now_ns)
        return self._queue_measurement(stamp_ns, values, now_ns)

    def _queue_measurement(self, stamp_ns: int, values: Array,
                           now_ns: int | None) -> list[StampedSample]:
        waiting = _Waiting(stamp_ns, values, now_ns)
        if not self._measurement_in_line(stamp_ns):
            return self._hold_apart(waiting) + self.expire(now_ns)
        self._drop_stray(self._candidates)  # an in-line one came: those were stray stamps
        return self._accept(waiting)

    def expire(self, now_ns: int | None) -> list[StampedSample]:
        """Release the measurements that have waited ``input_wait`` for their input."""
        if now_ns is None or not self._pending:
            return []
        return self._release_ready(now_ns)

    def flush(self) -> list[StampedSample]:
        """Release every waiting measurement (the end of the data): all inputs are in."""
        out = self._release_all(timed_out=False)
        self._trim_inputs()
        return out

    # -- the time line --------------------------------------------------------------------
    def _newest_ns(self) -> int | None:
        last = self._last_ns
        if not self._pending:
            return last
        newest = self._pending[-1].stamp_ns
        return newest if last is None else max(newest, last)

    def _measurement_in_line(self, stamp_ns: int) -> bool:
        newest = self._newest_ns()
        if newest is None:
            return True
        oldest = self._last_ns if self._last_ns is not None else self._pending[0].stamp_ns
        return oldest - self.timing.max_late * self._dt_ns <= stamp_ns <= \
            newest + self.timing.max_gap * self._dt_ns

    def _input_in_line(self, stamp_ns: int) -> bool:
        newest = self._newest_ns()
        if newest is None or self._last_ns is None:
            return newest is None or stamp_ns <= newest + self.timing.max_gap * self._dt_ns
        return self._last_ns - self.timing.max_late * self._dt_ns - self._tol_ns <= stamp_ns \
            <= newest + self.timing.max_gap * self._dt_ns

    def _hold_apart(self, waiting: _Waiting) -> list[StampedSample]:
        """Hold a measurement off the time line: evidence of a new one, or a stray stamp."""
        held = self._candidates
        if held and not 0 < waiting.stamp_ns - held[-1].stamp_ns <= \
                self.timing.max_gap * self._dt_ns:
            self._drop_stray(held)
        held.append(waiting)
        if len(held) < self.timing.restart_after:
            return []
        return self._restart_on(list(held))

    def _drop_stray(self, held: list[_Waiting]) -> None:
        """Count held measurements as stray; their stamps are no loss in a later gap."""
        self.stray += len(held)
        for waiting in held:
            bisect.insort(self._strays, waiting.stamp_ns)
        del self._strays[:-MAX_STRAYS_KEPT]
        held.clear()

    def _restart_on(self, line: list[_Waiting]) -> list[StampedSample]:
        """Start a new time line at ``line[0]``: what waits on the old one goes first."""
        out = self._release_all(timed_out=True)
        first, last = line[0].stamp_ns, line[-1].stamp_ns
        if self._last_ns is not None and first > self._last_ns:
            # A gap too long for one time line lost its samples all the same (an
            # overloaded reader): they are missing, as in a shorter gap.
            self.missing += self._lost_between(self._last_ns, first)
        keep = bisect.bisect_right(self._u_stamps, first + self._tol_ns)
        low = first - self.timing.max_late * self._dt_ns
        high = last + self.timing.max_gap * self._dt_ns
        inputs = list(zip(self._u_stamps[:keep], self._u_values[:keep])) + \
            [(s, v) for s, v in self._aside if low <= s <= high]
        aside = [(s, v) for s, v in self._aside if not low <= s <= high]
        self.reset()
        inputs.sort(key=lambda item: item[0])
        self._u_stamps = [s for s, _ in inputs]
        self._u_values = [v for _, v in inputs]
        self._aside.extend(aside)
        self.restarts += 1
        self._restart_next = True
        for waiting in line:
            out += self._accept(waiting)
        return out

    def _release_all(self, timed_out: bool) -> list[StampedSample]:
        out: list[StampedSample] = []
        while self._pending:
            out += self._release_head(timed_out)
        return out

    # -- measurements on the time line ----------------------------------------------------
    def _accept(self, waiting: _Waiting) -> list[StampedSample]:
        stamp_ns = waiting.stamp_ns
        where = bisect.bisect_left(self._pending, stamp_ns, key=_stamp_of)
        neighbours = self._pending[max(where - 1, 0):where + 1]
        if stamp_ns == self._last_ns or any(w.stamp_ns == stamp_ns for w in neighbours):
            self.duplicates += 1
            return []
        if self._last_ns is not None and stamp_ns < self._last_ns or \
                self._begun_ns is not None and stamp_ns < self._begun_ns:
            self.late += 1
            return []
        if self.timing.grid:
            if self._anchor_ns is None:
                self._anchor_ns = stamp_ns
            offset = (stamp_ns - self._anchor_ns) / self._dt_ns
            if abs(offset - round(offset)) > self.timing.grid_tolerance + 1e-12:
                self.off_grid += 1
                return []
            index = self._grid_index(stamp_ns)
            if any(self._grid_index(w.stamp_ns) == index for w in neighbours) or \
                    (self._last_ns is not None and index <= self._last_index):
                self.late += 1
                return []
        self._pending.insert(where, waiting)
        return self._release_ready(waiting.arrival_ns)

    def _release_ready(self, now_ns: int | None) -> list[StampedSample]:
        out: list[StampedSample] = []
        while self._pending:
            head = self._pending[0]
            covered = self._covered(head.stamp_ns)
            later = not self._periodic and len(self._pending) > 1
            waited = now_ns is not None and head.arrival_ns is not None and \
                now_ns - head.arrival_ns >= self._wait_ns
            if not (covered or later or waited or len(self._pending) > self.timing.max_pending):
                break
            out += self._release_head(timed_out=not (covered or later))
        if out:
            self._trim_inputs()
        return out

    def _release_head(self, timed_out: bool) -> list[StampedSample]:
        head = self._pending.pop(0)
        timed_out = timed_out and self._periodic and not self._covered(head.stamp_ns)
        self.input_timeouts += timed_out
        return self._steps_for(head.stamp_ns, head.values, timed_out)

    def _covered(self, stamp_ns: int) -> bool:
        """Whether an input stamped at or after ``stamp_ns`` (less the tolerance) is in."""
        if not self.inputs:  # a model without inputs: a measurement waits for nothing
            return True
        return bool(self._u_stamps) and self._u_stamps[-1] >= stamp_ns - self._tol_ns

    def _trim_inputs(self) -> None:
        """Forget the inputs before the one that applies to the last measurement used."""
        if self._last_ns is None:
            return
        keep = max(bisect.bisect_right(self._u_stamps, self._last_ns + self._tol_ns) - 1, 0)
        del self._u_stamps[:keep], self._u_values[:keep]

    def _lost_between(self, start_ns: int, end_ns: int) -> int:
        """Measurements lost between two used stamps: their Ts slots less the stray ones."""
        strays = self._strays
        inside = bisect.bisect_left(strays, end_ns) - bisect.bisect_right(strays, start_ns)
        del strays[:bisect.bisect_left(strays, end_ns)]  # counted once, as stray
        return max(round((end_ns - start_ns) / self._dt_ns) - 1 - inside, 0)

    def _grid_index(self, stamp_ns: int) -> int:
        return int(round((stamp_ns - (self._anchor_ns or 0)) / self._dt_ns))

    def _grid_ns(self, index: int) -> int:
        return (self._anchor_ns or 0) + to_ns(index * self.timing.dt)

    def _input_at(self, stamp_ns: int) -> tuple[Array, bool]:
        where = bisect.bisect_right(self._u_stamps, stamp_ns + self._tol_ns)
        if where == 0:
            return np.zeros(self.inputs), self.inputs > 0  # no input held when there is none
        return self._u_values[where - 1], self._u_stamps[where - 1] < stamp_ns - self._tol_ns

    def _steps_for(self, stamp: int, y: Array, timed_out: bool) -> list[StampedSample]:
        out: list[StampedSample] = []
        if self.timing.grid:
            index = self._grid_index(stamp)
            if self._last_ns is not None:
                if index - self._last_index > 1:
                    self.missing += self._lost_between(self._last_ns, stamp)
                for missing in range(self._last_index + 1, index):
                    at = self._grid_ns(missing)
                    u, _ = self._input_at(at)
                    out.append(StampedSample(at, self._grid_ns(missing + 1), u, None,
                                             self._dt_ns, u_held=True))
            interval = None if self._last_ns is None else self._dt_ns
            prediction = self._grid_ns(index + 1)
            self._last_index = index
        else:
            interval = None if self._last_ns is None else stamp - self._last_ns
            if interval is not None and 2 * interval > 3 * self._dt_ns:  # jitter < Ts / 2: none
                self.missing += self._lost_between(stamp - interval, stamp)
            prediction = stamp + self._dt_ns
        u, held = self._input_at(stamp)
        restart, self._restart_next = self._restart_next, False
        self._begun_ns = None
        out.append(StampedSample(stamp, prediction, u, y, interval, u_held=held,
                                 restart=restart, input_timeout=timed_out))
        self._last_ns = stamp
        return out
