"""
The fused estimate of a bag, offline: :func:`fuse_bag` (what ``sysid fuse`` prints).

A kalman node with ``sensors`` (:mod:`sysid.estimators.fusion`) reads each sensor from
``sensors.NAME.topic`` and the input from ``input_topic``. :func:`fuse_bag` reads those
topics of a recorded bag (:func:`sysid.bag.streams.read_stamped_streams`, integer stamps)
and runs the same session on them, so that it gives the node's estimates of the run:

- the node's defaults apply where the params leave a parameter out (``history_length``
  1 s, ``gating.false_alarm`` 1e-6, ``input_topic`` plant/input, ``sensors.NAME.topic``
  plant/NAME; no ``sensors``: one sensor ``measurement`` on plant/measurement);
- events go in stamp order (``order='stamp'``: the in-order result, which the node's
  re-runs give within ``history_length``), or in the order the recorder received them
  (``order='arrival'``: a measurement later than the history is dropped, as the node
  dropped it if it arrived as late there);
- messages the node refuses are counted rejected here too.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from sysid.bag.streams import read_stamped_streams, StampedStream, StreamRequest
from sysid.errors import ConfigError
from sysid.estimators.evaluation import align_by_stamp, rmse
from sysid.estimators.fusion import FusedRun, FusedSteps, session_from_params
from sysid.estimators.guard import DEFAULT_GATE_FALSE_ALARM
from sysid.models.nonlinear import NonlinearModel
from sysid.models.statespace import LinearModel

__all__ = ['FUSE_ORDERS', 'FusedBag', 'NODE_DEFAULTS', 'fuse_bag', 'fusion_node_params',
           'measured_states', 'predicted_at']

Array = NDArray[np.float64]

FUSE_ORDERS = ('stamp', 'arrival')
#: What a kalman node with sensors takes when its params leave these out (the node's
#: parameter table, estimation_nodes.params.KALMAN and SENSORS, has the same values).
NODE_DEFAULTS: Mapping[str, Any] = {'history_length': 1.0,
                                    'gating.false_alarm': DEFAULT_GATE_FALSE_ALARM,
                                    'input_topic': 'plant/input'}
#: Labels of the input and true-state streams (no sensor name has a space).
_INPUT, _TRUTH = "input_topic, '' for none", 'the true state'


@dataclass(frozen=True)
class FusedBag:
    """
    The fused run of a bag and the streams it was made from.

    Attributes
    ----------
    run : FusedRun
        The final estimate of every stamp, and the session's diagnostics.
    streams : dict of str to StampedStream
        Each sensor's stream, by sensor name.
    inputs : StampedStream or None
        The input stream (None: no input topic, u = 0).
    truth : StampedStream or None
        The true state (the plant's state topic), when the bag has it.
    model : LinearModel or NonlinearModel
        The filter's model (its state and output names; C of a linear one).
    sensor_rows : dict of str to tuple of int
        Each sensor's rows of C, in the order of its stream's columns.
    problems : tuple of str
        What the bag reader noticed (damaged chunks, rejected messages).

    """

    run: FusedRun
    streams: dict[str, StampedStream]
    inputs: StampedStream | None
    truth: StampedStream | None
    model: LinearModel | NonlinearModel
    sensor_rows: dict[str, tuple[int, ...]]
    problems: tuple[str, ...]

    @property
    def state_names(self) -> tuple[str, ...]:
        """The model's state names."""
        return tuple(self.model.state_names)

    def truth_at_stamps(self) -> Array | None:
        """Return the true state at each fused stamp (NaN rows where it is missing)."""
        if self.truth is None:
            return None
        return align_by_stamp([int(s) for s in self.run.stamp_ns],
                              [int(s) for s in self.truth.stamp_ns], self.truth.values)

    def measured_states(self) -> dict[str, tuple[Array, Array, int]]:
        """Return :func:`measured_states` of this run's sensors."""
        return measured_states(self.model, {
            name: (stream.stamp_ns, stream.values, self.sensor_rows[name])
            for name, stream in self.streams.items()})

    def rmse(self, skip: int = 0) -> Array | None:
        """RMSE per state of the fused estimate against the truth, from stamp ``skip`` on."""
        truth = self.truth_at_stamps()
        return None if truth is None else rmse(truth, self.run.x_post, skip)


def measured_states(model: LinearModel | NonlinearModel,
                    streams: Mapping[str, tuple[Any, Any, Sequence[int]]]
                    ) -> dict[str, tuple[Array, Array, int]]:
    """
    Return each sensor output that measures one state (y = c x_i) as (t [s], y / c, i).

    For plots beside the estimate. ``streams``: per sensor its stamps [ns], values (N, q)
    and rows of C. A nonlinear model's outputs are no rows of C: none is returned.
    """
    if not isinstance(model, LinearModel):
        return {}
    points = {}
    for name, (stamps, values, rows) in streams.items():
        t = np.asarray(stamps, dtype=np.int64) / 1e9
        ys = np.asarray(values, dtype=float).reshape(len(t), len(rows))
        for column, row in enumerate(rows):
            nonzero = np.flatnonzero(model.C[row])
            if nonzero.size == 1:
                state = int(nonzero[0])
                label = name if len(rows) == 1 else f'{name}: {model.output_names[row]}'
                points[label] = (t, ys[:, column] / model.C[row, state], state)
    return points


def fusion_node_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """Return a kalman section's parameters with the fusion node's defaults filled in."""
    merged = {**NODE_DEFAULTS, **{k: v for k, v in params.items() if v is not None}}
    if not merged.get('sensors'):  # the one topic of today, every output on it
        merged.update({'sensors': ['measurement'], 'sensors.measurement.topic':
                       merged.get('sensors.measurement.topic') or 'plant/measurement'})
    merged['sensors'] = list(merged['sensors'])
    for name in merged['sensors']:
        merged.setdefault(f'sensors.{name}.topic', f'plant/{name}')
    return merged


def fuse_bag(path: str | Path, params: Mapping[str, Any], order: str = 'stamp',
             state_topic: str | None = 'plant/state', observer: bool = False) -> FusedBag:
    """
    Run the fused Kalman estimate of a kalman node's params on the topics of a bag.

    Parameters
    ----------
    path : str or pathlib.Path
        A rosbag2 folder, a single ``.mcap`` file or a ``.db3`` file.
    params : mapping
        The node's flat parameters (:func:`sysid.io.config.load_params`), with or without
        ``sensors``.
    order : {'stamp', 'arrival'}
        Events in stamp order, or in the recorder's log-time order (see the module).
    state_topic : str or None
        The true state's topic, read when the bag has it (for :meth:`FusedBag.rmse`).
    observer : bool
        The observer node's fusion (a Luenberger gain per sensor set; no covariance)
        instead of the kalman node's.

    Returns
    -------
    FusedBag

    Raises
    ------
    ConfigError
        A parameter is wrong (as the node says it), or ``order`` is unknown.
    BagError
        The bag cannot be read, a topic is missing, or no message carries a sensor's
        outputs.

    """
    if order not in FUSE_ORDERS:
        raise ConfigError(f'order must be one of {", ".join(FUSE_ORDERS)}; got {order!r}')
    params = fusion_node_params(params)
    sink = FusedSteps()
    session = session_from_params(params, sink, observer=observer)
    model = session.model
    requests = {name: StreamRequest(str(params[f'sensors.{name}.topic']),
                                    tuple(model.output_names[row] for row in sensor.outputs)
                                    if _is_joint_state(params, name) else None,
                                    sensor.use_message_variance)
                for name, sensor in session.sensors.items()}
    input_topic = str(params.get('input_topic') or '')
    if input_topic and model.m:
        requests[_INPUT] = StreamRequest(input_topic, tuple(model.input_names))
    if state_topic:
        requests[_TRUTH] = StreamRequest(state_topic, tuple(model.state_names), required=False)
    streams = read_stamped_streams(path, requests)
    inputs, truth = streams.pop(_INPUT, None), streams.pop(_TRUTH, None)
    for name, stream in streams.items():
        session.counts[name].rejected += stream.rejected
    if inputs is not None:
        session.totals['rejected_inputs'] += inputs.rejected
    for _, _, name, k in _events(streams, inputs, order, list(session.sensors)):
        if name == _INPUT and inputs is not None:
            session.add_input(int(inputs.stamp_ns[k]), inputs.values[k])
        else:
            stream = streams[name]
            variances = stream.variances
            session.add_measurement(name, int(stream.stamp_ns[k]), stream.values[k],
                                    int(stream.log_ns[k]),
                                    None if variances is None else np.diag(variances[k]))
    problems = tuple(dict.fromkeys(problem for stream in (*streams.values(), inputs)
                                   if stream is not None for problem in stream.problems))
    return FusedBag(sink.run(session.diagnostics()), streams, inputs, truth, model,
                    {name: sensor.outputs for name, sensor in session.sensors.items()},
                    problems)


def predicted_at(params: Mapping[str, Any], streams: Mapping[str, tuple[Sequence[int], Any]],
                 inputs: tuple[Sequence[int], Any] | None, at_ns: Sequence[int]) -> Array:
    """
    Return the fused estimate as a controller sampling at ``at_ns`` gets it, in stamp order.

    At a stamp with a measurement x(t|t), else the last estimate predicted to t (inputs
    held): :meth:`sysid.estimators.fusion.FusionSession.predict_to` after every event up to
    t. So sensors that update at other rates than the controller samples are compared on
    one time line.

    Parameters
    ----------
    params : mapping
        A kalman node's flat parameters; ``sensors`` names the sensors of ``streams``.
    streams : mapping of str to (stamps_ns, values)
        Each sensor's stamps [ns] and values (N, q).
    inputs : (stamps_ns, values) or None
        The input stream (None: u = 0).
    at_ns : sequence of int
        The stamps [ns] to return the estimate at.

    Returns
    -------
    (len(at_ns), n) ndarray
        In the order of ``at_ns`` (the prior before the first measurement).

    """
    session = session_from_params(fusion_node_params(params), FusedSteps())
    events: list[tuple[int, int, str, Any]] = []
    if inputs is not None:
        events += [(int(t), 0, '', u) for t, u in zip(*inputs)]
    for name, (stamps, values) in streams.items():
        events += [(int(t), 1, name, y) for t, y in zip(stamps, values)]
    events += [(int(t), 2, '', k) for k, t in enumerate(at_ns)]
    out = np.zeros((len(at_ns), session.model.n))
    for stamp, kind, name, value in sorted(events, key=lambda event: event[:2]):
        if kind == 0:
            session.add_input(stamp, value)
        elif kind == 1:
            session.add_measurement(name, stamp, value)
        else:
            out[value] = session.predict_to(stamp)[1]
    return out


def _is_joint_state(params: Mapping[str, Any], name: str) -> bool:
    return str(params.get(f'sensors.{name}.type') or 'joint_state') == 'joint_state'


def _events(streams: Mapping[str, StampedStream], inputs: StampedStream | None, order: str,
            sensors: list[str]) -> list[tuple[int, int, str, int]]:
    """(time, kind, stream, index) of every message in processing order (inputs first)."""
    events: list[tuple[int, int, str, int]] = []
    labelled = [(_INPUT, 0, inputs)] if inputs is not None else []
    labelled += [(name, 1 + sensors.index(name), stream) for name, stream in streams.items()]
    for label, kind, stream in labelled:
        times = stream.stamp_ns if order == 'stamp' else stream.log_ns
        events += [(int(t), kind, label, k) for k, t in enumerate(times)]
    return sorted(events, key=lambda event: event[:2])  # stable: equal times keep log order
