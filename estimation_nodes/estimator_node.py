"""
The ROS side the kalman, observer and rls nodes share around one estimation session.

The :class:`sysid.estimators.session.EstimationSession` does the estimation work (pairing,
guard, operating point, the step begun before its input, deferred changes, counters), as
the offline :func:`sysid.run_stamped` does; the node decodes messages into it, publishes
what it gives (it is the session's sink) and keeps ROS: parameters, QoS, services
(``~/reset``, ``~/enable``), lifecycle (``lifecycle: false`` configures and activates at
start; an unavailable transition is refused) and /diagnostics. A subclass says which
parameters it has, builds its estimator, and checks and applies runtime changes (checked
also against the start-up checks; a refused change leaves the estimator as it was).
"""
from __future__ import annotations

import time
from typing import Any, Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from numpy.typing import NDArray
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from estimation_nodes.changes import RuntimeChanges
from estimation_nodes.conversions import diagnostic_array, joint_state_values, RejectedMessage
from estimation_nodes.lifecycle import refuse_invalid_transitions
from estimation_nodes.outputs import Outputs
from estimation_nodes.params import (
    check_overrides,
    declare_all,
    parameter_values,
    params_files_from_args,
    Spec,
)
from estimation_nodes.qos import IncompatibleQosLog, INPUT_QOS, overriding
from estimation_nodes.throttle import Throttle
from sysid.bag.cdr import JointStateDecoder
from sysid.errors import SysidError
from sysid.estimators.guard import check_start
from sysid.estimators.monitor import RateMeter
from sysid.estimators.session import assess, EstimationSession
from sysid.io.config import (
    continuous_model_from_params,
    guard_settings_from_params,
    model_from_params,
    operating_point,
    timing_from_params,
)
from sysid.timebase import to_seconds

__all__ = ['EXPIRE_EVERY_S', 'EstimatorNode', 'WARN_EVERY_S']

Array = NDArray[np.float64]

WARN_EVERY_S = 5.0
#: How often measurements that waited ``input_wait`` for their input are released.
EXPIRE_EVERY_S = 0.05


class EstimatorNode(LifecycleNode):
    """
    Base of the estimator nodes; subclasses implement build, candidate_for and apply.

    The node publishes ~/estimate, ~/prediction, ~/innovation and the subclass's extra
    ``outputs``.

    """

    specs: Sequence[Spec] = ()
    outputs: Sequence[str] = ('estimate', 'prediction', 'innovation')

    def __init__(self, name: str, argv: Sequence[str] = ()) -> None:
        super().__init__(name)
        refuse_invalid_transitions(self)
        files = params_files_from_args(argv, self.get_fully_qualified_name())
        self.params = declare_all(self, self.specs)
        self.managed = bool(self.params.get('lifecycle'))
        self.qos_log = IncompatibleQosLog(self.get_logger().warning)
        self.throttle = Throttle(WARN_EVERY_S, self.get_logger())
        self.model: Any = None
        self.session: EstimationSession | None = None
        self.active = False
        self.enabled = True
        self.finished = False
        self.callback_errors = 0
        self._decoders = {'u': JointStateDecoder(), 'y': JointStateDecoder()}
        self.rate_meter = RateMeter()
        self.changes = RuntimeChanges(self)
        self.out = Outputs(self, self.outputs, self.qos_log,
                           lambda: str(self.params.get('frame_id') or ''))
        # The measurement first: when both are waiting, the executor takes it first, and
        # x(k|k) goes out before the input is even taken (the session's early begin).
        for topic, part in (('plant/measurement', 'y'), ('plant/input', 'u')):
            resolved = self.resolve_topic_name(topic)
            # raw: the node reads the CDR bytes itself (conversions.joint_state_values),
            # in a sixth of the time rclpy takes to build its message objects.
            self.create_subscription(
                JointState, topic, self._receiver(part, topic), INPUT_QOS,
                qos_overriding_options=overriding(), raw=True,
                event_callbacks=SubscriptionEventCallbacks(
                    incompatible_qos=self.qos_log.callback(resolved, 'requests')))
        check_overrides(self, self.specs, files)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/enable', self._on_enable)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(1.0, self._publish_diagnostics)
        self.create_timer(EXPIRE_EVERY_S, self._expire)
        if not self.managed:
            self._configure()  # bad parameters raise here: exit code 2, one line
            self.trigger_configure()
            self.trigger_activate()

    @property
    def estimator(self) -> Any:
        """The sysid estimator running now (None before configure)."""
        return None if self.session is None else self.session.estimator

    # -- to implement --------------------------------------------------------------------
    def model_for(self, params: dict[str, Any]) -> Any:
        """Return the model whose signal names and Ts the node uses (linear by default)."""
        return model_from_params(params)

    def build(self, params: dict[str, Any]) -> Any:
        """Return a new sysid estimator for these parameters (raises SysidError)."""
        raise NotImplementedError

    def apply(self, candidate: Any) -> None:
        """Swap a checked runtime change into the running estimator."""
        raise NotImplementedError

    def candidate_for(self, params: dict[str, Any]) -> Any:
        """Check a runtime change; return what apply needs (raises SysidError)."""
        raise NotImplementedError

    def configured(self) -> None:
        """Run after the estimator was built by configure (a hook; nothing by default)."""

    def published(self, result: Any, stamp: int, corrected: bool) -> None:
        """Publish what a subclass adds after each step (a hook; nothing by default)."""

    def diagnostic_values(self) -> dict[str, object]:
        """Extra key/values for /diagnostics."""
        return {}

    # -- lifecycle -----------------------------------------------------------------------
    def _configure(self) -> None:
        """Check the parameters and build model and session (raises SysidError)."""
        if self.session is not None:
            return
        self.params = parameter_values(self, (spec.name for spec in self.specs))
        model = self.model_for(self.params)
        u0, y0 = operating_point(self.params, model)
        session = EstimationSession(
            lambda: self.build(self.params), timing_from_params(self.params, model),
            continuous_model_from_params(self.params), guard_settings_from_params(self.params),
            model.m, self, u0, y0)
        check_start(session.estimator, self.get_name())
        self.model, self.session = model, session
        self.configured()

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Configure: check the parameters and build the estimator."""
        try:
            self._configure()
        except SysidError as err:
            self.get_logger().error(f'configure failed: {err}')
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Activate: use and publish samples."""
        self.active = True
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Deactivate: ignore measurements (inputs are kept), publish nothing."""
        self.active = False
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Clean up: drop the estimator (configure builds it again from x0, P0)."""
        self.session = self.model = None
        self.out.clear()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Shut down: stop; the process exits with code 0."""
        self.active = False
        self.finished = True
        return TransitionCallbackReturn.SUCCESS

    # -- services ------------------------------------------------------------------------
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        if self.session is None:
            response.success, response.message = False, 'not configured'
            return response
        self.session.reset()
        response.success = True
        response.message = 'estimator back to x0 (and P0); the next measurement starts a new run'
        self.get_logger().info(response.message)
        return response

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response) -> Any:
        self.enabled = bool(request.data)
        response.success = True
        response.message = 'publishing' if self.enabled else \
            'paused: pairing and estimating, publishing nothing'
        self.get_logger().info(response.message)
        return response

    # -- messages in -------------------------------------------------------------------
    def _receiver(self, part: str, topic: str) -> Callable[[bytes], None]:
        def on_message(data: bytes) -> None:
            try:
                self._take(part, data, topic)
            except Exception as err:  # noqa: BLE001 - a callback must never end the node
                self.callback_errors += 1
                self.throttle.error(f'error {topic}', f'a message on {topic} could not be '
                                    f'processed: {type(err).__name__}: {err}')
        return on_message

    def _take(self, part: str, data: bytes, topic: str) -> None:
        # Inactive (lifecycle): measurements are ignored, inputs still kept, so that one
        # published only on change applies once the node is active again.
        session = self.session
        if session is None or (not self.active and part == 'y'):
            return
        names = self.model.input_names if part == 'u' else self.model.output_names
        try:
            stamp, values = joint_state_values(data, names, self._decoders[part])
            problem = session.check_value(part, values)
            if problem:
                raise RejectedMessage(problem)
        except RejectedMessage as err:
            session.reject(part)
            self.throttle.warning(f'dropped {topic}', f'dropped a message on {topic}: {err}')
            return
        if part == 'u':
            session.add_input(stamp, values, time.monotonic_ns())
        else:
            session.add_measurement(stamp, values, time.monotonic_ns())

    def _expire(self) -> None:
        """Use the measurements that waited ``input_wait`` for their input."""
        if self.session is None:
            return
        try:
            self.session.expire(time.monotonic_ns())
        except Exception as err:  # noqa: BLE001 - a callback must never end the node
            self.callback_errors += 1
            self.throttle.error('error expire', 'waiting measurements could not be processed: '
                                f'{type(err).__name__}: {err}')

    # -- the session's sink: results out -------------------------------------------------
    def corrected(self, result: Any, stamp_ns: int, corrected: bool) -> None:
        """Publish x(k|k), e_k and the rest of the measurement of ``stamp_ns``."""
        if self.enabled and self.active:
            self.send('estimate', self.model.state_names, result.x_post, stamp_ns)
            if corrected:
                self.send('innovation', self.model.output_names, result.innovation, stamp_ns)
            self.published(result, stamp_ns, corrected)

    def predicted(self, result: Any, stamp_ns: int, prediction_ns: int) -> None:
        """Publish x(k+1|k) of the step of ``stamp_ns``."""
        if self.enabled and self.active:
            self.send('prediction', self.model.state_names, result.x_pred, prediction_ns)

    def notice(self, kind: str, text: str) -> None:
        """Log a warning of the session, at most once per WARN_EVERY_S and kind."""
        self.throttle.warning(kind, text)

    def send(self, key: str, names: Sequence[str], values: Array, stamp: int) -> None:
        """Publish ``values`` on output ``key`` at ``stamp`` [ns] (see :class:`Outputs`)."""
        self.out.send(key, names, values, stamp)

    # -- diagnostics ---------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        session, now = self.session, self.get_clock().now().nanoseconds
        values: dict[str, object] = {} if session is None else session.diagnostics()
        values['callback_errors'] = self.callback_errors
        rate = self.rate_meter.rate(int(str(values.get('samples', 0))), to_seconds(now))
        state = 'active' if self.active else 'inactive' if session else 'unconfigured'
        values.update(sample_rate_hz=f'{rate:.4g}', enabled=self.enabled, state=state,
                      incompatible_qos=self.qos_log.text or 'none')
        values.update(self.diagnostic_values())
        problems, notes = assess(values)
        if self.qos_log.seen:
            problems.append(f'incompatible QoS: {self.qos_log.text}')
        notes += [text for flag, text in (
            (not self.enabled, 'paused (~/enable false): publishing nothing'),
            (not self.active, f'{state}: not using samples')) if flag]
        level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
        self.diagnostics_pub.publish(diagnostic_array(
            self.get_fully_qualified_name(), level, '; '.join(problems + notes) or 'running',
            values, now))
