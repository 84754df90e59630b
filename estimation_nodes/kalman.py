"""
kalman node: discrete Kalman filter over plant/input and plant/measurement.

Publishes kalman/estimate x(k|k) and kalman/covariance P(k|k) stamped with sample k,
kalman/prediction x(k+1|k) stamped with sample k+1, kalman/innovation e_k, and NIS with the
message counts on /diagnostics at 1 Hz. Numbers come from sysid.estimators.kalman.KalmanFilter,
built by sysid.io.config.kalman_from_params.
"""
from __future__ import annotations

from typing import Any, Sequence

from sensor_msgs.msg import JointState

from estimation_nodes.conversions import covariance_names
from estimation_nodes.estimator_node import EstimatorNode
from estimation_nodes.params import KALMAN
from estimation_nodes.qos import DATA_QOS
from estimation_nodes.runner import run
from sysid.estimators.kalman import KalmanFilter, KalmanStep
from sysid.estimators.monitor import NisMonitor
from sysid.io.config import kalman_from_params, noise_from_params, NoiseCovariances

__all__ = ['KalmanNode', 'main']


class KalmanNode(EstimatorNode[KalmanFilter]):
    """The kalman node."""

    specs = KALMAN

    def __init__(self) -> None:
        super().__init__('kalman')
        self.nis = NisMonitor(self.model.p)
        self.covariance_pub = self.create_publisher(JointState, 'kalman/covariance', DATA_QOS)
        self.get_logger().info(
            f'{self.params["mode"]} Kalman filter on {self.model.n} states '
            f'({", ".join(self.model.state_names[:4])}{", ..." if self.model.n > 4 else ""}), '
            f'Ts = {self.model.dt} s')

    def build(self, params: dict[str, Any]) -> KalmanFilter:
        return kalman_from_params(params)

    def candidate_for(self, params: dict[str, Any]) -> NoiseCovariances:
        noise = noise_from_params(params, self.model, require_r_definite=True)
        kalman_from_params(params)  # the whole filter must build with the new values
        return noise

    def apply(self, candidate: Any) -> None:
        self.estimator.set_noise(candidate.Q, candidate.R)

    def published(self, result: Any, stamp: int, corrected: bool) -> None:
        step: KalmanStep = result
        out = self.__dict__.get('_outgoing', {}).get('covariance') or \
            self.outgoing('covariance', covariance_names(self.model.state_names))
        self.covariance_pub.publish(out.fill(step.P_post, stamp))
        if corrected:
            self.nis.add(step.nis)

    def diagnostic_values(self) -> dict[str, object]:
        return self.nis.summary()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run estimation_nodes kalman``."""
    return run('kalman', KalmanNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
