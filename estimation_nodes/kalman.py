"""
kalman node: discrete Kalman filter over plant/input and plant/measurement.

Publishes ~/estimate x(k|k) and ~/covariance P(k|k) stamped with the measurement,
~/prediction x(k+1|k) stamped one Ts later, ~/innovation e_k, and NIS with the message counts
on /diagnostics at 1 Hz (default names /kalman/...). Numbers come from
sysid.kalman.KalmanFilter run by sysid.stamps.StampedEstimator.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from estimation_nodes.conversions import covariance_message
from estimation_nodes.estimator_node import EstimatorNode
from estimation_nodes.params import KALMAN
from estimation_nodes.runner import run
from sysid.checks import as_matrix
from sysid.config import initial_state, model_from_params, noise_from_params
from sysid.kalman import KalmanFilter
from sysid.monitor import NisMonitor
from sysid.stamps import StampedSample

__all__ = ['KalmanNode', 'main']


def kalman_from_params(params: dict[str, Any]) -> KalmanFilter:
    """Build the filter the node runs from its parameters (also used by the tests)."""
    model = model_from_params(params)
    noise = noise_from_params(params, model, require_r_definite=True)
    p0 = params.get('P0')
    p0_matrix = None if p0 is None or np.size(p0) == 0 else \
        as_matrix('P0', p0, rows=model.n, cols=model.n)
    return KalmanFilter(model, noise.Q, noise.R, x0=initial_state(params, model),
                        P0=p0_matrix, mode=str(params.get('mode') or 'time_varying'))


class KalmanNode(EstimatorNode):
    """The kalman node."""

    specs = KALMAN
    outputs = ('estimate', 'prediction', 'innovation', 'covariance')

    def __init__(self, argv: Sequence[str] = ()) -> None:
        self.nis: NisMonitor | None = None
        super().__init__('kalman', argv)

    def configured(self) -> None:
        assert self.model is not None
        self.nis = NisMonitor(self.model.p)
        self.get_logger().info(
            f'{self.params["mode"]} Kalman filter on {self.model.n} states '
            f'({", ".join(self.model.state_names[:4])}{", ..." if self.model.n > 4 else ""}), '
            f'Ts = {self.model.dt} s')

    def build(self, params: dict[str, Any]) -> KalmanFilter:
        return kalman_from_params(params)

    def candidate_for(self, params: dict[str, Any]) -> Any:
        noise = noise_from_params(params, self.model, require_r_definite=True)
        kalman_from_params(params)  # the whole filter must build with the new values
        return noise

    def apply(self, candidate: Any) -> None:
        assert self.runner is not None
        self.runner.estimator.set_noise(candidate.Q, candidate.R)

    def published(self, result: Any, sample: StampedSample) -> None:
        assert self.model is not None and self.nis is not None
        self.pubs['covariance'].publish(covariance_message(
            self.model.state_names, result.P_post, sample.stamp_ns,
            str(self.params.get('frame_id') or '')))
        if sample.y is not None:
            self.nis.add(result.nis)

    def diagnostic_values(self) -> dict[str, object]:
        return {} if self.nis is None else self.nis.summary()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run estimation_nodes kalman``."""
    return run('kalman', KalmanNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
