"""
observer node: Luenberger observer over plant/input and plant/measurement.

Poles from a Butterworth polynomial of the plant order with response time Tr (T = Tr/n), or
given explicitly as continuous-time poles; both are mapped to z = exp(s Ts). Publishes
~/estimate x(k|k) stamped with the measurement, ~/prediction x(k+1|k) stamped one Ts later
and ~/innovation (default names /observer/...). Numbers come from
sysid.estimators.luenberger.LuenbergerObserver (built by sysid.io.config.observer_from_params),
run by sysid.estimators.stamped.StampedEstimator. With ``sensors`` (or ``input_topic: ''``,
``publish_rate``) the fusion node runs instead (estimation_nodes.fusion_node): a gain per
sensor set by the same pole design, prediction over the real intervals, no covariance.
"""
from __future__ import annotations

from typing import Any, Sequence

from rclpy.node import Node

from estimation_nodes.estimator_node import EstimatorNode
from estimation_nodes.kalman import fusion_requested
from estimation_nodes.params import OBSERVER
from estimation_nodes.runner import run
from sysid.estimators.luenberger import LuenbergerObserver
from sysid.io.config import observer_from_params, poles_from_params

__all__ = ['ObserverNode', 'main', 'make_observer']


class ObserverNode(EstimatorNode):
    """The observer node."""

    specs = OBSERVER

    def __init__(self, argv: Sequence[str] = ()) -> None:
        super().__init__('observer', argv)

    def configured(self) -> None:
        assert self.model is not None
        poles = ', '.join(f'{z:.4g}' for z in poles_from_params(
            self.params, self.model.plant_order, self.model.dt or 0.0))
        self.get_logger().info(f'Luenberger observer on {self.model.n} states, '
                               f'discrete poles {poles}')

    def build(self, params: dict[str, Any]) -> LuenbergerObserver:
        return observer_from_params(params)

    def candidate_for(self, params: dict[str, Any]) -> Any:
        observer_from_params(params)  # the whole design must succeed with the new values
        assert self.model is not None
        return poles_from_params(params, self.model.plant_order, self.model.dt or 0.0)

    def apply(self, candidate: Any) -> None:
        self.estimator.set_poles(candidate)


def make_observer(argv: Sequence[str]) -> Node:
    """Build the observer node: fusing sensors (:func:`fusion_requested`), or on one topic."""
    if fusion_requested('observer'):
        from estimation_nodes.fusion_node import FusionNode
        return FusionNode(argv, node='observer')
    return ObserverNode(argv)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run estimation_nodes observer``."""
    return run('observer', make_observer, args)


if __name__ == '__main__':
    raise SystemExit(main())
