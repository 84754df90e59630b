"""
kalman node: discrete Kalman filter over plant/input and plant/measurement.

Publishes ~/estimate x(k|k) and ~/covariance P(k|k) stamped with the measurement,
~/prediction x(k+1|k) stamped one Ts later, ~/innovation e_k, and NIS with the message counts
on /diagnostics at 1 Hz (default names /kalman/...); the steps are timed by
sysid.estimators.stamped.StampedEstimator. Numbers come from sysid.estimators.kalman.KalmanFilter
(mode time_varying | steady_state) or sysid.estimators.ekf / ukf (mode ekf | ukf, on the
tank, tanks2, entry or linear models), built by sysid.io.nonlinear.estimator_from_params.
Model parameters in RUNTIME_MODEL may change at run time: the filter is rebuilt on the new
model and keeps its estimate and covariance (the adaptive loop of the rls node uses this).
"""
from __future__ import annotations

from typing import Any, Sequence, TYPE_CHECKING

from rclpy.node import Node

from estimation_nodes.conversions import covariance_names
from estimation_nodes.estimator_node import EstimatorNode
from estimation_nodes.params import KALMAN, RUNTIME_MODEL
from estimation_nodes.runner import run
from sysid.estimators.kalman import KalmanStep
from sysid.estimators.monitor import NisMonitor
from sysid.io.config import noise_from_params, NoiseCovariances
from sysid.io.nonlinear import estimator_from_params, plant_model_from_params

if TYPE_CHECKING:
    # The EKF and UKF load scipy.linalg: a linear filter's start-up does without them
    # (sysid.io.nonlinear imports them for modes ekf and ukf only).
    from sysid.estimators.ekf import ExtendedKalmanFilter
    from sysid.estimators.kalman import KalmanFilter
    from sysid.estimators.ukf import UnscentedKalmanFilter

    AnyFilter = KalmanFilter | ExtendedKalmanFilter | UnscentedKalmanFilter

__all__ = ['KalmanNode', 'fusion_requested', 'main', 'make_kalman']


# Any: the contract's Estimator.model is a LinearModel, the EKF's and UKF's a NonlinearModel.
class KalmanNode(EstimatorNode):
    """The kalman node."""

    specs = KALMAN
    outputs = ('estimate', 'prediction', 'innovation', 'covariance')

    def __init__(self, argv: Sequence[str] = ()) -> None:
        self.nis: NisMonitor | None = None
        self.covariance_labels: list[str] = []
        super().__init__('kalman', argv)

    def configured(self) -> None:
        assert self.model is not None
        self.nis = NisMonitor(self.model.p)
        self.covariance_labels = covariance_names(self.model.state_names)
        self.get_logger().info(
            f'{self.params["mode"]} Kalman filter ({self.params["model.type"]} model) on '
            f'{self.model.n} states '
            f'({", ".join(self.model.state_names[:4])}{", ..." if self.model.n > 4 else ""}), '
            f'Ts = {self.model.dt} s')

    def model_for(self, params: dict[str, Any]) -> Any:
        return plant_model_from_params(params)

    def build(self, params: dict[str, Any]) -> AnyFilter:
        return estimator_from_params(params)

    def candidate_for(self, params: dict[str, Any]) -> tuple[NoiseCovariances, bool]:
        assert self.model is not None
        noise = noise_from_params(params, self.model, require_r_definite=True)
        estimator_from_params(params)  # the whole filter must build with the new values
        model_changed = any(params.get(name) != self.params.get(name) for name in RUNTIME_MODEL)
        return noise, model_changed

    def apply(self, candidate: Any) -> None:
        noise, model_changed = candidate
        assert self.session is not None  # apply runs only on a configured node
        if model_changed:
            # A new model: rebuild on it from the running estimate and covariance.
            self.session.estimator = estimator_from_params(
                self.params, x0=self.estimator.x_prior, P0=self.estimator.P_prior)
        else:
            self.estimator.set_noise(noise.Q, noise.R)

    def published(self, result: Any, stamp: int, corrected: bool) -> None:
        assert self.model is not None and self.nis is not None
        step: KalmanStep = result
        self.send('covariance', self.covariance_labels, step.P_post.reshape(-1), stamp)
        if corrected:
            self.nis.add(step.nis)

    def diagnostic_values(self) -> dict[str, object]:
        return {} if self.nis is None else self.nis.summary()


def fusion_requested(name: str) -> bool:
    """
    Whether the node ``name`` fuses: ``sensors``, ``input_topic: ''`` or ``publish_rate`` > 0.

    The parameter overrides (params files, ``-p``) are those of the node's name and
    namespace, remaps included: a node of the same name made and destroyed first reads them.

    """
    probe = Node(name, start_parameter_services=False, enable_rosout=False)
    given = {key: param.value for key, param in probe._parameter_overrides.items()  # noqa: SLF001
             if key in ('sensors', 'input_topic', 'publish_rate')}
    probe.destroy_node()
    rate = given.get('publish_rate')
    sensors = given.get('sensors')  # 'null' (of a ros2 param dump) is unset
    return (isinstance(sensors, (list, tuple)) and len(sensors) > 0) or \
        given.get('input_topic') == '' or (isinstance(rate, (int, float)) and rate > 0)


def make_kalman(argv: Sequence[str]) -> Node:
    """
    Build the kalman node: fusing sensors, or on the one topic of today.

    The fusion node (estimation_nodes.fusion_node, modes time_varying, steady_state, ekf and
    ukf) runs for ``sensors``, ``input_topic: ''`` (no input) or ``publish_rate`` > 0
    (:func:`fusion_requested`); else the node of plant/input and plant/measurement.

    """
    if fusion_requested('kalman'):
        from estimation_nodes.fusion_node import FusionNode
        return FusionNode(argv)
    return KalmanNode(argv)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run estimation_nodes kalman``."""
    return run('kalman', make_kalman, args)


if __name__ == '__main__':
    raise SystemExit(main())
