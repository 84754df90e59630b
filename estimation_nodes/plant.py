"""
plant node: simulates the configured discrete model and publishes its signals.

Each sample k, stamped with the start time plus k*Ts (ROS time of the node's clock, so sim
time under use_sim_time; the start is the first sample's clock time), publishes plant/input
u_k, plant/measurement y_k = C x_k + D u_k + v_k and plant/state x_k, then advances the
state. Runs stay reproducible relative to their start. The input comes from
the built-in excitation or, with excitation.type = topic, from the last plant/command.
Numbers come from sysid.sim.plant.PlantSimulator (linear models) or
sysid.sim.nonlinear.NonlinearPlantSimulator (tank, tanks2, entry) and sysid.sim.excitation.
The model parameters in RUNTIME_MODEL (fopdt T and K, the nonlinear parameter values) may
change at run time: the state carries on under the new model.
"""
from __future__ import annotations

from dataclasses import dataclass
import heapq
import time
from typing import Any, Sequence

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from estimation_nodes.conversions import joint_state, RejectedMessage, vector_from_joint_state
from estimation_nodes.delivery import AckTracker
from estimation_nodes.estimator_node import WARN_EVERY_S
from estimation_nodes.params import (
    check_overrides,
    declare_all,
    params_files_from_args,
    PLANT,
    plant_sensor_specs,
    RUNTIME_MODEL,
)
from estimation_nodes.qos import DATA_QOS, INPUT_QOS, overriding
from estimation_nodes.runner import run
from estimation_nodes.throttle import Throttle
from sysid.checks import as_count, as_nonnegative, as_positive
from sysid.errors import ConfigError, SysidError
from sysid.io.config import excitation_from_params, noise_from_params, operating_point
from sysid.io.nonlinear import plant_model_from_params, simulator_from_params
from sysid.timebase import sample_stamp_ns

__all__ = ['MAX_SAMPLE_WAIT_S', 'PlantNode', 'main']

#: Longest wall-clock time one sample may take [s]: a day (real_time_factor 1e-300 waited
#: forever in silence).
MAX_SAMPLE_WAIT_S = 86400.0

MAX_SAMPLES_PER_TICK = 50


class PlantNode(Node):
    """The plant node."""

    def __init__(self, argv: Sequence[str] = ()) -> None:
        super().__init__('plant')
        files = params_files_from_args(argv, self.get_fully_qualified_name())
        self.params = declare_all(self, PLANT)
        names = _sensor_names(self.params.get('sensors') or ())
        sensor_params = tuple(spec for name in names for spec in plant_sensor_specs(name))
        self.params.update(declare_all(self, sensor_params))
        self.throttle = Throttle(WARN_EVERY_S, self.get_logger())
        self.model = plant_model_from_params(self.params)
        self.simulator = simulator_from_params(self.params, self.model, self._count('seed'))
        self.u0, self.y0 = operating_point(self.params, self.model)
        self.dt = self.model.require_discrete('the plant')
        self.excitation = excitation_from_params(self.params, self.dt, self.model.m)
        self.rate = as_positive('real_time_factor', self.params.get('real_time_factor'))
        if self.dt / self.rate > MAX_SAMPLE_WAIT_S:
            raise ConfigError(
                f'real_time_factor {self.rate:g} makes one sample (Ts = {self.dt:g} s) take '
                f'{self.dt / self.rate:.3g} s of wall-clock time, more than a day; raise it')
        self.samples = self._count('samples')
        end = None if self.excitation is None else self.excitation.ends_after
        if end is not None and not 0 < self.samples <= end:
            self.samples = end  # a played file with at_end stop ends the run there
        self.wait_for = self._count('wait_for_subscribers')
        self.wait_for_state = self._count('wait_for_state_subscribers')
        self.command = np.full(self.model.m, float(self.params.get('excitation.level') or 0.0))
        self.index = 0
        self.finished = False
        self.started_at: float | None = None
        self.start_ns = 0
        self.frame_id = str(self.params.get('frame_id') or '')
        self.input_pub, self.measurement_pub, self.state_pub = (
            self.create_publisher(JointState, topic, DATA_QOS,
                                  qos_overriding_options=overriding())
            for topic in ('plant/input', 'plant/measurement', 'plant/state'))
        self.acks = AckTracker((self.input_pub, self.measurement_pub, self.state_pub))
        self.sensors = [self._sensor(name) for name in names]
        self._delayed: list[tuple[float, int, Any, JointState]] = []  # a heap by release
        self.ack_timeout = as_nonnegative('ack_timeout', self.params.get('ack_timeout'), 's')
        if self.excitation is None:
            self.create_subscription(JointState, 'plant/command', self._on_command, INPUT_QOS,
                                     qos_overriding_options=overriding())
        check_overrides(self, PLANT + sensor_params, files)
        self.add_on_set_parameters_callback(self._check_noise)
        period = self.dt / self.rate
        self.timer = self.create_timer(min(period, 0.1), self._tick)
        self.get_logger().info(
            f'simulating {self.model.n} states at Ts = {self.model.dt} s, '
            f'{self.rate:g}x real time, '
            f'{self.samples or "unlimited"} samples, input: {self.params["excitation.type"]}')

    def _sensor(self, name: str) -> _PlantSensor:
        """Make the publisher and settings of one sensor of ``sensors``."""
        outputs = list(self.params.get(f'sensors.{name}.outputs') or self.model.output_names)
        unknown = [out for out in outputs if out not in self.model.output_names]
        if unknown:
            raise ConfigError(f'sensors.{name}.outputs: {unknown[0]!r} is no model output; '
                              f'the outputs are {", ".join(self.model.output_names)}')
        rows = [self.model.output_names.index(out) for out in outputs]
        publisher = self.create_publisher(JointState, str(self.params[f'sensors.{name}.topic']),
                                          DATA_QOS, qos_overriding_options=overriding())
        return _PlantSensor(outputs, rows, self._count(f'sensors.{name}.every'),
                            float(self.params[f'sensors.{name}.delay']), publisher)

    def _count(self, name: str) -> int:
        return as_count(name, self.params.get(name))

    def _on_command(self, msg: JointState) -> None:
        try:
            self.command = vector_from_joint_state(msg, self.model.input_names)
        except RejectedMessage as err:
            self.throttle.warning('dropped plant/command',
                                  f'dropped a message on plant/command: {err}')

    def _check_noise(self, parameters: list[Parameter]) -> SetParametersResult:
        merged = dict(self.params)
        merged.update({p.name: p.value for p in parameters if p.name in self.params})
        changed = [n for n in RUNTIME_MODEL if merged.get(n) != self.params.get(n)]
        try:
            noise = noise_from_params(merged, self.model,  # type: ignore[arg-type]
                                      require_r_definite=False)
            model = plant_model_from_params(merged) if changed else None
            if model is not None:
                self.simulator.set_model(model)  # type: ignore[arg-type]
        except SysidError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.params = merged
        self.simulator.set_noise(noise.Q, noise.R)
        if model is not None:
            self.model = model
            self.get_logger().info(f'plant model changed at sample {self.index}: '
                                   f'{", ".join(changed)}')
        return SetParametersResult(successful=True)

    def _subscribers_ready(self) -> bool:
        # With sensors, their topics are the measurements an estimator fuses (it need not
        # hear plant/measurement); one that matched plant/input may not have matched every
        # sensor topic yet, and would miss its first samples.
        measured = [sensor.pub for sensor in self.sensors] or [self.measurement_pub]
        return self.state_pub.get_subscription_count() >= self.wait_for_state and \
            all(pub.get_subscription_count() >= self.wait_for
                for pub in (self.input_pub, *measured))

    def _tick(self) -> None:
        if self.started_at is None:
            now = self.get_clock().now().nanoseconds
            if not self._subscribers_ready() or now == 0:  # 0: no /clock yet (use_sim_time)
                return
            self.started_at = time.monotonic()
            self.start_ns = now
        self._release_delayed()
        due = int((time.monotonic() - self.started_at) * self.rate / self.dt) + 1
        for _ in range(min(due - self.index, MAX_SAMPLES_PER_TICK)):
            if self.samples and self.index >= self.samples:
                self._finish()
                return
            self._publish_sample()

    def _publish_sample(self) -> None:
        u = self.command if self.excitation is None else self.excitation.value(self.index)
        # The model runs on deviations; the published input and output are absolute.
        x, y = self.simulator.step(u - self.u0)
        y = y + self.y0
        stamp = self.start_ns + sample_stamp_ns(self.index, self.dt)
        frame = self.frame_id
        self.input_pub.publish(joint_state(self.model.input_names, u, stamp, frame))
        self.measurement_pub.publish(joint_state(self.model.output_names, y, stamp, frame))
        self.state_pub.publish(joint_state(self.model.state_names, x, stamp, frame))
        for sensor in self.sensors:
            if self.index % sensor.every == 0:
                msg = joint_state(sensor.outputs, y[sensor.rows], stamp, frame)
                if sensor.delay > 0.0:  # stamped now, sent delay simulated seconds later
                    release = time.monotonic() + sensor.delay / self.rate
                    heapq.heappush(self._delayed, (release, self.index, sensor.pub, msg))
                else:
                    sensor.pub.publish(msg)
        self.acks.sent()
        self.index += 1

    def _release_delayed(self, everything: bool = False) -> None:
        """Publish the delayed sensor messages that are due (all of them at the end)."""
        now = time.monotonic()
        while self._delayed and (everything or self._delayed[0][0] <= now):
            _, _, publisher, msg = heapq.heappop(self._delayed)
            publisher.publish(msg)

    def _finish(self) -> None:
        self.timer.cancel()
        self._release_delayed(everything=True)
        missing = self.acks.finish(self.ack_timeout)
        log = self.get_logger().warning if missing else self.get_logger().info
        log(self.acks.report('samples', missing, self.ack_timeout) + '; done')
        self.finished = True


def _sensor_names(names: Sequence[str]) -> list[str]:
    if not names:
        return []
    from sysid.estimators.fusion import check_sensor_names  # only a plant with sensors
    return check_sensor_names(names)


@dataclass(frozen=True)
class _PlantSensor:
    """One sensor of the plant: its outputs, rows of y, every how many samples, delay [s]."""

    outputs: list[str]
    rows: list[int]
    every: int
    delay: float
    pub: Any


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run estimation_nodes plant``."""
    return run('plant', PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
