"""
What the kalman and observer nodes share: inputs, pairing, services, lifecycle, diagnostics.

A subclass says which parameters it has, builds its sysid estimator from them, and turns
one estimator step into messages. The timing (which input goes with which measurement,
prediction over the real interval or on the Ts grid) is :mod:`sysid.estimators.pairing`;
the node only converts messages and holds state.

Outputs are private names (``~/estimate``, ``~/prediction``, ``~/innovation``, and
``~/covariance`` for kalman), so a renamed or namespaced node publishes under its own name.
Services: ``~/reset`` (std_srvs/Trigger: back to x0 and P0, the next measurement starts a
new run) and ``~/enable`` (std_srvs/SetBool: false keeps pairing and estimating but
publishes nothing). The node is a lifecycle node: with ``lifecycle: false`` (default) it
configures and activates itself at start; with ``lifecycle: true`` it waits for
``ros2 lifecycle set``: configure checks the parameters and builds the estimator, activate
starts using and publishing samples, deactivate stops, cleanup drops the estimator,
shutdown ends the process with exit code 0.

Runtime parameter changes are checked by building a candidate from the current plus the
new values; a failure refuses the change with the reason and leaves the running estimator
as it was.
"""
from __future__ import annotations

from dataclasses import replace
import operator
import time
from typing import Any, Callable, Generic, Sequence, TypeVar

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from numpy.typing import NDArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from estimation_nodes.conversions import diagnostic_array, joint_state_values, RejectedMessage
from estimation_nodes.lifecycle import refuse_invalid_transitions
from estimation_nodes.params import (
    check_overrides,
    declare_all,
    parameter_values,
    params_files_from_args,
    Spec,
)
from estimation_nodes.qos import DATA_QOS, IncompatibleQosLog, INPUT_QOS, overriding
from estimation_nodes.throttle import Throttle
from sysid.bag.cdr import JointStateDecoder, JointStateEncoder
from sysid.errors import SysidError
from sysid.estimators.guard import check_start
from sysid.estimators.monitor import RateMeter
from sysid.estimators.pairing import StampedSample, StampPairer
from sysid.estimators.stamped import StampedEstimator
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
#: The sysid estimator a node runs (the contract of :mod:`sysid.estimators.base`).
EstimatorT = TypeVar('EstimatorT')

WARN_EVERY_S = 5.0
#: How often measurements that waited ``input_wait`` for their input are released.
EXPIRE_EVERY_S = 0.05
#: Pairing counters of dropped measurement stamps, with what the warning says of them.
STAMP_DROPS = (('duplicates', 'a stamp already taken (duplicate)'),
               ('late', 'a stamp at or before the last one used (late)'),
               ('stray', 'stray stamps off the time line, not followed by {restart_after} '
                         'consecutive ones'))
_stamp_drop_counts = operator.attrgetter(*(key for key, _ in STAMP_DROPS))
#: Pairing counters that make diagnostics WARN, with what the message says.
PAIRING_PROBLEMS = (('late', 'late'), ('duplicates', 'duplicate stamps'),
                    ('stray', 'stray stamps'),
                    ('input_timeouts', 'used without their input after input_wait'))


class EstimatorNode(LifecycleNode, Generic[EstimatorT]):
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
        self.runner: StampedEstimator | None = None
        self.pairer: StampPairer | None = None
        self.active = False
        self.enabled = True
        self.finished = False
        self.u0 = self.y0 = np.zeros(0)
        self._offset = False  # an operating point other than zero
        self._outgoing: dict[str, JointStateEncoder] = {}
        self._decoders = {'u': JointStateDecoder(), 'y': JointStateDecoder()}
        self._early_ns: int | None = None  # the stamp whose x(k|k) went out before its input
        self._deferred_changes: list[tuple[Any, str]] = []  # runtime changes for after it
        self.counts = {'samples': 0, 'measurements': 0, 'rejected_input': 0,
                       'rejected_measurement': 0, 'missing_input': 0, 'callback_errors': 0,
                       'estimates_before_input': 0}
        self.rate_meter = RateMeter()
        self._candidate: Any = None
        self.add_on_set_parameters_callback(self._check_update)
        self.add_post_set_parameters_callback(self._apply_update)
        self.pubs = {topic: self._publisher(topic) for topic in self.outputs}
        self._volatile = {topic for topic, publisher in self.pubs.items()
                          if publisher.qos_profile.durability == DurabilityPolicy.VOLATILE}
        # The outputs published: those with subscribers (kept by the publishers' matched
        # events, which cost nothing per message), and every one whose durability keeps
        # messages for late subscribers.
        self._audience = set(self.pubs) - self._volatile
        # The measurement first: when both are waiting, the executor takes it first, and
        # x(k|k) goes out before the input is even taken (see _begin).
        for topic, callback in (('plant/measurement', self._on_measurement),
                                ('plant/input', self._on_input)):
            resolved = self.resolve_topic_name(topic)
            # raw: the node reads the CDR bytes itself (conversions.joint_state_values),
            # in a sixth of the time rclpy takes to build its message objects.
            self.create_subscription(
                JointState, topic, callback, INPUT_QOS, qos_overriding_options=overriding(),
                raw=True,
                event_callbacks=SubscriptionEventCallbacks(
                    incompatible_qos=self.qos_log.callback(resolved, 'requests')))
        check_overrides(self, self.specs, files)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/enable', self._on_enable)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(1.0, self._publish_diagnostics)
        self.create_timer(EXPIRE_EVERY_S, self._expire)
        self._stamp_counts: tuple[int, ...] = (0, 0, 0)  # the drops said so far
        if not self.managed:
            self._configure()  # bad parameters raise here: exit code 2, one line
            self.trigger_configure()
            self.trigger_activate()

    @property
    def estimator(self) -> Any:
        """The sysid estimator running now (None before configure)."""
        return None if self.runner is None else self.runner.estimator

    @estimator.setter
    def estimator(self, estimator: Any) -> None:
        """Swap in a rebuilt estimator (a runtime model change); it keeps the timing."""
        assert self.runner is not None
        self.runner.estimator = estimator

    def _publisher(self, key: str) -> Any:
        topic = f'~/{key}'
        resolved = self.resolve_topic_name(topic)
        return self.create_publisher(
            JointState, topic, DATA_QOS, qos_overriding_options=overriding(),
            event_callbacks=PublisherEventCallbacks(
                incompatible_qos=self.qos_log.callback(resolved, 'offers'),
                matched=self._matched_callback(key)))

    def _matched_callback(self, key: str) -> Callable[[Any], None]:
        """Return the matched-event callback of output ``key``: keeps ``_audience``."""
        def on_matched(status: Any) -> None:  # rmw_matched_status_t
            if status.current_count or key not in self._volatile:
                self._audience.add(key)
            else:
                self._audience.discard(key)
        return on_matched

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
        """Check the parameters and build model, estimator and pairer (raises SysidError)."""
        if self.runner is not None:
            return
        self.params = parameter_values(self, (spec.name for spec in self.specs))
        model = self.model_for(self.params)
        self.u0, self.y0 = operating_point(self.params, model)
        self._offset = bool(self.u0.any() or self.y0.any())
        timing = timing_from_params(self.params, model)
        runner = StampedEstimator(lambda: self.build(self.params), timing,
                                  continuous_model_from_params(self.params),
                                  guard_settings_from_params(self.params))
        check_start(runner.estimator, self.get_name())
        self.model, self.runner = model, runner
        self.pairer = StampPairer(timing, model.m)
        self._stamp_counts = (0, 0, 0)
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
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Deactivate: ignore measurements (inputs are kept), publish nothing."""
        self.active = False
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Clean up: drop the estimator (configure builds it again from x0, P0)."""
        self.runner = self.pairer = self.model = None
        self._early_ns = None
        self._deferred_changes.clear()
        self._outgoing.clear()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Shut down: stop; the process exits with code 0."""
        self.active = False
        self.finished = True
        return TransitionCallbackReturn.SUCCESS

    # -- services ------------------------------------------------------------------------
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        if self.runner is None or self.pairer is None:
            response.success, response.message = False, 'not configured'
            return response
        self.runner.reset()
        self._early_ns = None
        self.pairer.reset(keep_inputs=True)  # an input published only on change still holds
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

    # -- inputs --------------------------------------------------------------------------
    def _on_input(self, data: bytes) -> None:
        self._on_part('u', data, 'rejected_input', 'plant/input')

    def _on_measurement(self, data: bytes) -> None:
        self._on_part('y', data, 'rejected_measurement', 'plant/measurement')

    def _on_part(self, part: str, data: bytes, counter: str, topic: str) -> None:
        try:
            self._take(part, data, counter, topic)
        except Exception as err:  # noqa: BLE001 - a callback must never end the node
            self.counts['callback_errors'] += 1
            self.throttle.error(f'error {topic}', f'a message on {topic} could not be '
                                f'processed: {type(err).__name__}: {err}')

    def _take(self, part: str, data: bytes, counter: str, topic: str) -> None:
        # Inactive (lifecycle): measurements are ignored, inputs still kept, so that one
        # published only on change applies once the node is active again.
        if self.pairer is None or self.model is None or self.runner is None or \
                (not self.active and part == 'y'):
            return
        names = self.model.input_names if part == 'u' else self.model.output_names
        try:
            stamp, values = joint_state_values(data, names, self._decoders[part])
            problem = self.runner.guard.check_value(part, values)
            if problem:
                raise RejectedMessage(problem)
        except RejectedMessage as err:
            self.counts[counter] += 1
            self.throttle.warning(f'dropped {topic}', f'dropped a message on {topic}: {err}')
            return
        now = time.monotonic_ns()
        ready = self.pairer.add_input(stamp, values, now) if part == 'u' else \
            self.pairer.add_measurement(stamp, values, now)
        for sample in ready:
            self._process(sample)
        self._begin_next()
        if part == 'y':
            self._warn_about_stamps(stamp)

    def _begin_next(self) -> None:
        """Begin the next waiting measurement's step before its input, if it can be."""
        assert self.pairer is not None and self.runner is not None
        if self.runner.can_begin:
            begun = self.pairer.begin()
            if begun is not None:
                self._begin(*begun)

    def _begin(self, stamp: int, values: Array, interval: int) -> None:
        """
        Correct with a measurement whose input has not come yet, and publish x(k|k).

        Without feedthrough x(k|k) does not depend on u_k: a controller that computes u_k
        from the estimate gets it now, not after the input it is about to send. The
        sample's step is finished (x(k+1|k), ~/prediction) when the pairer releases it.

        """
        assert self.runner is not None and self.model is not None
        y = values - self.y0 if self._offset else values
        guarded = self.runner.begin(stamp, y, interval)
        self._early_ns = stamp
        self.counts['estimates_before_input'] += 1
        if guarded.message:
            self.throttle.warning(f'guard {guarded.event}',
                                  f'at stamp {stamp} ns: {guarded.message}')
        if guarded.result is not None and self.enabled and self.active:
            self._send_correction(guarded.result, stamp, guarded.corrected)

    def _send_correction(self, result: Any, stamp: int, corrected: bool) -> None:
        """Publish what the measurement of ``stamp`` gave: x(k|k), e_k and the rest."""
        assert self.model is not None
        self.send('estimate', self.model.state_names, result.x_post, stamp)
        if corrected:
            self.send('innovation', self.model.output_names, result.innovation, stamp)
        self.published(result, stamp, corrected)

    def _expire(self) -> None:
        """Use the measurements that waited ``input_wait`` for their input."""
        if self.pairer is None or self.runner is None:
            return
        try:
            for sample in self.pairer.expire(time.monotonic_ns()):
                self._process(sample)
            self._begin_next()
        except Exception as err:  # noqa: BLE001 - a callback must never end the node
            self.counts['callback_errors'] += 1
            self.throttle.error('error expire', 'waiting measurements could not be processed: '
                                f'{type(err).__name__}: {err}')

    def _warn_about_stamps(self, stamp: int) -> None:
        """Say once per WARN_EVERY_S and kind when measurement stamps were dropped (counted)."""
        pairer = self.pairer
        assert pairer is not None
        counts = _stamp_drop_counts(pairer)
        if counts == self._stamp_counts:  # the usual case: every drop has been said
            return
        said = list(self._stamp_counts)
        for i, ((key, what), count) in enumerate(zip(STAMP_DROPS, counts)):
            # A drop held back is said with the next measurement after the period.
            if count > said[i] and self.throttle.due(f'stamps {key}'):
                said[i] = count
                what = what.format(restart_after=pairer.timing.restart_after)
                self.throttle.warning(f'stamps {key}', f'dropped measurement(s) with {what}, '
                                      f'near stamp {stamp} ns ({key}: {count})')
        self._stamp_counts = tuple(said)

    def _process(self, sample: StampedSample) -> None:
        assert self.runner is not None and self.model is not None
        if sample.restart:
            timing = self.runner.timing
            self.throttle.warning(
                'restart',
                f'a new time line: {timing.restart_after} consecutive measurements from stamp '
                f'{sample.stamp_ns} ns lie more than {timing.max_late} Ts before or '
                f'{timing.max_gap} Ts after the last ones; restarting the estimator from the '
                'initial state')
        if sample.input_timeout:
            self.throttle.warning(
                'input timeout',
                f'the measurement at stamp {sample.stamp_ns} ns was used without its input '
                f'(none stamped at or after it within input_wait '
                f'{self.runner.timing.input_wait:g} s); the last input before it applies; for '
                'an input published only on change set input_mode: on_change')
        self.counts['missing_input'] += sample.u_held
        self.counts['samples'] += 1
        self.counts['measurements'] += sample.y is not None
        # The model describes deviations from the operating point (model.u0, model.y0).
        if self._offset:
            sample = replace(sample, u=sample.u - self.u0,
                             y=None if sample.y is None else sample.y - self.y0)
        guarded = self.runner.step(sample)
        early, self._early_ns = sample.stamp_ns == self._early_ns, None
        while self._deferred_changes:
            self._apply_change(*self._deferred_changes.pop(0))
        if guarded.message:
            self.throttle.warning(f'guard {guarded.event}',
                                  f'at stamp {sample.stamp_ns} ns: {guarded.message}')
        result = guarded.result
        if result is None or not self.enabled or not self.active:
            return  # nothing to publish (counted by the guard), or paused
        if not early:  # else x(k|k) went out when the measurement came (_begin)
            self._send_correction(result, sample.stamp_ns, guarded.corrected)
        self.send('prediction', self.model.state_names, result.x_pred, sample.prediction_ns)
        prepare = getattr(self.estimator, 'prepare', None)
        if prepare is not None:  # the next sample's covariance update, before its data
            prepare()

    def send(self, key: str, names: Sequence[str], values: Array, stamp: int) -> None:
        """
        Publish ``values`` (1-D) on output ``key`` at ``stamp`` [ns], if anybody listens.

        An output without subscribers is skipped, unless its durability keeps messages
        for late subscribers (a QoS override to transient_local). A new subscriber is
        known from its matched event: at once when the node is idle, within the
        executor's ``POLL_S`` (20 ms) when messages keep it busy.

        """
        if key in self._audience:
            self.pubs[key].publish(self.outgoing(key, names, values.size).encode(values, stamp))

    def outgoing(self, key: str, names: Sequence[str], count: int) -> JointStateEncoder:
        """
        Return the encoder of one output's messages, built on its first use.

        The names and the frame are taken then: the model (and so every name) and
        ``frame_id`` are fixed while the node is configured; cleanup drops the encoders.
        The node publishes the serialized bytes: rclpy's message objects took about a
        third of a callback.

        """
        out = self._outgoing.get(key)
        if out is None:
            out = self._outgoing[key] = JointStateEncoder(
                names, count, str(self.params.get('frame_id') or ''))
        return out

    # -- runtime changes -----------------------------------------------------------------
    def _check_update(self, parameters: list[Parameter]) -> SetParametersResult:
        merged = dict(self.params)
        for param in parameters:
            if param.name not in self.params:
                continue
            merged[param.name] = None if param.type_ == Parameter.Type.NOT_SET else param.value
        if self.runner is None:  # not configured: configure checks everything
            self._candidate = (merged, None)
            return SetParametersResult(successful=True)
        try:
            # What start-up would refuse is refused at run time too: x0 and P0 apply at
            # the next ~/reset, and a filter that fails every step then is a dead node.
            check_start(self.build(merged), self.get_name())
            self._candidate = (merged, self.candidate_for(merged))
        except SysidError as err:
            self._candidate = None
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_update(self, parameters: list[Parameter]) -> None:
        if self._candidate is None:
            return
        merged, candidate = self._candidate
        self._candidate = None
        self.params = merged
        if candidate is None or self.runner is None:
            return
        changed = ', '.join(p.name for p in parameters)
        if self.runner.begun_ns is not None:  # a sample half done: the change is for the next
            self._deferred_changes.append((candidate, changed))
            return
        self._apply_change(candidate, changed)

    def _apply_change(self, candidate: Any, changed: str) -> None:
        self.apply(candidate)
        self.get_logger().info(f'{changed} changed; in effect from the next sample '
                               '(x0, P0: from the next ~/reset)')

    # -- diagnostics ---------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        values: dict[str, object] = dict(self.counts)
        now = self.get_clock().now().nanoseconds
        rate = self.rate_meter.rate(self.counts['samples'], to_seconds(now))
        values['sample_rate_hz'] = f'{rate:.4g}'
        pairer = self.pairer
        for key in ('late', 'duplicates', 'stray', 'late_input', 'off_line_inputs',
                    'input_timeouts', 'off_grid', 'restarts', 'waiting'):
            values[key] = 0 if pairer is None else getattr(pairer, key)
        values['missing_measurement'] = 0 if pairer is None else pairer.missing
        values['timing'] = '-' if pairer is None else \
            ('Ts grid' if pairer.timing.grid else 'measurement stamps')
        values['input_mode'] = '-' if pairer is None else pairer.timing.input_mode
        values['enabled'] = self.enabled
        values['state'] = 'active' if self.active else \
            ('inactive' if self.runner is not None else 'unconfigured')
        values['incompatible_qos'] = self.qos_log.text or 'none'
        guard = self.runner.guard if self.runner is not None else None
        if guard is not None:
            values.update(guard.counts)
            values['gate_nis'] = f'{guard.threshold:.4g}'
        values.update(self.diagnostic_values())
        rejected = self.counts['rejected_input'] + self.counts['rejected_measurement']
        problems = []
        if rejected:
            problems.append(f'{rejected} messages rejected')
        problems += [f'{values[key]} measurements {what}' for key, what in PAIRING_PROBLEMS
                     if values[key]]
        if self.qos_log.seen:
            problems.append(f'incompatible QoS: {self.qos_log.text}')
        counts = guard.counts if guard is not None else {}
        problems += [text for count, text in (
            (counts.get('gated', 0), f'{counts.get("gated", 0)} measurements gated'),
            (counts.get('numerical_failures', 0),
             f'{counts.get("numerical_failures", 0)} numerical failures'),
            (counts.get('reinitializations', 0),
             f'{counts.get("reinitializations", 0)} re-initializations'),
            (self.counts['callback_errors'], f'{self.counts["callback_errors"]} callback '
                                             'errors'),
            (values.get('nis_consistent') is False, 'NIS mean outside its 95 % interval'))
            if count]
        level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
        # Named, not warned about: a sensor that skips a sample or a source that restarts
        # is a fact of the data, not a fault of the estimator.
        notes = [text for count, text in (
            (values['missing_measurement'],
             f'{values["missing_measurement"]} measurements missing'),
            (values['restarts'], f'{values["restarts"]} restarts on a new time line'))
            if count]
        if not self.enabled:
            notes.append('paused (~/enable false): publishing nothing')
        if not self.active:
            notes.append(f'{values["state"]}: not using samples')
        text = '; '.join(problems + notes) or 'running'
        self.diagnostics_pub.publish(diagnostic_array(
            self.get_fully_qualified_name(), level, text, values, now))
