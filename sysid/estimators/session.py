"""
One estimation session: what a node and an offline run both do with stamped events.

:class:`EstimationSession` takes input and measurement events as they come (stamps in ns,
values as numbers) and runs one estimator on them:

- pairing (:class:`~sysid.estimators.pairing.StampPairer`): which input goes with which
  measurement, prediction over the real interval or on the Ts grid, stray, late and
  duplicate stamps, restarts on a new time line, inputs that never come;
- the guard (:mod:`sysid.estimators.guard`): values beyond the model's scale refused,
  numerical failures undone, gating, re-initialization;
- the operating point: the model describes deviations from ``u0`` and ``y0``;
- the early begin: without feedthrough a measurement is corrected as it arrives, and the
  step is finished when its input is known (the numbers are those of one step);
- runtime changes deferred while a begun step is half done;
- the counters, and the diagnostics as a pure function of them (:func:`assess`).

What a step gives goes to a :class:`Sink`: the kalman node publishes it, :func:`run_stamped`
(the offline run) stacks it. So the node keeps only ROS (parameters,
QoS, messages, services, lifecycle, publishing), and its output over a run equals the
offline run on the same stamped data.
"""
from __future__ import annotations

from dataclasses import fields, replace
import operator
from typing import Any, Callable, Protocol, Sequence

import numpy as np
from numpy.typing import NDArray

from sysid.estimators.guard import GuardSettings
from sysid.estimators.pairing import StampedSample, StampPairer, Timing
from sysid.estimators.stamped import StampedEstimator, StampedRun
from sysid.models.statespace import LinearModel

__all__ = ['EstimationSession', 'PAIRING_COUNTERS', 'Sink', 'assess', 'run_stamped']

Array = NDArray[np.float64]

#: Pairing counters of dropped measurement stamps, with what the notice says of them.
STAMP_DROPS = (('duplicates', 'a stamp already taken (duplicate)'),
               ('late', 'a stamp at or before the last one used (late)'),
               ('stray', 'stray stamps off the time line, not followed by {restart_after} '
                         'consecutive ones'))
_stamp_drop_counts = operator.attrgetter(*(key for key, _ in STAMP_DROPS))
#: The pairer's counters the diagnostics report.
PAIRING_COUNTERS = ('late', 'duplicates', 'stray', 'late_input', 'off_line_inputs',
                    'input_timeouts', 'off_grid', 'restarts', 'waiting')
#: Counters that make the diagnostics WARN, with what the message says.
_PAIRING_PROBLEMS = (('late', 'late'), ('duplicates', 'duplicate stamps'),
                     ('stray', 'stray stamps'),
                     ('input_timeouts', 'used without their input after input_wait'))
_GUARD_PROBLEMS = (('gated', 'measurements gated'), ('numerical_failures', 'numerical failures'),
                   ('reinitializations', 're-initializations'))


class Sink(Protocol):
    """Where a session's results go (a node publishes them; an offline run keeps them)."""

    def corrected(self, result: Any, stamp_ns: int, corrected: bool) -> None:
        """Take x(k|k) of the measurement stamped ``stamp_ns`` (``corrected``: e_k is valid)."""

    def predicted(self, result: Any, stamp_ns: int, prediction_ns: int) -> None:
        """Take the whole step of ``stamp_ns``: x(k+1|k), stamped ``prediction_ns``."""

    def notice(self, kind: str, text: str) -> None:
        """Take a warning of one kind (the sink says it at most now and then)."""


class EstimationSession:
    """
    One estimator on stamped events: pairing, guard, operating point, begun steps, counters.

    Parameters
    ----------
    make : callable
        Returns a fresh estimator at its initial state (again at each restart and reset).
    timing : Timing
        Sample period, mode and tolerances (:func:`sysid.io.config.timing_from_params`).
    continuous : LinearModel or None
        Continuous model for real-interval prediction; None on the Ts grid.
    guard : GuardSettings, optional
        Gate and re-initialization settings; default no gating.
    inputs : int
        Number of inputs m.
    sink : Sink
        Gets every result and notice.
    u0, y0 : array_like, optional
        Operating point: the model describes u - u0 and y - y0 (default zero).

    """

    def __init__(self, make: Callable[[], Any], timing: Timing, continuous: LinearModel | None,
                 guard: GuardSettings | None, inputs: int, sink: Sink, u0: Any = None,
                 y0: Any = None) -> None:
        self.runner = StampedEstimator(make, timing, continuous, guard)
        self.pairer = StampPairer(timing, inputs)
        self.sink = sink
        self.u0 = np.zeros(inputs) if u0 is None else np.asarray(u0, dtype=float)
        self.y0 = None if y0 is None else np.asarray(y0, dtype=float)
        self._offset = bool(self.u0.any() or (self.y0 is not None and self.y0.any()))
        self._early_ns: int | None = None  # the stamp whose x(k|k) went out before its input
        self._deferred: list[Callable[[], None]] = []  # changes for after the begun step
        self._stamp_counts: tuple[int, ...] = (0, 0, 0)  # the drops noticed so far
        self.counts = {'samples': 0, 'measurements': 0, 'rejected_input': 0,
                       'rejected_measurement': 0, 'missing_input': 0,
                       'estimates_before_input': 0}

    @property
    def estimator(self) -> Any:
        """The estimator running now."""
        return self.runner.estimator

    @estimator.setter
    def estimator(self, estimator: Any) -> None:
        """Swap in a rebuilt estimator (a runtime model change); it keeps the timing."""
        self.runner.estimator = estimator

    @property
    def timing(self) -> Timing:
        """The timing the samples are made with."""
        return self.pairer.timing

    # -- events --------------------------------------------------------------------------
    def check_value(self, part: str, values: Array) -> str | None:
        """Why an input ('u') or measurement ('y') cannot be used (counted), or None."""
        return self.runner.guard.check_value(part, values)

    def reject(self, part: str) -> None:
        """Count a message of ``part`` ('u' or 'y') that could not be used."""
        self.counts['rejected_input' if part == 'u' else 'rejected_measurement'] += 1

    def add_input(self, stamp_ns: int, values: Array, now_ns: int | None = None) -> None:
        """Take an input stamped ``stamp_ns``; what it completes is stepped."""
        for sample in self.pairer.add_input(stamp_ns, values, now_ns):
            self._process(sample)
        self._begin_next()

    def add_measurement(self, stamp_ns: int, values: Array, now_ns: int | None = None) -> None:
        """Take a measurement stamped ``stamp_ns``; what it completes is stepped."""
        for sample in self.pairer.add_measurement(stamp_ns, values, now_ns):
            self._process(sample)
        self._begin_next()
        self._notice_stamp_drops(stamp_ns)

    def expire(self, now_ns: int) -> None:
        """Step the measurements that waited ``input_wait`` for their input."""
        for sample in self.pairer.expire(now_ns):
            self._process(sample)
        self._begin_next()

    def flush(self) -> None:
        """Step everything still waiting (the end of the data: every input is in)."""
        for sample in self.pairer.flush():
            self._process(sample)

    def reset(self) -> None:
        """Back to x0 and P0; the next measurement starts a new run (inputs are kept)."""
        self.runner.reset()
        self._early_ns = None
        self.pairer.reset(keep_inputs=True)  # an input published only on change still holds

    def change(self, apply: Callable[[], None]) -> bool:
        """
        Apply a runtime change now, or after the step begun without its input.

        Returns whether it was deferred.

        """
        if self.runner.begun_ns is not None:  # a sample half done: the change is for the next
            self._deferred.append(apply)
            return True
        apply()
        return False

    # -- steps ---------------------------------------------------------------------------
    def _begin_next(self) -> None:
        """Begin the next waiting measurement's step before its input, if it can be."""
        if self.runner.can_begin:
            begun = self.pairer.begin()
            if begun is not None:
                self._begin(*begun)

    def _begin(self, stamp: int, values: Array, interval: int) -> None:
        """Correct with a measurement whose input has not come yet; x(k|k) goes out now."""
        y = values - self.y0 if self._offset and self.y0 is not None else values
        guarded = self.runner.begin(stamp, y, interval)
        self._early_ns = stamp
        self.counts['estimates_before_input'] += 1
        if guarded.message:
            self.sink.notice(f'guard {guarded.event}', f'at stamp {stamp} ns: {guarded.message}')
        if guarded.result is not None:
            self.sink.corrected(guarded.result, stamp, guarded.corrected)

    def _process(self, sample: StampedSample) -> None:
        if sample.restart:
            timing = self.timing
            self.sink.notice(
                'restart',
                f'a new time line: {timing.restart_after} consecutive measurements from stamp '
                f'{sample.stamp_ns} ns lie more than {timing.max_late} Ts before or '
                f'{timing.max_gap} Ts after the last ones; restarting the estimator from the '
                'initial state')
        if sample.input_timeout:
            self.sink.notice(
                'input timeout',
                f'the measurement at stamp {sample.stamp_ns} ns was used without its input '
                f'(none stamped at or after it within input_wait {self.timing.input_wait:g} '
                's); the last input before it applies; for an input published only on change '
                'set input_mode: on_change')
        counts = self.counts
        counts['missing_input'] += sample.u_held
        counts['samples'] += 1
        counts['measurements'] += sample.y is not None
        if self._offset:  # the model describes deviations from the operating point
            sample = replace(sample, u=sample.u - self.u0,
                             y=None if sample.y is None or self.y0 is None
                             else sample.y - self.y0)
        guarded = self.runner.step(sample)
        early, self._early_ns = sample.stamp_ns == self._early_ns, None
        while self._deferred:
            self._deferred.pop(0)()
        if guarded.message:
            self.sink.notice(f'guard {guarded.event}',
                             f'at stamp {sample.stamp_ns} ns: {guarded.message}')
        result = guarded.result
        if result is None:
            return  # nothing to send (counted by the guard)
        if not early:  # else x(k|k) went out when the measurement came (_begin)
            self.sink.corrected(result, sample.stamp_ns, guarded.corrected)
        self.sink.predicted(result, sample.stamp_ns, sample.prediction_ns)
        prepare = getattr(self.estimator, 'prepare', None)
        if prepare is not None:  # the next sample's covariance update, before its data
            prepare()

    def _notice_stamp_drops(self, stamp: int) -> None:
        """Notice measurement stamps dropped since the last notice, one kind at a time."""
        pairer = self.pairer
        counts = _stamp_drop_counts(pairer)
        if counts == self._stamp_counts:  # the usual case: nothing new
            return
        for (key, what), count, said in zip(STAMP_DROPS, counts, self._stamp_counts):
            if count > said:
                what = what.format(restart_after=pairer.timing.restart_after)
                self.sink.notice(f'stamps {key}', f'dropped measurement(s) with {what}, near '
                                                  f'stamp {stamp} ns ({key}: {count})')
        self._stamp_counts = counts

    # -- diagnostics ---------------------------------------------------------------------
    def diagnostics(self) -> dict[str, object]:
        """Every counter of the session: its own, the pairer's and the guard's."""
        pairer = self.pairer
        values: dict[str, object] = dict(self.counts)
        values.update((key, getattr(pairer, key)) for key in PAIRING_COUNTERS)
        values['missing_measurement'] = pairer.missing
        values['timing'] = 'Ts grid' if pairer.timing.grid else 'measurement stamps'
        values['input_mode'] = pairer.timing.input_mode
        guard = self.runner.guard
        values.update(guard.counts)
        values['gate_nis'] = f'{guard.threshold:.4g}'
        return values


def assess(values: dict[str, Any]) -> tuple[list[str], list[str]]:
    """
    Return what makes a session's diagnostics WARN, and what they only name.

    A pure function of the counters (:meth:`EstimationSession.diagnostics` plus a node's
    ``callback_errors`` and ``nis_consistent``): problems are rejected messages, late,
    duplicate and stray stamps, input timeouts, gated measurements, numerical failures,
    re-initializations, callback errors and an inconsistent NIS; missing measurements and
    restarts are named without WARN (a sensor that skips a sample or a source that
    restarts is a fact of the data, not a fault of the estimator).

    """
    problems = []
    rejected = int(values.get('rejected_input', 0)) + int(values.get('rejected_measurement', 0))
    if rejected:
        problems.append(f'{rejected} messages rejected')
    problems += [f'{values[key]} measurements {what}' for key, what in _PAIRING_PROBLEMS
                 if values.get(key)]
    problems += [f'{values[key]} {what}' for key, what in _GUARD_PROBLEMS if values.get(key)]
    if values.get('callback_errors'):
        problems.append(f'{values["callback_errors"]} callback errors')
    if values.get('nis_consistent') is False:
        problems.append('NIS mean outside its 95 % interval')
    notes = [text for count, text in (
        (values.get('missing_measurement'),
         f'{values.get("missing_measurement")} measurements missing'),
        (values.get('restarts'), f'{values.get("restarts")} restarts on a new time line'))
        if count]
    return problems, notes


def run_stamped(make: Callable[[], Any], timing: Timing, continuous: LinearModel | None,
                u_stamps_ns: Sequence[int], u: Any, y_stamps_ns: Sequence[int],
                y: Any, guard: GuardSettings | None = None, u0: Any = None,
                y0: Any = None) -> StampedRun:
    """
    Run an estimator over stamped input and measurement events, exactly as the nodes do.

    The events go through the same :class:`EstimationSession` a node drives, in stamp
    order (an input before a measurement of the same stamp).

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
    u0, y0 : array_like, optional
        Operating point (``model.u0``, ``model.y0``; :func:`sysid.io.config.operating_point`):
        the estimator runs on u - u0 and y - y0, as the node does.

    Returns
    -------
    StampedRun
        Every step that gave an estimate, in stamp order (what would wait for a later
        message in a node is used at the end of the data, as a node does after
        ``input_wait``).

    """
    steps = _Steps()
    m = make().model.m
    session = EstimationSession(make, timing, continuous, guard, m, steps, u0, y0)
    us = np.asarray(u, dtype=float).reshape(len(u_stamps_ns), m)
    ys = np.asarray(y, dtype=float).reshape(len(y_stamps_ns), -1)
    events = sorted([(int(t), 0, k) for k, t in enumerate(u_stamps_ns)] +
                    [(int(t), 1, k) for k, t in enumerate(y_stamps_ns)])
    for stamp, kind, k in events:
        if kind == 0:
            session.add_input(stamp, us[k])
        else:
            session.add_measurement(stamp, ys[k])
    session.flush()  # the end of the data: what still waits has all its inputs
    return steps.stacked()


class _Steps:
    """The sink of :func:`run_stamped`: keeps every whole step."""

    def __init__(self) -> None:
        self.stamps: list[int] = []
        self.predictions: list[int] = []
        self.results: list[Any] = []

    def corrected(self, result: Any, stamp_ns: int, corrected: bool) -> None:
        """Ignore x(k|k) alone: the whole step comes with :meth:`predicted`."""

    def predicted(self, result: Any, stamp_ns: int, prediction_ns: int) -> None:
        self.stamps.append(stamp_ns)
        self.predictions.append(prediction_ns)
        self.results.append(result)

    def notice(self, kind: str, text: str) -> None:
        """Say nothing offline: the counts tell."""

    def stacked(self) -> StampedRun:
        fields_: dict[str, Array] = {}
        if self.results:
            for item in fields(self.results[0]):
                values = [getattr(r, item.name) for r in self.results]
                if isinstance(values[0], np.ndarray) or np.isscalar(values[0]):
                    fields_[item.name] = np.array(values, dtype=float)
        return StampedRun(np.array(self.stamps, dtype=np.int64),
                          np.array(self.predictions, dtype=np.int64), fields_)
