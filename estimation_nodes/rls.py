"""
rls node: recursive ARX identification over plant/input and plant/measurement.

Publishes ``~/parameters`` (JointState, stamped like its measurement): names a1.. b1.. with
their values, each followed by NAME_std, and for a first-order model (order.na = order.nb
= 1) also T, K and dc_gain (K*T) with their _std. The numbers come from
sysid.estimators.rls (RecursiveLeastSquares with forgetting, or KalmanParameterTracker).
``forgetting`` changes at run time and keeps the estimate; ``order.*``, ``delay`` and the
tracker settings restart the identification.

Adaptive loop: with ``adapt.target`` set to a kalman node's name, every first-order model
that passes sysid.estimators.rls.AdaptationGate (confident, rate-limited, changed) is sent
to that node as model.T and model.K through its set_parameters_atomically service; the
kalman node rebuilds its filter on it and keeps its estimate.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState

from estimation_nodes.conversions import joint_state
from estimation_nodes.estimator_node import EstimatorNode
from estimation_nodes.params import RLS
from estimation_nodes.qos import DATA_QOS
from estimation_nodes.runner import run
from sysid.checks import as_positive
from sysid.estimators.rls import AdaptationGate, RlsStep
from sysid.io.nonlinear import rls_from_params

__all__ = ['RESTART', 'RlsNode', 'main', 'parameter_names', 'parameter_values']

#: Parameters whose change restarts the identification (forgetting and adapt.* do not).
RESTART = ('method', 'order.na', 'order.nb', 'delay', 'tracker.q', 'tracker.r', 'P0')


@dataclass(frozen=True)
class _Signals:
    """What EstimatorNode reads of a model: the names, Ts and sizes."""

    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    dt: float
    n: int
    m: int = 1
    p: int = 1

    def require_discrete(self, what: str) -> float:
        """Return Ts [s] (the ARX model is discrete)."""
        return self.dt


def parameter_names(estimator: Any) -> list[str]:
    """Names of ``~/parameters``: each ARX parameter and then T, K, dc_gain, with _std."""
    names = [n for name in estimator.names for n in (name, f'{name}_std')]
    if estimator.na == 1 and estimator.nb == 1:
        names += ['T', 'T_std', 'K', 'K_std', 'dc_gain', 'dc_gain_std']
    return names


def parameter_values(estimator: Any, step: RlsStep) -> list[float]:
    """Values of ``~/parameters`` in the order of :func:`parameter_names` (NaN: undefined)."""
    values = [v for pair in zip(step.x_post, step.std) for v in pair]
    if estimator.na == 1 and estimator.nb == 1:
        first = estimator.first_order(step.P_post)
        values += [float('nan')] * 6 if first is None else \
            [first.T, first.T_std, first.K, first.K_std, first.dc_gain, first.dc_gain_std]
    return [float(v) for v in values]


class RlsNode(EstimatorNode):
    """The rls node."""

    specs = RLS

    def __init__(self, argv: Sequence[str] = ()) -> None:
        super().__init__('rls', argv)
        self.parameters_pub = self.create_publisher(JointState, '~/parameters', DATA_QOS)
        self.gate = self._gate(self.params)
        target = str(self.params.get('adapt.target') or '')
        self.client = AsyncParameterClient(self, target) if target else None
        self.pushed = 0
        self.get_logger().info(
            f'{self.params["method"]} ARX({self.estimator.na}, {self.estimator.nb}) with delay '
            f'{self.estimator.delay} samples, Ts = {self.model.dt} s'
            + (f'; adapting {target}' if target else ''))

    @staticmethod
    def _gate(params: dict[str, Any]) -> AdaptationGate:
        return AdaptationGate(params.get('adapt.max_rel_std'), params.get('adapt.min_interval'),
                              params.get('adapt.min_change'), params.get('adapt.min_updates'))

    def model_for(self, params: dict[str, Any]) -> Any:
        estimator = rls_from_params(params)
        return _Signals(estimator.names, (str(params['input_name']),),
                        (str(params['output_name']),), as_positive('Ts', params['Ts'], 's'),
                        len(estimator.names))

    def build(self, params: dict[str, Any]) -> Any:
        return rls_from_params(params)

    def candidate_for(self, params: dict[str, Any]) -> Any:
        restart = any(params.get(k) != self.params.get(k) for k in RESTART)
        regate = any(params.get(k) != self.params.get(k) for k in params
                     if k.startswith('adapt.'))
        return params, restart, rls_from_params(params), self._gate(params) if regate else None

    def apply(self, candidate: Any) -> None:
        params, restart, fresh, gate = candidate
        assert self.session is not None  # apply runs only on a configured node
        if restart:
            self.session.estimator = fresh
            self.model = self.model_for(params)
        elif hasattr(self.estimator, 'set_forgetting'):
            self.estimator.set_forgetting(params['forgetting'])
        if gate is not None:  # new gate settings; its rate limit starts again
            self.gate = gate

    def published(self, result: Any, stamp: int, corrected: bool) -> None:
        est = self.estimator
        self.parameters_pub.publish(joint_state(
            parameter_names(est), np.array(parameter_values(est, result)), stamp))
        if self.client is None or not result.updated:
            return
        first = self.gate.offer(est.first_order(result.P_post), est.updates, stamp * 1e-9)
        if first is None:
            return
        if not self.client.services_are_ready():
            self.throttle.warning('no target', f'{self.params["adapt.target"]} has no parameter '
                                  'services; model not sent')
            return
        future = self.client.set_parameters_atomically(
            [Parameter('model.T', value=first.T), Parameter('model.K', value=first.K)])
        future.add_done_callback(lambda fut, f=first: self._sent(fut, f))

    def _sent(self, future: Any, first: Any) -> None:
        response = future.result()
        result = getattr(response, 'result', None)
        if result is not None and result.successful:
            self.pushed += 1
            self.get_logger().info(f'sent T = {first.T:.4g} s (std {first.T_std:.2g}), '
                                   f'K = {first.K:.4g} (std {first.K_std:.2g}) to '
                                   f'{self.params["adapt.target"]}')
        else:
            reason = getattr(result, 'reason', 'no response')
            self.get_logger().warning(f'{self.params["adapt.target"]} refused the model: {reason}')

    def diagnostic_values(self) -> dict[str, object]:
        return {'models_sent': self.pushed, 'updates': self.estimator.updates}


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run estimation_nodes rls``."""
    return run('rls', RlsNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
