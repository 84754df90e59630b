"""
kalman node: discrete Kalman filter over plant/input and plant/measurement.

Publishes ~/estimate x(k|k) and ~/covariance P(k|k) stamped with the measurement,
~/prediction x(k+1|k) stamped one Ts later, ~/innovation e_k, and NIS with the message counts
on /diagnostics at 1 Hz (default names /kalman/...). Numbers come from
sysid.estimators.kalman.KalmanFilter (built by sysid.io.config.kalman_from_params), run
by sysid.estimators.pairing.StampedEstimator.
"""
from __future__ import annotations

from typing import Any, Sequence

from estimation_nodes.conversions import covariance_message
from estimation_nodes.estimator_node import EstimatorNode
from estimation_nodes.params import KALMAN
from estimation_nodes.runner import run
from sysid.estimators.kalman import KalmanFilter, KalmanStep
from sysid.estimators.monitor import NisMonitor
from sysid.estimators.pairing import StampedSample
from sysid.io.config import kalman_from_params, noise_from_params, NoiseCovariances

__all__ = ['KalmanNode', 'main']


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

    def candidate_for(self, params: dict[str, Any]) -> NoiseCovariances:
        assert self.model is not None
        noise = noise_from_params(params, self.model, require_r_definite=True)
        kalman_from_params(params)  # the whole filter must build with the new values
        return noise

    def apply(self, candidate: Any) -> None:
        assert self.runner is not None
        self.runner.estimator.set_noise(candidate.Q, candidate.R)

    def published(self, result: Any, sample: StampedSample) -> None:
        assert self.model is not None and self.nis is not None
        step: KalmanStep = result
        self.pubs['covariance'].publish(covariance_message(
            self.model.state_names, step.P_post, sample.stamp_ns,
            str(self.params.get('frame_id') or '')))
        if sample.y is not None:
            self.nis.add(step.nis)

    def diagnostic_values(self) -> dict[str, object]:
        return {} if self.nis is None else self.nis.summary()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run estimation_nodes kalman``."""
    return run('kalman', KalmanNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
