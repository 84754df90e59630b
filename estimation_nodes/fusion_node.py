"""
The kalman and observer nodes with ``sensors``: several sensors on their topics, one estimate.

The numbers come from :class:`sysid.estimators.fusion.FusionSession` (the same session
:func:`sysid.estimators.fusion.run_fused` drives offline): each sensor's message updates
with its rows of C (ekf, ukf: of h) and its R at its stamp, a message older than the newest
one used is inserted and the filter re-runs from its stamp (within ``history_length``). The
node publishes ~/estimate x(t|t) and ~/covariance P(t|t) at each stamp (again after a
re-run, then also ~/rerun: the re-run count and the stamp [s] it restarted from),
~/estimate_now and ~/covariance_now at ``publish_rate`` on the node's clock (sim time
respected), and /diagnostics: one status for the node and one per sensor. The observer
(a Luenberger gain per sensor set) has no covariance: it publishes no ~/covariance and no
~/covariance_now.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState, Range, Temperature
from std_srvs.srv import Trigger

from estimation_nodes.conversions import covariance_names, joint_state_values, RejectedMessage
from estimation_nodes.outputs import Outputs
from estimation_nodes.params import (
    check_overrides,
    declare_all,
    KALMAN,
    OBSERVER,
    params_files_from_args,
    sensor_specs,
    SENSORS,
    Spec,
)
from estimation_nodes.qos import IncompatibleQosLog, INPUT_QOS, overriding
from estimation_nodes.throttle import Throttle
from sysid.bag.cdr import JointStateDecoder
from sysid.errors import ConfigError
from sysid.estimators.fusion import (
    check_sensor_names,
    FusedStep,
    FusionSession,
    session_from_params,
)
from sysid.timebase import to_seconds

__all__ = ['FusionNode', 'MESSAGE_TYPES', 'NODE_SPECS', 'TIMEOUT_CHECK_S']

#: The message type of each sensors.NAME.type, and its value field (JointState: by name).
MESSAGE_TYPES: dict[str, tuple[Any, str | None]] = {
    'joint_state': (JointState, None), 'fluid_pressure': (FluidPressure, 'fluid_pressure'),
    'temperature': (Temperature, 'temperature'), 'range': (Range, 'range')}

#: How often sensors are checked for silence beyond their timeout [s].
TIMEOUT_CHECK_S = 0.1
WARN_EVERY_S = 5.0
_SENSOR_PROBLEMS = (('late', 'late'), ('rejected', 'rejected'),
                    ('duplicates', 'duplicate stamps'), ('gated', 'gated'))


#: The parameters of each fusing node (the observer's own and the sensors').
NODE_SPECS: dict[str, tuple[Spec, ...]] = {'kalman': KALMAN, 'observer': OBSERVER + SENSORS}


class FusionNode(Node):
    """
    The kalman (or observer) node fusing the sensors of ``sensors``.

    Parameters
    ----------
    argv : sequence of str
        The node's command line (params files are read from it).
    node : str
        'kalman' (modes time_varying, steady_state, ekf, ukf) or 'observer'.

    """

    def __init__(self, argv: Sequence[str] = (), node: str = 'kalman') -> None:
        super().__init__(node)
        self.observer = node == 'observer'
        node_specs = NODE_SPECS[node]
        files = params_files_from_args(argv, self.get_fully_qualified_name())
        self.params = declare_all(self, node_specs)
        # No sensors named (a sensor-only estimator or publish_rate on the one topic): the
        # one sensor 'measurement' on plant/measurement with every output.
        names = check_sensor_names(self.params.get('sensors') or ()) or ['measurement']
        self.params['sensors'] = names
        specs = tuple(spec for name in names for spec in sensor_specs(name))
        self.params.update(declare_all(self, specs))
        if self.params.get('lifecycle'):
            raise ConfigError('lifecycle: true is not available with sensors yet; set '
                              'lifecycle: false (the node configures and activates itself)')
        self.session: FusionSession = session_from_params(self.params, self,
                                                          observer=self.observer)
        self.model = self.session.model
        self.throttle = Throttle(WARN_EVERY_S, self.get_logger())
        self.qos_log = IncompatibleQosLog(self.get_logger().warning)
        self.callback_errors = 0
        self.finished = False
        self.labels = covariance_names(self.model.state_names)
        rate = float(self.params.get('publish_rate') or 0.0)
        keys = ('estimate', 'rerun') + (('estimate_now',) if rate > 0.0 else ())
        if not self.observer:  # the observer has no covariance to publish
            keys += ('covariance',) + (('covariance_now',) if rate > 0.0 else ())
        self.out = Outputs(self, keys, self.qos_log,
                           lambda: str(self.params.get('frame_id') or ''))
        for name, sensor in self.session.sensors.items():
            outputs = [self.model.output_names[row] for row in sensor.outputs]
            topic = str(self.params[f'sensors.{name}.topic'])
            kind = str(self.params.get(f'sensors.{name}.type') or 'joint_state')
            if kind == 'joint_state' and not sensor.use_message_variance:
                self._subscribe(topic, self._measurement_taker(name, outputs))
            else:
                self._subscribe(topic, self._message_taker(name, kind, outputs,
                                                           sensor.use_message_variance),
                                MESSAGE_TYPES[kind][0])
        input_topic = str(self.params.get('input_topic') or '')
        if input_topic and self.model.m:
            self._subscribe(input_topic, self._input_taker(list(self.model.input_names)))
        check_overrides(self, node_specs + specs, files)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(1.0, self._publish_diagnostics)
        self.create_timer(TIMEOUT_CHECK_S, self._check_timeouts)
        if rate > 0.0:
            self.create_timer(1.0 / rate, self._publish_now, clock=self.get_clock())
        what = 'Luenberger observer' if self.observer else f'{self.session.mode} Kalman filter'
        self.get_logger().info(
            f'{what} fusing {len(names)} sensors '
            f'({", ".join(names)}) on {self.model.n} states, Ts = {self.model.dt} s, '
            f'history {self.params.get("history_length")} s')

    # -- messages in -------------------------------------------------------------------
    def _subscribe(self, topic: str, take: Callable[[Any], None],
                   message_type: Any = None) -> None:
        """Subscribe ``take`` to a topic: raw JointState bytes, or messages of a type."""
        resolved = self.resolve_topic_name(topic)

        def on_message(data: Any) -> None:
            try:
                take(data)
            except RejectedMessage as err:
                self.throttle.warning(f'dropped {topic}', f'dropped a message on {topic}: {err}')
            except Exception as err:  # noqa: BLE001 - a callback must never end the node
                self.callback_errors += 1
                self.throttle.error(f'error {topic}', f'a message on {topic} could not be '
                                    f'processed: {type(err).__name__}: {err}')
        self.create_subscription(
            message_type or JointState, topic, on_message, INPUT_QOS,
            qos_overriding_options=overriding(), raw=message_type is None,
            event_callbacks=SubscriptionEventCallbacks(
                incompatible_qos=self.qos_log.callback(resolved, 'requests')))

    def _measurement_taker(self, sensor: str, outputs: list[str]) -> Callable[[bytes], None]:
        decoder = JointStateDecoder()

        def take(data: bytes) -> None:
            try:
                stamp, values = joint_state_values(data, outputs, decoder)
            except RejectedMessage:
                self.session.counts[sensor].rejected += 1
                raise
            self.session.add_measurement(sensor, stamp, values,
                                         self.get_clock().now().nanoseconds)
        return take

    def _message_taker(self, sensor: str, kind: str, outputs: list[str],
                       use_variance: bool) -> Callable[[Any], None]:
        """Take a typed message: its value (JointState: by name) and maybe its variance."""
        value_field = MESSAGE_TYPES[kind][1]

        def take(msg: Any) -> None:
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if value_field is not None:
                values = [float(getattr(msg, value_field))]
                variance = [float(msg.variance)] if use_variance else None
            else:
                index = {str(n): k for k, n in enumerate(msg.name)}
                missing = [name for name in outputs if name not in index]
                if missing or (use_variance and len(msg.effort) != len(msg.name)):
                    self.session.counts[sensor].rejected += 1
                    raise RejectedMessage(f'no {missing[0]!r} in it' if missing else
                                          'effort (the variances) must have one entry per '
                                          'name')
                values = [float(msg.position[index[name]]) for name in outputs]
                variance = list(np.diag([float(msg.effort[index[name]]) for name in outputs])
                                .ravel()) if use_variance else None
            self.session.add_measurement(sensor, stamp, values,
                                         self.get_clock().now().nanoseconds, variance)
        return take

    def _input_taker(self, names: list[str]) -> Callable[[bytes], None]:
        decoder = JointStateDecoder()

        def take(data: bytes) -> None:
            try:
                stamp, values = joint_state_values(data, names, decoder)
            except RejectedMessage:
                self.session.totals['rejected_inputs'] += 1
                raise
            self.session.add_input(stamp, values)
        return take

    # -- the session's sink --------------------------------------------------------------
    def fused(self, step: FusedStep) -> None:
        """Publish the estimate of one stamp (and, after a re-run, its mark)."""
        self.out.send('estimate', self.model.state_names, step.x_post, step.stamp_ns)
        if not self.observer:
            self.out.send('covariance', self.labels, step.P_post.reshape(-1), step.stamp_ns)
        if step.restart_ns is not None:
            self.out.send('rerun', ('reruns', 'restart_stamp'),
                          np.array([step.reruns, to_seconds(step.restart_ns)]), step.stamp_ns)

    def notice(self, kind: str, text: str) -> None:
        """Log a warning of the session, at most once per WARN_EVERY_S and kind."""
        self.throttle.warning(kind, text)

    # -- timers and services -------------------------------------------------------------
    def _publish_now(self) -> None:
        """Publish the estimate predicted to the node clock's now (after a first update)."""
        if self.session.newest_ns is None:
            return
        try:
            stamp, x, P = self.session.predict_to(self.get_clock().now().nanoseconds)
        except Exception as err:  # noqa: BLE001 - a timer must never end the node
            self.callback_errors += 1
            self.throttle.error('error estimate_now', 'the estimate could not be predicted '
                                f'to now: {type(err).__name__}: {err}')
            return
        self.out.send('estimate_now', self.model.state_names, x, stamp)
        if not self.observer:
            self.out.send('covariance_now', self.labels, P.reshape(-1), stamp)

    def _check_timeouts(self) -> None:
        """Warn of the sensors newly silent beyond their timeout (counted by the session)."""
        for name in self.session.check_timeouts(self.get_clock().now().nanoseconds):
            timeout = self.session.sensors[name].timeout
            self.throttle.warning(f'{name} timeout', f'sensor {name}: no message for more '
                                                     f'than its timeout {timeout:g} s')

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        self.session = session_from_params(self.params, self, observer=self.observer)
        response.success = True
        response.message = 'estimator back to x0 (and P0); history and counters cleared'
        self.get_logger().info(response.message)
        return response

    def _publish_diagnostics(self) -> None:
        now = self.get_clock().now().nanoseconds
        values = self.session.diagnostics()
        fqn = self.get_fully_qualified_name()
        totals = {**values.pop(''), 'callback_errors': self.callback_errors,
                  'incompatible_qos': self.qos_log.text or 'none'}
        statuses, warned = [], []
        for name, counts in values.items():
            problems = [f'{counts[key]} {what}' for key, what in _SENSOR_PROBLEMS
                        if counts.get(key)]
            if self.session.counts[name].silent:
                problems.append('silent beyond its timeout')
            warned += [name] if problems else []
            statuses.append(_status(f'{fqn}: {name}', problems, counts))
        problems = [f'sensors warning: {", ".join(warned)}'] if warned else []
        problems += [f'{totals[key]} {key}' for key in ('rejected_inputs', 'late_inputs',
                                                        'callback_errors') if totals.get(key)]
        if self.qos_log.seen:
            problems.append(f'incompatible QoS: {self.qos_log.text}')
        array = DiagnosticArray()
        array.header.stamp.sec, array.header.stamp.nanosec = divmod(now, 1_000_000_000)
        array.status = [_status(fqn, problems, totals)] + statuses
        self.diagnostics_pub.publish(array)


def _status(name: str, problems: list[str], values: dict[str, object]) -> DiagnosticStatus:
    level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
    status = DiagnosticStatus(level=level, name=name, message='; '.join(problems) or 'running',
                              hardware_id=name)
    status.values = [KeyValue(key=key, value=str(value)) for key, value in values.items()]
    return status
