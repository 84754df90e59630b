"""
From decoded messages to the JSON channels of the live view.

Every JointState topic of the plant and of the estimators becomes one channel under the
same (resolved) topic name, schema ``estimation_nodes.NamedValues``: the header stamp, the
values by name (``/kalman/estimate.values.x``, so the app offers each signal by name) and the
same values as a ``series`` list of ``{label, value}``, labelled for a legend ("true x",
"measured y", "kalman x"), which a Plot panel draws as one line per entry whatever the
states are called (the shipped layout plots those). Derived channels:

- ``<estimate topic>_band`` per estimator with a covariance: the estimate and
  estimate +- 2 sigma, sigma = sqrt(P[i,i]) of the covariance with the same stamp;
- ``<estimator>/nis``: the NIS the estimator reports on /diagnostics (last, window mean)
  with its gate ``gate_nis`` (the bound the gate applies to the NIS, e' S^-1 e, of each
  measurement) and the 95 % interval of the mean;
- ``/diagnostics``: every status as a row (name, level, message, key/values), for a Table.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from sysid.timebase import to_stamp

__all__ = ['BAND_SIGMAS', 'ChannelSpec', 'DiagnosticStatusValues', 'EstimatorTopics',
           'LiveView', 'PlantTopics']

Array = NDArray[np.float64]
Message = dict[str, Any]
#: The band drawn around each estimate: +- this many standard deviations.
BAND_SIGMAS = 2.0
_LEVELS = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
_STAMP_SCHEMA = {'type': 'object', 'title': 'time',
                 'properties': {'sec': {'type': 'integer'}, 'nsec': {'type': 'integer'}}}
_NUMBER_SCHEMA = {'type': ['number', 'null']}
_SERIES_SCHEMA = {'type': 'array', 'description': 'the values labelled for a legend',
                  'items': {'type': 'object', 'properties': {'label': {'type': 'string'},
                                                             'value': _NUMBER_SCHEMA}}}


@dataclass(frozen=True)
class ChannelSpec:
    """One channel: topic, schema name and JSON schema (what the server advertises)."""

    topic: str
    schema_name: str
    schema: dict[str, Any]


@dataclass(frozen=True)
class PlantTopics:
    """The resolved plant topics; an empty name is not served."""

    input: str = '/plant/input'
    measurement: str = '/plant/measurement'
    state: str = '/plant/state'


@dataclass(frozen=True)
class EstimatorTopics:
    """An estimator's label (its node name), its resolved node name and output topics."""

    label: str
    node: str
    estimate: str
    prediction: str
    covariance: str
    innovation: str

    @classmethod
    def under(cls, node: str) -> EstimatorTopics:
        """Return the default output names of node ``node`` (resolved, e.g. ``/ns/kalman``)."""
        return cls(node.rsplit('/', 1)[-1], node, f'{node}/estimate', f'{node}/prediction',
                   f'{node}/covariance', f'{node}/innovation')

    @property
    def band(self) -> str:
        """The topic of the estimate with its +- 2 sigma band."""
        return f'{self.estimate}_band'

    @property
    def nis(self) -> str:
        """The topic of the NIS and its gate."""
        return f'{self.node}/nis'


@dataclass(frozen=True)
class DiagnosticStatusValues:
    """One diagnostic_msgs/DiagnosticStatus, decoded."""

    name: str
    level: int
    message: str
    values: dict[str, str]


@dataclass
class _Pending:
    """The latest estimate and covariance of one estimator, until their stamps meet."""

    estimate: tuple[int, tuple[str, ...], Array] | None = None
    covariance: tuple[int, Array] | None = None


def _named_values_schema(names: Sequence[str], what: str) -> dict[str, Any]:
    return {'type': 'object', 'title': what,
            'properties': {
                'timestamp': _STAMP_SCHEMA,
                'values': {'type': 'object', 'description': what,
                           'properties': {n: _NUMBER_SCHEMA for n in names}},
                'series': _SERIES_SCHEMA}}


def _stamp(ns: int) -> dict[str, int]:
    sec, nsec = to_stamp(ns)
    return {'sec': sec, 'nsec': nsec}


def _named_values(stamp_ns: int, names: Sequence[str], values: Sequence[float] | Array,
                  labels: Sequence[str]) -> Message:
    # JSON has no NaN or inf: a non-finite value (a plant's diverged state) is null.
    numbers = [float(v) if math.isfinite(v) else None for v in values]
    return {'timestamp': _stamp(stamp_ns), 'values': dict(zip(names, numbers)),
            'series': [{'label': lb, 'value': v} for lb, v in zip(labels, numbers)]}


@dataclass
class LiveView:
    """
    The channels and messages of the live view of one plant and its estimators.

    :meth:`joint_state` and :meth:`diagnostics` take one decoded message and return the
    ``(channel, message)`` pairs to log: a channel is given with every message, and its
    names are those of the first message of its topic (a later message with other names is
    served under them all the same: the schema lists names, it does not restrict them).

    """

    plant: PlantTopics
    estimators: Sequence[EstimatorTopics]
    channels: dict[str, ChannelSpec] = field(default_factory=dict)
    _pending: dict[str, _Pending] = field(default_factory=dict)

    def topics(self) -> list[str]:
        """Every JointState topic to subscribe to (the plant's, then each estimator's)."""
        names = [self.plant.input, self.plant.measurement, self.plant.state]
        for est in self.estimators:
            names += [est.estimate, est.prediction, est.covariance, est.innovation]
        return [n for n in dict.fromkeys(names) if n]

    def served_topics(self) -> list[str]:
        """Every topic the view can serve (the layout may name only these)."""
        derived = [t for est in self.estimators for t in (est.band, est.nis)]
        return self.topics() + derived + ['/diagnostics']

    def joint_state(self, topic: str, stamp_ns: int, names: Sequence[str],
                    values: Array) -> list[tuple[ChannelSpec, Message]]:
        """Return the messages for one JointState received on ``topic``."""
        labels = self._labels(topic, names)
        if labels is None:
            return []
        what = f'{topic}: {", ".join(names[:8])}'
        out = [(self._channel(topic, 'estimation_nodes.NamedValues',
                              lambda: _named_values_schema(names, what)),
                _named_values(stamp_ns, names, values, labels))]
        band = self._band(topic, stamp_ns, tuple(names), np.asarray(values, dtype=float))
        return out + band

    def _labels(self, topic: str, names: Sequence[str]) -> list[str] | None:
        """Legend labels of a topic's values; None for a topic the view does not serve."""
        plant = {self.plant.input: 'input', self.plant.measurement: 'measured',
                 self.plant.state: 'true'}
        if topic in plant:
            return [f'{plant[topic]} {n}' for n in names]
        for est in self.estimators:
            suffix = {est.estimate: '', est.prediction: '(k+1|k)', est.covariance: '',
                      est.innovation: ''}.get(topic)
            if suffix is not None:
                prefix = f'{est.label} e ' if topic == est.innovation else f'{est.label} '
                return [f'{prefix}{n}{suffix}' for n in names]
        return None

    def _channel(self, topic: str, schema_name: str, schema: Any) -> ChannelSpec:
        spec = self.channels.get(topic)
        if spec is None:
            spec = self.channels[topic] = ChannelSpec(topic, schema_name, schema())
        return spec

    def _band(self, topic: str, stamp_ns: int, names: tuple[str, ...],
              values: Array) -> list[tuple[ChannelSpec, Message]]:
        """Pair an estimate with the covariance of its stamp; the band once both are in."""
        for est in self.estimators:
            pending = self._pending.setdefault(est.label, _Pending())
            if topic == est.estimate:
                pending.estimate = (stamp_ns, names, values)
            elif topic == est.covariance:
                pending.covariance = (stamp_ns, values)
            else:
                continue
            return self._band_message(est, pending)
        return []

    def _band_message(self, est: EstimatorTopics,
                      pending: _Pending) -> list[tuple[ChannelSpec, Message]]:
        if pending.estimate is None or pending.covariance is None or \
                pending.estimate[0] != pending.covariance[0]:
            return []
        (stamp_ns, names, x), (_, p) = pending.estimate, pending.covariance
        pending.estimate = pending.covariance = None
        n = x.size
        if p.size != n * n:
            return []  # a covariance of another size than the estimate: nothing to draw
        sigma = np.sqrt(np.maximum(np.diag(p.reshape(n, n)), 0.0))
        keys, labels, numbers = [], [], []
        for name, value, s in zip(names, x.tolist(), sigma.tolist()):
            for key, label, number in (
                    (name, f'{est.label} {name}', value),
                    (f'{name}_minus_2sigma', f'{est.label} {name} -2σ', value - BAND_SIGMAS * s),
                    (f'{name}_plus_2sigma', f'{est.label} {name} +2σ', value + BAND_SIGMAS * s)):
                keys.append(key)
                labels.append(label)
                numbers.append(number)
        spec = self._channel(est.band, 'estimation_nodes.EstimateBand',
                             lambda: _named_values_schema(keys, f'{est.estimate} +- 2 sigma'))
        return [(spec, _named_values(stamp_ns, keys, numbers, labels))]

    def diagnostics(self, stamp_ns: int,
                    statuses: Sequence[DiagnosticStatusValues]) -> list[tuple[ChannelSpec,
                                                                             Message]]:
        """Return the messages for one DiagnosticArray: the table, and each estimator's NIS."""
        table = self._channel('/diagnostics', 'estimation_nodes.DiagnosticsTable',
                              _diagnostics_schema)
        rows = [{'name': s.name, 'level': _LEVELS.get(s.level, str(s.level)),
                 'message': s.message, 'values': dict(s.values)} for s in statuses]
        out = [(table, {'timestamp': _stamp(stamp_ns), 'status': rows})]
        for est in self.estimators:
            for status in statuses:
                if status.name == est.node:
                    out += self._nis(est, stamp_ns, status.values)
        return out

    def _nis(self, est: EstimatorTopics, stamp_ns: int,
             values: dict[str, str]) -> list[tuple[ChannelSpec, Message]]:
        low, high = _interval(values.get('nis_mean_95_interval', ''))
        numbers = {'nis_last': _number(values.get('nis_last')),
                   'nis_mean': _number(values.get('nis_mean')),
                   'gate_nis': _number(values.get('gate_nis')),
                   'nis_mean_95_low': low, 'nis_mean_95_high': high}
        known = {k: v for k, v in numbers.items() if v is not None}
        if not known:
            return []
        spec = self._channel(est.nis, 'estimation_nodes.Nis',
                             lambda: _named_values_schema(list(numbers), f'{est.node} NIS'))
        labels = [f'{est.label} {k.replace("_", " ")}' for k in known]
        return [(spec, _named_values(stamp_ns, list(known), list(known.values()), labels))]


def _number(text: str | None) -> float | None:
    """Return a diagnostics value as a finite number, or None ('none', missing, not a number)."""
    try:
        value = float(text) if text is not None else math.nan
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def _interval(text: str) -> tuple[float | None, float | None]:
    """Parse '[low, high]' as diagnostics write it."""
    parts = text.strip().strip('[]').split(',')
    if len(parts) != 2:
        return None, None
    return _number(parts[0]), _number(parts[1])


def _diagnostics_schema() -> dict[str, Any]:
    row = {'type': 'object', 'properties': {
        'name': {'type': 'string'}, 'level': {'type': 'string'},
        'message': {'type': 'string'},
        'values': {'type': 'object', 'additionalProperties': {'type': 'string'}}}}
    return {'type': 'object', 'title': 'diagnostics',
            'properties': {'timestamp': _STAMP_SCHEMA,
                           'status': {'type': 'array', 'items': row}}}
