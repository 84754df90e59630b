"""
Several sensors, one Kalman estimate: partial asynchronous updates and out-of-sequence data.

Each :class:`Sensor` measures some outputs of the model (its rows of C) with its own noise
covariance R, at its own stamps. :class:`FusionSession` takes input and measurement events
as they come (stamps in ns) and keeps one estimate:

- the filter predicts over the real interval between two events (a continuous model: exact
  ZOH at the interval, process noise scaled by interval / Ts as in
  :class:`~sysid.estimators.stamped.StampedEstimator`; a continuous nonlinear model: its
  RK4 over the interval; a discrete model: whole Ts steps), the input held from its stamp;
- the measurements of one stamp are one update with their rows of C and their R stacked;
- a history of ``history_length`` seconds (posterior states and covariances, inputs and
  measurements) is kept: a measurement or input older than the newest measurement used is
  inserted at its stamp and the filter re-runs from the state before it, so the result is
  that of in-order arrival; older than the history it is dropped and counted (``late``);
- every estimate goes to a :class:`FusionSink`, marked with the re-run counter and the stamp
  the re-run restarted from, so a consumer can tell a re-published estimate;
- counters per sensor (samples, rate, last stamp, late, duplicates, rejected, gated,
  timeouts, NIS) for the diagnostics.

The numbers of each mode (linear Kalman, EKF, UKF, Luenberger observer) are in
:mod:`sysid.estimators.fusion_math`; this module keeps the history, order and counters.

:func:`run_fused` is the offline runner: the same session on recorded streams, in stamp order.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass, field, replace
import re
from typing import Any, Mapping, Protocol, Sequence

import numpy as np
from numpy.typing import NDArray

from sysid.design.kalman_gains import solve_small
from sysid.errors import ConfigError
from sysid.estimators.fusion_math import (
    _block_diagonal,
    fusion_math,
    FUSION_MODES,
    IntervalZoh,
    Stack,
)
from sysid.estimators.guard import DEFAULT_GATE_FALSE_ALARM, gate_threshold, value_limit
from sysid.models.nonlinear import NonlinearModel
from sysid.models.statespace import LinearModel
from sysid.timebase import to_seconds

__all__ = ['FusedRun', 'FusedStep', 'FusedSteps', 'FusionSession', 'FusionSink', 'IntervalZoh',
           'Sensor',
           'SENSOR_TYPES', 'SensorCounts', 'check_sensor_names', 'run_fused',
           'sensors_from_params', 'session_from_params']

Array = NDArray[np.float64]

#: Most stamps kept for re-runs, whatever history_length says: a late measurement re-runs at
#: most this many updates (a few tens of ms), so a long history at a high rate cannot stall.
MAX_HISTORY = 2000
#: Stamps beyond the history are forgotten in batches of this many (the check per message
#: is a bisection; forgetting one stamp per message cost a tenth of an update).
PRUNE_BATCH = 64
#: Message types a sensor may publish, with the field that carries its variance (Jazzy's
#: sensor_msgs/Range has one too).
SENSOR_TYPES = {'joint_state': 'effort', 'fluid_pressure': 'variance',
                'temperature': 'variance', 'range': 'variance'}
#: A sensor's name: one token of a parameter name.
_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*')


@dataclass(frozen=True)
class Sensor:
    """
    One sensor: which model outputs it measures, and how precisely.

    Attributes
    ----------
    name : str
        Its name (``sensors.NAME`` in the params).
    outputs : tuple of int
        Its rows of C, in the order of its values.
    R : (q, q) ndarray
        Its noise covariance, q = len(outputs), positive definite.
    timeout : float
        Silence [s] after which the diagnostics warn; 0 = never.
    use_message_variance : bool
        Its messages carry their variance, which replaces R (time-varying mode only).

    """

    name: str
    outputs: tuple[int, ...]
    R: Array
    timeout: float = 0.0
    use_message_variance: bool = False


@dataclass(frozen=True)
class FusedStep:
    """
    The estimate after the measurements of one stamp.

    Attributes
    ----------
    stamp_ns : int
        Their stamp.
    sensors : tuple of str
        The sensors used in the update (gated ones left out).
    x_post, P_post : ndarray
        x(t|t) and P(t|t).
    innovation : (q,) ndarray
        e = y - C_S x(t|t-) - D_S u of the stacked rows of the sensors used.
    S : (q, q) ndarray
        Its covariance.
    nis : float
        e^T S^-1 e (0 when no sensor was used).
    reruns : int
        How many re-runs the session has made so far (0: none yet).
    restart_ns : int or None
        The stamp this estimate's re-run started from; None on first arrival.

    """

    stamp_ns: int
    sensors: tuple[str, ...]
    x_post: Array
    P_post: Array
    innovation: Array
    S: Array
    nis: float
    reruns: int = 0
    restart_ns: int | None = None


class FusionSink(Protocol):
    """Where a fusion session's estimates go (a node publishes them; run_fused keeps them)."""

    def fused(self, step: FusedStep) -> None:
        """Take the estimate of one stamp (again, marked, after a re-run)."""

    def notice(self, kind: str, text: str) -> None:
        """Take a warning of one kind (the sink says it at most now and then)."""


@dataclass
class SensorCounts:
    """What the diagnostics say of one sensor."""

    samples: int = 0
    late: int = 0
    duplicates: int = 0
    rejected: int = 0
    gated: int = 0
    timeouts: int = 0
    first_stamp_ns: int | None = None
    last_stamp_ns: int | None = None
    last_arrival_ns: int | None = None
    silent: bool = False
    nis_sum: float = 0.0
    nis_count: int = 0
    gate_nis: float = float('inf')

    def rate(self) -> float:
        """Return the samples per second over their stamps (0 before two)."""
        if self.samples < 2 or self.first_stamp_ns is None or self.last_stamp_ns is None or \
                self.last_stamp_ns <= self.first_stamp_ns:
            return 0.0
        return (self.samples - 1) / to_seconds(self.last_stamp_ns - self.first_stamp_ns)

    def values(self) -> dict[str, object]:
        """Return the counters as diagnostic values."""
        nis = self.nis_sum / self.nis_count if self.nis_count else float('nan')
        return {'samples': self.samples, 'rate': round(self.rate(), 6),
                'last_stamp_ns': self.last_stamp_ns, 'late': self.late,
                'duplicates': self.duplicates, 'rejected': self.rejected,
                'gated': self.gated, 'timeouts': self.timeouts, 'nis_mean': nis,
                'gate_nis': f'{self.gate_nis:.4g}'}


@dataclass
class _Posterior:
    """The estimate at a stamp (``prior``: x(t|t-) and P(t|t-) at the first stamp instead)."""

    stamp_ns: int | None
    x: Array
    P: Array
    prior: bool = False


@dataclass
class _History:
    """Measurements (by stamp and sensor), inputs and posteriors kept for re-runs."""

    groups: dict[int, dict[str, Array]] = field(default_factory=dict)
    stamps: list[int] = field(default_factory=list)  # sorted keys of groups
    posteriors: dict[int, _Posterior] = field(default_factory=dict)  # of stamps processed
    input_stamps: list[int] = field(default_factory=list)
    inputs: list[Array] = field(default_factory=list)
    noise: dict[tuple[int, str], Array] = field(default_factory=dict)  # R from messages
    nis: dict[tuple[int, str], float] = field(default_factory=dict)  # of each sensor used


@dataclass
class _Run:
    """What one run over the history computes, kept only when all of it succeeded."""

    reruns: int
    restart_ns: int | None
    states: list[_Posterior] = field(default_factory=list)
    steps: list[FusedStep] = field(default_factory=list)
    nis: dict[tuple[int, str], float | None] = field(default_factory=dict)  # None: gated
    gated: set[tuple[int, str]] = field(default_factory=set)


class FusionSession:
    """
    One estimate from several sensors' stamped measurements (see the module).

    Parameters
    ----------
    model : LinearModel or NonlinearModel
        Discrete linear model (its Ts is that of Q), observable with all sensors together;
        or a nonlinear model (modes ekf and ukf; a continuous one is integrated over the
        real intervals, a discrete one steps on the Ts grid).
    Q : (g, g) array_like
        Process-noise covariance per Ts.
    sensors : sequence of Sensor
        The sensors, their rows of C and their R.
    sink : FusionSink
        Gets every estimate and notice.
    continuous : LinearModel or None
        Continuous linear model for prediction over real intervals; None: whole Ts steps
        (stamps on the grid of the first one, off-grid ones rejected). Not with a
        nonlinear model.
    history_length : float
        Seconds of history kept for out-of-sequence data (0: none, late is dropped); at
        most MAX_HISTORY stamps.
    x0, P0 : array_like, optional
        Prior at the first stamp (default zeros and identity; the observer has no P0).
    mode : str
        'time_varying', 'steady_state' (a gain per set of sensors, computed once), 'ekf',
        'ukf' or 'observer' (a Luenberger gain per set of sensors, placed once; no
        covariance: P is a (0, 0) array); see :mod:`sysid.estimators.fusion_math`.
    gate_false_alarm : float
        Per-sensor NIS gate (0: none): a sensor whose NIS exceeds its chi-square quantile is
        left out of its update and counted (not with the observer, which has no S).
    u0, y0 : array_like, optional
        Operating point: the model describes u - u0 and y - y0.
    poles : (plant_order,) array_like, optional
        Discrete observer poles (mode observer).
    ukf : (alpha, beta, kappa), optional
        Sigma-point scaling (mode ukf; default :data:`sysid.estimators.ukf.UKF_DEFAULTS`).

    """

    def __init__(self, model: LinearModel | NonlinearModel, Q: Any, sensors: Sequence[Sensor],
                 sink: FusionSink, continuous: LinearModel | None = None,
                 history_length: float = 1.0, x0: Any = None, P0: Any = None,
                 mode: str = 'time_varying', gate_false_alarm: float = 0.0, u0: Any = None,
                 y0: Any = None, poles: Any = None,
                 ukf: tuple[float, float, float] | None = None) -> None:
        model.require_discrete('the fused Kalman filter')
        if mode not in FUSION_MODES:
            raise ConfigError(f'mode must be one of {", ".join(FUSION_MODES)} for several '
                              f'sensors; got {mode!r}')
        nonlinear = isinstance(model, NonlinearModel)
        if nonlinear and continuous is not None:
            raise ConfigError('continuous: a nonlinear model integrates its own intervals; '
                              'give no continuous linear model with it')
        if not history_length >= 0.0 or not np.isfinite(history_length):
            raise ConfigError(f'history_length must be a finite number of seconds >= 0; got '
                              f'{history_length!r}')
        self.model, self.mode, self.sink = model, mode, sink
        self.sensors = {sensor.name: _checked_sensor(sensor, model.p) for sensor in sensors}
        if not self.sensors:
            raise ConfigError('sensors must name at least one sensor')
        varying = [name for name, sensor in self.sensors.items() if sensor.use_message_variance]
        if varying and mode in ('steady_state', 'observer'):
            raise ConfigError(f'sensors.{varying[0]}.use_message_variance needs mode '
                              f'time_varying, ekf or ukf ({mode} fixes its gains once, for a '
                              'fixed R); set one of them or use_message_variance: false')
        if mode == 'observer' and gate_false_alarm > 0.0:
            raise ConfigError('gating.false_alarm: the observer has no innovation covariance '
                              'to gate with; set it 0')
        self.Q = np.asarray(Q, dtype=float)
        self._math = fusion_math(mode, model, self.Q, continuous,
                                 {name: s.outputs for name, s in self.sensors.items()},
                                 poles=poles, ukf=ukf,
                                 noise={name: s.R for name, s in self.sensors.items()})
        self._dt_ns = int(round(float(model.dt or 0.0) * 1e9))
        self._real_intervals = continuous is not None or \
            (isinstance(model, NonlinearModel) and model.continuous)
        self._history_ns = int(round(history_length * 1e9))
        self._u0 = np.zeros(model.m) if u0 is None else np.asarray(u0, dtype=float)
        self._y0 = np.zeros(model.p) if y0 is None else np.asarray(y0, dtype=float)
        n = model.n
        x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).reshape(n)
        P0 = np.eye(n) if P0 is None else np.asarray(P0, dtype=float).reshape(n, n)
        if not self._math.covariance:
            P0 = np.zeros((0, 0))
        self._base = _Posterior(None, x0, P0, prior=True)
        self._history = _History()
        self._stacks: dict[tuple[str, ...], Stack] = {}
        self._y0_rows = {name: self._y0[list(sensor.outputs)]
                         for name, sensor in self.sensors.items()}
        # h of a nonlinear model may depend on u: an input at the newest stamp re-runs it
        self._feedthrough = not isinstance(model, LinearModel) or bool(np.any(model.D))
        self._limit = value_limit(model)  # larger values are refused (as the guard does)
        self.counts = {name: SensorCounts(gate_nis=gate_threshold(gate_false_alarm,
                                                                  len(sensor.outputs)))
                       for name, sensor in self.sensors.items()}
        self.totals = {'updates': 0, 'reruns': 0, 'late_inputs': 0, 'rejected_inputs': 0,
                       'off_grid': 0}
        self.restart_ns: int | None = None  # the stamp the last re-run started from
        self._gated: set[tuple[int, str]] = set()

    # -- events --------------------------------------------------------------------------
    @property
    def newest_ns(self) -> int | None:
        """The newest measurement stamp used, or None before the first."""
        stamps = self._history.stamps
        return stamps[-1] if stamps else self._base.stamp_ns

    def add_measurement(self, sensor: str, stamp_ns: int, values: Any,
                        now_ns: int | None = None, R: Any = None) -> None:
        """
        Take one sensor's measurement stamped ``stamp_ns`` (arriving at ``now_ns``).

        ``R``: its noise covariance from the message (q x q, or a variance for q = 1)
        instead of the sensor's; one that is not finite and positive definite is rejected.

        """
        counts = self.counts[sensor]
        y = np.asarray(values, dtype=float).reshape(-1)
        q = len(self.sensors[sensor].outputs)
        noise = None if R is None else np.asarray(R, dtype=float).reshape(-1)
        if y.shape != (q,) or not (np.abs(y) <= self._limit).all() or \
                (noise is not None and not _positive_definite(noise, q)):
            counts.rejected += 1
            return
        counts.last_arrival_ns = stamp_ns if now_ns is None else now_ns
        counts.silent = False
        if not self._on_grid(stamp_ns):
            counts.rejected += 1
            self.totals['off_grid'] += 1
            return
        if self._too_old(stamp_ns):
            counts.late += 1
            self.sink.notice(f'{sensor} late', f'sensor {sensor}: dropped a measurement '
                                               f'stamped {stamp_ns} ns, older than the '
                                               f'history_length before the newest one used '
                                               f'(late: {counts.late})')
            return
        history = self._history
        group = history.groups.get(stamp_ns)
        if group is not None and sensor in group:
            counts.duplicates += 1
            return
        newest = self.newest_ns
        if noise is not None:
            history.noise[(stamp_ns, sensor)] = noise.reshape(q, q)
        if group is None:
            history.groups[stamp_ns] = {sensor: y - self._y0_rows[sensor]}
            bisect.insort(history.stamps, stamp_ns)
        else:
            group[sensor] = y - self._y0_rows[sensor]
        try:
            self._run_from(stamp_ns, rerun=newest is not None and stamp_ns <= newest)
        except BaseException:  # the session stays as it was before this measurement
            self._forget(stamp_ns, sensor)
            raise
        counts.samples += 1
        if counts.first_stamp_ns is None or stamp_ns < counts.first_stamp_ns:
            counts.first_stamp_ns = stamp_ns
        if counts.last_stamp_ns is None or stamp_ns > counts.last_stamp_ns:
            counts.last_stamp_ns = stamp_ns
        self._prune()

    def _forget(self, stamp_ns: int, sensor: str) -> None:
        """Take back a measurement whose update failed."""
        history = self._history
        history.noise.pop((stamp_ns, sensor), None)
        group = history.groups[stamp_ns]
        del group[sensor]
        if not group:
            del history.groups[stamp_ns]
            del history.stamps[bisect.bisect_left(history.stamps, stamp_ns)]

    def add_input(self, stamp_ns: int, values: Any) -> None:
        """Take an input stamped ``stamp_ns``; it holds from its stamp until the next one."""
        u = np.asarray(values, dtype=float).reshape(-1)
        if u.shape != (self.model.m,) or not (np.abs(u) <= self._limit).all():
            self.totals['rejected_inputs'] += 1
            return
        if self._too_old(stamp_ns):
            self.totals['late_inputs'] += 1
            return
        history = self._history
        at = bisect.bisect_right(history.input_stamps, stamp_ns)
        u = u - self._u0
        # the prediction does not split at an input equal to the one held (_predict): such
        # an input changes no estimate, and needs no re-run
        held = history.inputs[at - 1] if at else np.zeros(self.model.m)  # zero before any
        unchanged = np.array_equal(held, u)
        if at and history.input_stamps[at - 1] == stamp_ns:
            before = history.inputs[at - 1]
            history.inputs[at - 1] = u  # a re-sent input replaces the one before
        else:
            before = None
            history.input_stamps.insert(at, stamp_ns)
            history.inputs.insert(at, u)
        newest = self.newest_ns
        if not unchanged and newest is not None and \
                (stamp_ns < newest or (stamp_ns == newest and self._feedthrough)):
            # the input changes the predictions after its stamp (and y at it with D)
            first = stamp_ns if self._feedthrough else stamp_ns + 1
            try:
                self._run_from(first, rerun=True)
            except BaseException:  # the session stays as it was before this input
                if before is None:
                    del history.input_stamps[at]
                    del history.inputs[at]
                else:
                    history.inputs[at - 1] = before
                raise

    def check_timeouts(self, now_ns: int) -> list[str]:
        """Count the sensors silent longer than their timeout; return those newly silent."""
        silent = []
        for name, sensor in self.sensors.items():
            counts = self.counts[name]
            last = counts.last_arrival_ns
            if sensor.timeout <= 0.0 or last is None or counts.silent:
                continue
            if now_ns - last > sensor.timeout * 1e9:
                counts.silent = True
                counts.timeouts += 1
                silent.append(name)
        return silent

    def predict_to(self, now_ns: int) -> tuple[int, Array, Array]:
        """
        Return the estimate predicted to ``now_ns`` (inputs held) and its covariance.

        Before the first measurement, the prior; at or before the newest stamp used, the
        estimate there (the filter does not smooth back). Returns (stamp_ns, x, P).

        """
        latest = self._latest()
        if latest.prior or latest.stamp_ns is None:  # no measurement yet: the prior
            return now_ns, latest.x.copy(), latest.P.copy()
        if now_ns <= latest.stamp_ns:
            return latest.stamp_ns, latest.x.copy(), latest.P.copy()
        x, P = self._predict(latest.x, latest.P, latest.stamp_ns, now_ns)
        return now_ns, x, P

    def diagnostics(self) -> dict[str, dict[str, object]]:
        """Per sensor its counters, and under '' the session's."""
        values: dict[str, dict[str, object]] = {}
        for name, counts in self.counts.items():
            kept = [nis for (_, sensor), nis in self._history.nis.items() if sensor == name]
            values[name] = replace(counts, nis_sum=counts.nis_sum + sum(kept),
                                   nis_count=counts.nis_count + len(kept)).values()
        values[''] = {**self.totals, 'restart_ns': self.restart_ns,
                      'history_stamps': len(self._history.stamps) - self._beyond()}
        return values

    # -- filter --------------------------------------------------------------------------
    def _latest(self) -> _Posterior:
        stamps = self._history.stamps
        posteriors = self._history.posteriors
        for stamp in reversed(stamps):
            if stamp in posteriors:
                return posteriors[stamp]
        return self._base

    def _run_from(self, first_ns: int, rerun: bool) -> None:
        """
        Process every kept stamp at or after ``first_ns`` from the estimate before it.

        All is computed first and then kept: an update that raises leaves the session as it
        was (its history, estimates and counters), and the sink gets nothing of it.

        """
        history = self._history
        at = bisect.bisect_left(history.stamps, first_ns)
        reruns = self.totals['reruns'] + int(rerun)
        restart_ns = first_ns if rerun else None
        state = self._base if at == 0 else history.posteriors[history.stamps[at - 1]]
        run = _Run(reruns, restart_ns)
        for stamp in history.stamps[at:]:
            state = self._update(state, stamp, run)
            run.states.append(state)
        if rerun:
            self.totals['reruns'] = reruns
            self.restart_ns = first_ns
        for state in run.states:
            history.posteriors[int(state.stamp_ns or 0)] = state
        for key, nis in run.nis.items():
            if nis is None:
                history.nis.pop(key, None)
            else:
                history.nis[key] = nis
        if run.gated:
            for key in run.gated - self._gated:
                self.counts[key[1]].gated += 1
            self._gated |= run.gated
        self.totals['updates'] += len(run.steps)
        for step in run.steps:
            self.sink.fused(step)

    def _update(self, before: _Posterior, stamp: int, run: _Run) -> _Posterior:
        if before.prior or before.stamp_ns is None:
            x, P = before.x, before.P
        else:
            x, P = self._predict(before.x, before.P, before.stamp_ns, stamp)
        group = self._history.groups[stamp]
        u = self._input_at(stamp)
        used_names = []
        gate: tuple[Array, Array, float] | None = None
        for name in self.sensors:
            if name in group:
                passed, gate = self._gate(stamp, name, group[name], x, P, u, run)
                if passed:
                    used_names.append(name)
        used = tuple(used_names)
        stack = self._stacked(used)
        R = stack[3]
        if self._history.noise:  # some message brought its own R
            R = _block_diagonal([self._noise(stamp, name) for name in used])
        if len(used) == 1 and len(group) == 1 and gate is not None:
            # one sensor: the gate's predicted output, S and NIS are the update's
            y_hat, S, nis = gate
            x_post, P_post, e, S = self._math.correct(x, P, u, used, stack, group[used[0]], R,
                                                      prior=(y_hat, S))
        elif used:
            y = np.concatenate([group[name] for name in used])
            x_post, P_post, e, S = self._math.correct(x, P, u, used, stack, y, R)
            nis = _nis(e, S) if self._math.covariance else float('nan')
        else:
            x_post, P_post, e, S, nis = x, P, np.zeros(0), np.zeros((0, 0)), 0.0
        run.steps.append(FusedStep(stamp, used, x_post, P_post, e, S, nis, run.reruns,
                                   run.restart_ns))
        return _Posterior(stamp, x_post, P_post)

    def _gate(self, stamp: int, name: str, y: Array, x: Array, P: Array, u: Array,
              run: _Run) -> tuple[bool, tuple[Array, Array, float] | None]:
        """
        Whether this sensor's measurement passes its NIS gate, and its (y_hat, S, NIS).

        The NIS and a gating go to ``run`` (kept, and counted once, when the run is).

        """
        if not self._math.covariance:  # the observer: no S, no NIS, no gate
            return True, None
        y_hat, S = self._math.predicted(x, P, u, self._stacked((name,)),
                                        self._noise(stamp, name))
        nis = _nis(y - y_hat, S)
        if nis > self.counts[name].gate_nis:
            run.gated.add((stamp, name))
            run.nis[(stamp, name)] = None
            return False, None
        run.nis[(stamp, name)] = nis  # a re-run replaces it: the in-order value
        return True, (y_hat, S, nis)

    def _stacked(self, used: tuple[str, ...]) -> Stack:
        """Return the rows, C, D and R of a set of sensors together (cached by the set)."""
        stacked = self._stacks.get(used)
        if stacked is None:
            rows = [row for name in used for row in self.sensors[name].outputs]
            model = self.model
            R = _block_diagonal([self.sensors[name].R for name in used])
            stacked = (rows, model.C[rows], model.D[rows], R) \
                if isinstance(model, LinearModel) else (rows, None, None, R)
            self._stacks[used] = stacked
        return stacked

    def _noise(self, stamp: int, name: str) -> Array:
        """Return the R of one measurement: from its message, else the sensor's."""
        noise = self._history.noise.get((stamp, name))
        return self.sensors[name].R if noise is None else noise

    def _predict(self, x: Array, P: Array, start_ns: int, end_ns: int) -> tuple[Array, Array]:
        """
        Predict from ``start_ns`` to ``end_ns``, each input held from its stamp.

        An input equal to the one held does not split the interval: whether it is in the
        history or not, the prediction is the same, bit for bit.

        """
        stamps, inputs = self._history.input_stamps, self._history.inputs
        at = bisect.bisect_right(stamps, start_ns)
        u = inputs[at - 1] if at else np.zeros(self.model.m)
        t = start_ns
        while at < len(stamps) and stamps[at] < end_ns:
            if not np.array_equal(inputs[at], u):
                x, P = self._math.predict(x, P, u, stamps[at] - t)
                t, u = stamps[at], inputs[at]
            at += 1
        if end_ns > t:
            x, P = self._math.predict(x, P, u, end_ns - t)
        return x, P

    def _input_at(self, stamp: int) -> Array:
        history = self._history
        at = bisect.bisect_right(history.input_stamps, stamp)
        return history.inputs[at - 1] if at else np.zeros(self.model.m)

    # -- history -------------------------------------------------------------------------
    def _beyond(self) -> int:
        """How many of the oldest stamps kept lie beyond the history (forgotten in batches)."""
        stamps = self._history.stamps
        if not stamps:
            return 0
        return max(bisect.bisect_left(stamps, stamps[-1] - self._history_ns),
                   len(stamps) - MAX_HISTORY)

    def _start_ns(self) -> int | None:
        """Return the stamp the history starts after (None: it holds every stamp so far)."""
        beyond = self._beyond()
        if beyond:
            return self._history.stamps[beyond - 1]
        return None if self._base.prior else self._base.stamp_ns

    def _too_old(self, stamp_ns: int) -> bool:
        newest = self.newest_ns
        if newest is None or stamp_ns > newest:  # the history starts at or before newest
            return False
        start = self._start_ns()
        if start is not None and stamp_ns <= start:
            return True
        return stamp_ns < newest - self._history_ns

    def _on_grid(self, stamp_ns: int) -> bool:
        if self._real_intervals or self.newest_ns is None:
            return True
        offset = (stamp_ns - self.newest_ns) % self._dt_ns
        return min(offset, self._dt_ns - offset) <= max(1000, self._dt_ns // 1000)

    def _prune(self) -> None:
        """
        Forget what lies more than history_length (or MAX_HISTORY stamps) back.

        In batches of PRUNE_BATCH stamps: until then the stamps beyond are kept but never
        used (:meth:`_start_ns` starts the history after them, as if they were gone), so
        the results are those of forgetting each at once.

        """
        history = self._history
        keep = self._beyond()
        if keep < PRUNE_BATCH:
            return
        self._base = history.posteriors[history.stamps[keep - 1]]
        for stamp in history.stamps[:keep]:
            for name in history.groups.pop(stamp):
                if history.noise:
                    history.noise.pop((stamp, name), None)
                nis = history.nis.pop((stamp, name), None)
                if nis is not None:  # final now: into the sensor's NIS sum
                    self.counts[name].nis_sum += nis
                    self.counts[name].nis_count += 1
            history.posteriors.pop(stamp, None)
        del history.stamps[:keep]
        if self._gated:
            self._gated = {item for item in self._gated
                           if item[0] > int(self._base.stamp_ns or 0)}
        held = bisect.bisect_right(history.input_stamps, int(self._base.stamp_ns or 0)) - 1
        if held > 0:  # the input held at the base stays; older ones are not needed
            del history.input_stamps[:held]
            del history.inputs[:held]


def _checked_sensor(sensor: Sensor, outputs: int) -> Sensor:
    rows = tuple(int(row) for row in sensor.outputs)
    if not rows or len(set(rows)) != len(rows) or min(rows) < 0 or max(rows) >= outputs:
        raise ConfigError(f'sensors.{sensor.name}.outputs must name distinct model outputs '
                          f'(0 to {outputs - 1}); got {list(sensor.outputs)}')
    R = np.asarray(sensor.R, dtype=float)
    if R.ndim < 2:
        R = np.diag(np.broadcast_to(R.reshape(-1), (len(rows),)).astype(float))
    if R.shape != (len(rows), len(rows)) or not np.all(np.isfinite(R)) or \
            not np.allclose(R, R.T) or np.linalg.eigvalsh(R).min() <= 0.0:
        raise ConfigError(f'sensors.{sensor.name}.R must be a positive definite '
                          f'{len(rows)}x{len(rows)} matrix (or {len(rows)} variances); '
                          f'got {R.tolist()}')
    return replace(sensor, outputs=rows, R=R)


def _positive_definite(values: Array, q: int) -> bool:
    if values.size != q * q or not np.all(np.isfinite(values)):
        return False
    matrix = values.reshape(q, q)
    return bool(np.allclose(matrix, matrix.T) and np.linalg.eigvalsh(matrix).min() > 0.0)


def _nis(e: Array, S: Array) -> float:
    """e^T S^-1 e (one output: e (e / S), the arithmetic of solve_small, without its call)."""
    if S.shape == (1, 1):
        return float(e[0] * (e[0] / S[0, 0]))
    return float(e @ solve_small(S, e))


@dataclass(frozen=True)
class FusedRun:
    """
    The final estimate of every stamp of :func:`run_fused`, in stamp order.

    Attributes
    ----------
    stamp_ns : (N,) int ndarray
    x_post : (N, n) ndarray
    P_post : (N, n, n) ndarray
        (N, 0, 0) for the observer, which has no covariance.
    sensors : list of tuple of str
        The sensors used at each stamp.
    diagnostics : dict
        :meth:`FusionSession.diagnostics` at the end.

    """

    stamp_ns: NDArray[np.int64]
    x_post: Array
    P_post: Array
    sensors: list[tuple[str, ...]]
    diagnostics: dict[str, dict[str, object]]


class FusedSteps:
    """A sink that keeps the latest estimate of every stamp (a re-run replaces it)."""

    def __init__(self) -> None:
        self.latest: dict[int, FusedStep] = {}
        self.published: list[FusedStep] = []

    def fused(self, step: FusedStep) -> None:
        self.latest[step.stamp_ns] = step
        self.published.append(step)

    def notice(self, kind: str, text: str) -> None:
        """Say nothing offline: the counts tell."""

    def run(self, diagnostics: dict[str, dict[str, object]]) -> FusedRun:
        stamps = sorted(self.latest)
        steps = [self.latest[stamp] for stamp in stamps]
        n = steps[0].x_post.shape[0] if steps else 0
        size = steps[0].P_post.shape[0] if steps else n  # 0: the observer has no P
        return FusedRun(np.array(stamps, dtype=np.int64),
                        np.array([s.x_post for s in steps]).reshape(len(steps), n),
                        np.array([s.P_post for s in steps]).reshape(len(steps), size, size),
                        [s.sensors for s in steps], diagnostics)


def run_fused(model: LinearModel, Q: Any, sensors: Sequence[Sensor],
              streams: Mapping[str, tuple[Sequence[int], Any]],
              inputs: tuple[Sequence[int], Any] | None = None, **options: Any) -> FusedRun:
    """
    Run a :class:`FusionSession` over recorded streams, events in stamp order.

    Parameters
    ----------
    model, Q, sensors
        As :class:`FusionSession`.
    streams : mapping of sensor name to (stamps_ns, values)
        Each sensor's stamps [ns] and its values, (N, q).
    inputs : (stamps_ns, values), optional
        Input stamps and values (N, m); none: u = 0.
    **options
        ``continuous``, ``history_length``, ``x0``, ``P0``, ``mode``, ``gate_false_alarm``,
        ``u0``, ``y0`` of :class:`FusionSession`.

    Returns
    -------
    FusedRun
        The estimate of every stamp (what a node publishes last for it).

    """
    unknown = set(streams) - {sensor.name for sensor in sensors}
    if unknown:
        raise ConfigError(f'streams name sensors that are not configured: '
                          f'{", ".join(sorted(unknown))}; add them to sensors')
    sink = FusedSteps()
    session = FusionSession(model, Q, sensors, sink, **options)
    events: list[tuple[int, int, str, Any]] = []
    if inputs is not None:
        stamps, values = inputs
        us = np.asarray(values, dtype=float).reshape(len(stamps), model.m)
        events += [(int(t), 0, '', us[k]) for k, t in enumerate(stamps)]
    order = {sensor.name: k for k, sensor in enumerate(sensors)}
    for name, (stamps, values) in streams.items():
        ys = np.asarray(values, dtype=float).reshape(len(stamps), -1)
        events += [(int(t), 1 + order[name], name, ys[k]) for k, t in enumerate(stamps)]
    for stamp, kind, name, value in sorted(events, key=lambda event: event[:2]):
        if kind == 0:
            session.add_input(stamp, value)
        else:
            session.add_measurement(name, stamp, value)
    return sink.run(session.diagnostics())


def check_sensor_names(names: Sequence[Any]) -> list[str]:
    """Return the names of ``sensors``: distinct tokens of a parameter name (else ConfigError)."""
    names = [str(name) for name in names]
    if len(set(names)) != len(names) or not all(_NAME.fullmatch(name) for name in names):
        raise ConfigError(f'sensors must be distinct names of letters, digits and _ (starting '
                          f'with a letter); got {names}')
    return names


def sensors_from_params(params: Mapping[str, Any], model: LinearModel | NonlinearModel,
                        R: Any) -> list[Sensor]:
    """
    Read ``sensors`` and each ``sensors.NAME.outputs``, ``.R`` and ``.timeout``.

    ``outputs`` names model outputs (default all); ``R`` is q*q row-major or q variances
    (default the rows and columns of the full ``R`` of those outputs).

    """
    names = check_sensor_names(params.get('sensors') or ())
    full_R = np.asarray(R, dtype=float).reshape(model.p, model.p)
    sensors = []
    for name in names:
        given = params.get(f'sensors.{name}.outputs') or model.output_names
        unknown = [out for out in given if out not in model.output_names]
        if unknown:
            raise ConfigError(f'sensors.{name}.outputs: {unknown[0]!r} is no model output; '
                              f'the outputs are {", ".join(model.output_names)}')
        rows = tuple(model.output_names.index(out) for out in given)
        use_variance = _message_variance(params, name, len(rows))
        values = params.get(f'sensors.{name}.R')
        if values is None or len(values) == 0:
            sensor_R = full_R[np.ix_(rows, rows)]
        elif len(values) == len(rows):
            sensor_R = np.diag(np.asarray(values, dtype=float))
        elif len(values) == len(rows) ** 2:
            sensor_R = np.asarray(values, dtype=float).reshape(len(rows), len(rows))
        else:
            raise ConfigError(f'sensors.{name}.R must hold {len(rows)} variances or '
                              f'{len(rows) ** 2} numbers ({len(rows)}x{len(rows)} row-major); '
                              f'got {len(values)}')
        timeout = float(params.get(f'sensors.{name}.timeout') or 0.0)
        sensors.append(Sensor(name, rows, sensor_R, timeout, use_variance))
    return sensors


def _message_variance(params: Mapping[str, Any], name: str, outputs: int) -> bool:
    """Check ``sensors.NAME.type`` and ``.use_message_variance``; return the latter."""
    kind = str(params.get(f'sensors.{name}.type') or 'joint_state')
    if kind not in SENSOR_TYPES:
        raise ConfigError(f'sensors.{name}.type must be one of {", ".join(SENSOR_TYPES)}; '
                          f'got {kind!r}')
    if kind != 'joint_state' and outputs != 1:
        raise ConfigError(f'sensors.{name}.outputs must name one output for type {kind} (its '
                          f'message carries one value); got {outputs}')
    return bool(params.get(f'sensors.{name}.use_message_variance'))


def session_from_params(params: Mapping[str, Any], sink: FusionSink, *,
                        observer: bool = False) -> FusionSession:
    """
    Build the fusion session of a kalman (or observer) node with ``sensors``.

    Parameters
    ----------
    params : mapping
        The node's flat parameters: ``mode`` time_varying | steady_state | ekf | ukf (ekf
        and ukf on any model, :func:`sysid.io.nonlinear.plant_model_from_params`; a linear
        one with a continuous model is predicted over real intervals in every mode).
    sink : FusionSink
        Gets every estimate.
    observer : bool
        The observer node: a Luenberger gain per sensor set with the node's pole design
        (``design``, ``Tr``, ``poles_*``); no noise covariances, no gate.

    """
    from sysid.checks import as_matrix, as_number
    from sysid.io.config import (  # sysid.io.config builds on the estimators
        continuous_model_from_params,
        initial_state,
        model_from_params,
        noise_from_params,
        operating_point,
        poles_from_params,
    )
    mode = 'observer' if observer else str(params.get('mode') or 'time_varying')
    if not observer and mode not in FUSION_MODES[:4]:
        raise ConfigError(f'mode must be one of {", ".join(FUSION_MODES[:4])} with sensors; '
                          f'got {mode!r}')
    from sysid.io.nonlinear import is_nonlinear, plant_model_from_params
    if mode in ('ekf', 'ukf'):
        model: LinearModel | NonlinearModel = plant_model_from_params(params)
    elif is_nonlinear(params):
        raise ConfigError(f'{"the observer" if observer else "mode " + mode} needs a linear '
                          f'model; use the kalman node with mode ekf or ukf for model.type '
                          f'{params.get("model.type")}')
    else:
        model = model_from_params(params)
    linear = isinstance(model, LinearModel)
    # every mode of a linear model predicts over real intervals when it has a continuous one
    continuous = continuous_model_from_params({**params, 'mode': 'time_varying'}) \
        if linear else None
    if observer:
        given = [name for name in check_sensor_names(params.get('sensors') or ())
                 if len(params.get(f'sensors.{name}.R') or ()) > 0]
        if given:
            raise ConfigError(f'sensors.{given[0]}.R: the observer weighs no noise (its gains '
                              'come from its poles); remove it, or use the kalman node')
        Q, R = np.zeros((model.G.shape[1],) * 2), np.eye(model.p)  # the observer uses neither
        P0 = None
    else:
        noise = noise_from_params(params, model, require_r_definite=True)  # type: ignore[arg-type]
        Q, R = noise.Q, noise.R
        P0 = None if params.get('P0') is None or len(params['P0']) == 0 else \
            as_matrix('P0', params['P0'], rows=model.n, cols=model.n)
    u0, y0 = operating_point(params, model)
    history = params.get('history_length')
    gate = None if observer else params.get('gating.false_alarm', DEFAULT_GATE_FALSE_ALARM)
    ukf = None
    if mode == 'ukf':
        from sysid.estimators.ukf import UKF_DEFAULTS
        alpha, beta, kappa = (
            as_number(f'ukf.{key}', default if params.get(f'ukf.{key}') is None
                      else params[f'ukf.{key}'])
            for key, default in zip(('alpha', 'beta', 'kappa'), UKF_DEFAULTS))
        ukf = (alpha, beta, kappa)
    return FusionSession(
        model, Q, sensors_from_params(params, model, R), sink, continuous=continuous,
        history_length=1.0 if history is None else float(history),
        x0=initial_state(params, model), P0=P0, mode=mode,  # type: ignore[arg-type]
        gate_false_alarm=0.0 if gate is None else float(gate), u0=u0, y0=y0,
        poles=poles_from_params(params, model.plant_order, model.dt or 0.0)
        if observer else None, ukf=ukf)
