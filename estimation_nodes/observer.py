"""
observer node: Luenberger observer over plant/input and plant/measurement.

Poles from a Butterworth polynomial of the plant order with response time Tr (T = Tr/n), or
given explicitly as continuous-time poles; both are mapped to z = exp(s Ts). Publishes
~/estimate x(k|k) stamped with the measurement, ~/prediction x(k+1|k) stamped one Ts later
and ~/innovation (default names /observer/...). Numbers come from
sysid.observers.LuenbergerObserver run by sysid.stamps.StampedEstimator.
"""
from __future__ import annotations

from typing import Any, Sequence

from numpy.typing import NDArray

from estimation_nodes.estimator_node import EstimatorNode
from estimation_nodes.params import OBSERVER
from estimation_nodes.runner import run
from sysid.config import initial_state, model_from_params
from sysid.observers import LuenbergerObserver, observer_poles

__all__ = ['ObserverNode', 'main', 'observer_from_params', 'poles_from_params']


def poles_from_params(params: dict[str, Any], order: int, dt: float) -> NDArray[Any]:
    """Discrete observer poles from the design parameters."""
    return observer_poles(design=str(params.get('design') or 'butterworth'), dt=dt,
                          order=order, Tr=params.get('Tr'),
                          poles_real=params.get('poles_real') or (),
                          poles_imag=params.get('poles_imag') or ())


def observer_from_params(params: dict[str, Any]) -> LuenbergerObserver:
    """Build the observer the node runs from its parameters (also used by the tests)."""
    model = model_from_params(params)
    poles = poles_from_params(params, model.plant_order, model.dt or 0.0)
    return LuenbergerObserver(model, poles, x0=initial_state(params, model))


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
        assert self.runner is not None
        self.runner.estimator.set_poles(candidate)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run estimation_nodes observer``."""
    return run('observer', ObserverNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
