"""
What the kalman and observer nodes share: inputs, pairing, rejection, diagnostics, updates.

A subclass says which parameters it has, builds its sysid estimator from them, and turns
one estimator step into messages. Runtime parameter changes are checked by building a
candidate from the current plus the new values; a failure refuses the change with the
reason and leaves the running estimator as it was.
"""
from __future__ import annotations

from typing import Any, Generic, Sequence, TypeVar

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from numpy.typing import NDArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from estimation_nodes.conversions import (
    diagnostic_array,
    RejectedMessage,
    stamp_ns,
    vector_from_joint_state,
)
from estimation_nodes.fast_messages import JointStateOut
from estimation_nodes.params import declare_all, Spec
from estimation_nodes.qos import DATA_QOS
from sysid.errors import SysidError
from sysid.estimators.base import Estimator
from sysid.estimators.guard import check_start, GuardedEstimator
from sysid.estimators.monitor import RateMeter
from sysid.estimators.pairing import PairedSample, SamplePairer
from sysid.io.config import guard_settings_from_params, model_from_params, operating_point
from sysid.timebase import sample_stamp_ns, to_seconds

__all__ = ['EstimatorNode', 'WARN_EVERY_S']

Array = NDArray[np.float64]
EstimatorT = TypeVar('EstimatorT', bound=Estimator[Any])

WARN_EVERY_S = 5.0


class EstimatorNode(Node, Generic[EstimatorT]):
    """
    Base of the estimator nodes; subclasses implement build, candidate_for and apply.

    Generic over the sysid estimator it runs (the contract of :mod:`sysid.estimators.base`).

    The node named NAME publishes NAME/estimate, NAME/prediction and NAME/innovation.

    """

    specs: Sequence[Spec] = ()
    runtime_names: Sequence[str] = ()

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.params = declare_all(self, self.specs)
        self.model = self.model_for(self.params)
        self.u0, self.y0 = operating_point(self.params, self.model)
        estimator = self.build(self.params)
        check_start(estimator, name)
        # Every step goes through the guard: nothing the data does can end a callback.
        self.guard: GuardedEstimator[EstimatorT] = GuardedEstimator(
            estimator, lambda: self.build(self.params), guard_settings_from_params(self.params))
        self.pairer = SamplePairer(self.model.require_discrete(name), inputs=self.model.m)
        self.counts = {'samples': 0, 'rejected_input': 0, 'rejected_measurement': 0,
                       'missing_input': 0, 'missing_measurement': 0, 'callback_errors': 0}
        self.rate_meter = RateMeter()
        self._candidate: Any = None
        self.add_on_set_parameters_callback(self._check_update)
        self.add_post_set_parameters_callback(self._apply_update)
        prefix = name
        self.estimate_pub = self.create_publisher(JointState, f'{prefix}/estimate', DATA_QOS)
        self.prediction_pub = self.create_publisher(JointState, f'{prefix}/prediction',
                                                    DATA_QOS)
        self.innovation_pub = self.create_publisher(JointState, f'{prefix}/innovation',
                                                    DATA_QOS)
        self.create_subscription(JointState, 'plant/input', self._on_input, DATA_QOS)
        self.create_subscription(JointState, 'plant/measurement', self._on_measurement,
                                 DATA_QOS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(1.0, self._publish_diagnostics)

    @property
    def estimator(self) -> EstimatorT:
        """The running sysid estimator (held by the guard)."""
        return self.guard.estimator

    # -- to implement --------------------------------------------------------------------
    def model_for(self, params: dict[str, Any]) -> Any:
        """Return the model whose signal names and Ts the node uses (linear by default)."""
        return model_from_params(params)

    def build(self, params: dict[str, Any]) -> EstimatorT:
        """Return a new sysid estimator for these parameters (raises SysidError)."""
        raise NotImplementedError

    def apply(self, candidate: Any) -> None:
        """Swap a checked runtime change into the running estimator."""
        raise NotImplementedError

    def candidate_for(self, params: dict[str, Any]) -> Any:
        """Check a runtime change; return what apply needs (raises SysidError)."""
        raise NotImplementedError

    def step(self, index: int, stamp: int, u: Array, y: Array | None) -> None:
        """Run one estimator step; publish x(k|k), x(k+1|k) and, with a measurement, e_k."""
        # The model describes deviations from the operating point (model.u0, model.y0).
        guarded = self.guard.step(u - self.u0, None if y is None else y - self.y0)
        if guarded.message:
            self.get_logger().warn(f'sample {index}: {guarded.message}',
                                   throttle_duration_sec=WARN_EVERY_S)
        result, corrected = guarded.result, guarded.corrected
        if result is None:  # counted by the guard; there is no estimate to publish
            return
        names = self.model.state_names
        self.estimate_pub.publish(self.outgoing('estimate', names).fill(result.x_post, stamp))
        self.prediction_pub.publish(self.outgoing('prediction', names).fill(
            result.x_pred, sample_stamp_ns(index + 1, self.pairer.dt)))
        if corrected:
            self.innovation_pub.publish(self.outgoing('innovation', self.model.output_names)
                                        .fill(result.innovation, stamp))
        self.published(result, stamp, corrected)

    def outgoing(self, key: str, names: Sequence[str]) -> JointStateOut:
        """
        Return the reusable outgoing message of one output, built on its first use.

        The names are taken then: the model (and so every name) is fixed for the node's
        lifetime; runtime parameter changes touch noise and poles only.

        """
        outs: dict[str, JointStateOut] = self.__dict__.setdefault('_outgoing', {})
        out = outs.get(key)
        if out is None:
            out = outs[key] = JointStateOut(names)
        return out

    def published(self, result: Any, stamp: int, corrected: bool) -> None:
        """Publish what a subclass adds after each step (a hook; nothing by default)."""

    def diagnostic_values(self) -> dict[str, object]:
        """Extra key/values for /diagnostics."""
        return {}

    # -- inputs --------------------------------------------------------------------------
    def _on_input(self, msg: JointState) -> None:
        self._on_part('u', msg, self.model.input_names, 'rejected_input', 'plant/input')

    def _on_measurement(self, msg: JointState) -> None:
        self._on_part('y', msg, self.model.output_names, 'rejected_measurement',
                      'plant/measurement')

    def _on_part(self, part: str, msg: JointState, names: Sequence[str], counter: str,
                 topic: str) -> None:
        try:
            self._take(part, msg, names, counter, topic)
        except Exception as err:  # noqa: BLE001 - a callback must never end the node
            self.counts['callback_errors'] += 1
            self.get_logger().error(f'a message on {topic} could not be processed: '
                                    f'{type(err).__name__}: {err}',
                                    throttle_duration_sec=WARN_EVERY_S)

    def _take(self, part: str, msg: JointState, names: Sequence[str], counter: str,
              topic: str) -> None:
        try:
            values = vector_from_joint_state(msg, names)
            problem = self.guard.check_value(part, values)
            if problem:
                raise RejectedMessage(problem)
        except RejectedMessage as err:
            self.counts[counter] += 1
            self.get_logger().warn(f'dropped a message on {topic}: {err}',
                                   throttle_duration_sec=WARN_EVERY_S)
            return
        for sample in self.pairer.add(part, stamp_ns(msg.header.stamp), values):  # type: ignore
            self._process(sample)

    def _process(self, sample: PairedSample) -> None:
        if sample.restart:
            self.get_logger().warn('sample stamps jumped: restarting the estimator from the '
                                   'initial state')
            self.guard.reset()
        self.counts['missing_input'] += sample.u_held
        self.counts['missing_measurement'] += sample.y is None
        self.counts['samples'] += 1
        self.step(sample.index, sample.stamp_ns, sample.u, sample.y)

    # -- runtime changes -----------------------------------------------------------------
    def _check_update(self, parameters: list[Parameter]) -> SetParametersResult:
        merged = dict(self.params)
        for param in parameters:
            if param.name not in self.params:
                continue
            merged[param.name] = None if param.type_ == Parameter.Type.NOT_SET else param.value
        try:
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
        self.apply(candidate)
        changed = ', '.join(p.name for p in parameters)
        self.get_logger().info(f'{changed} changed; in effect from the next sample')

    # -- diagnostics ---------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        values: dict[str, object] = dict(self.counts)
        now = self.get_clock().now().nanoseconds
        rate = self.rate_meter.rate(self.counts['samples'], to_seconds(now))
        values['sample_rate_hz'] = f'{rate:.4g}'
        values['late'] = self.pairer.late
        values['restarts'] = self.pairer.restarts
        values.update(self.guard.counts)
        values['gate_nis'] = f'{self.guard.threshold:.4g}'
        values.update(self.diagnostic_values())
        rejected = self.counts['rejected_input'] + self.counts['rejected_measurement']
        guard = self.guard.counts
        problems = [text for count, text in (
            (rejected, f'{rejected} messages rejected'),
            (self.pairer.late, f'{self.pairer.late} late'),
            (guard['gated'], f'{guard["gated"]} measurements gated'),
            (guard['numerical_failures'], f'{guard["numerical_failures"]} numerical failures'),
            (guard['reinitializations'], f'{guard["reinitializations"]} re-initializations'),
            (self.counts['callback_errors'], f'{self.counts["callback_errors"]} callback '
                                             'errors'),
            (values.get('nis_consistent') is False, 'NIS mean outside its 95 % interval'))
            if count]
        level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
        text = ', '.join(problems) if problems else 'running'
        self.diagnostics_pub.publish(diagnostic_array(
            self.get_fully_qualified_name(), level, text, values, now))
