"""
Parameter tables of the nodes: each parameter declared once, with its description.

Numbers are declared with dynamic typing, so that ``Ts: 1`` and ``Ts: 1.0`` both work; the
checks live in ``sysid.io.config`` and the sysid constructors, which name the parameter in
their one-line errors. Parameters that cannot change at run time are read-only.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Iterable

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from sysid.errors import ConfigError

__all__ = ['EXCITATION', 'KALMAN', 'MODEL', 'NOISE', 'OBSERVER', 'PLANT', 'RECORD', 'REPLAY',
           'RLS', 'RUNTIME_MODEL', 'Spec', 'declare_all', 'parameter_values']


@dataclass(frozen=True)
class Spec:
    """One parameter: name, default (None: unset), description with units, read-only."""

    name: str
    default: Any
    description: str
    read_only: bool = True


MODEL = (
    Spec('Ts', 0.1, 'sample period [s], > 0'),
    Spec('model.type', 'state_space', 'state_space | fopdt | tank | tanks2 | entry '
         '(nonlinear: tank, tanks2, a user entry point)'),
    Spec('model.continuous', True, 'true: A, B, C, D are continuous-time and are '
         'ZOH-discretized at Ts; false: they are already discrete at Ts'),
    Spec('model.A', None, 'state matrix, n*n numbers row-major'),
    Spec('model.B', None, 'input matrix, n*m numbers row-major'),
    Spec('model.C', None, 'output matrix, p*n numbers row-major'),
    Spec('model.D', None, 'feed-through matrix, p*m numbers row-major (default zeros)'),
    Spec('model.G', None, 'discrete process-noise input matrix, n*g row-major '
         '(default identity)'),
    Spec('model.input_delay', 0.0, 'input delay [s], a multiple of Ts; becomes delay states'),
    Spec('model.T', None, 'fopdt: time constant T [s] of dx/dt = -x/T + K u(t - tau)'),
    Spec('model.K', None, 'fopdt: input gain K (DC gain is K*T)'),
    Spec('model.tau', None, 'fopdt: input delay tau [s]'),
    Spec('model.entry_point', None, 'entry: the model factory "module:function" (imported, '
         'never evaluated)'),
    Spec('model.parameter_names', None, 'tank | tanks2 | entry: names of the physical '
         'parameters (tank: area, k_pump, k_valve, height, offset; tanks2: area1, area2, '
         'k_pump, k_valve1, k_valve2, height, offset)'),
    Spec('model.parameter_values', None, 'tank | tanks2 | entry: their values, same order'),
    Spec('model.substeps', None, 'tank | tanks2 | entry: RK4 steps per Ts (default 10)'),
    Spec('model.state_names', None, 'names of the n states (JointState names)'),
    Spec('model.input_names', None, 'names of the m inputs'),
    Spec('model.output_names', None, 'names of the p outputs'),
)

NOISE = (
    Spec('noise.Q', None, 'process-noise covariance (through G), g*g row-major, PSD', False),
    Spec('noise.R', None, 'measurement-noise covariance, p*p row-major', False),
)

EXCITATION = (
    Spec('excitation.type', 'updown', 'constant | step | prbs | chirp | updown | topic '
         '(topic: follow plant/command)'),
    Spec('excitation.level', 0.0, 'base input level [input units]'),
    Spec('excitation.amplitude', 1.0, 'step height, PRBS/up-down swing or chirp amplitude'),
    Spec('excitation.step_time', 0.0, 'step: time of the step [s]'),
    Spec('excitation.period', 1.0, 'prbs: bit hold time [s]; updown: time at each level [s]'),
    Spec('excitation.f0', 0.01, 'chirp: start frequency [Hz]'),
    Spec('excitation.f1', 1.0, 'chirp: end frequency [Hz]'),
    Spec('excitation.sweep_time', 100.0, 'chirp: sweep duration [s]'),
    Spec('excitation.seed', 0, 'prbs: seed of the bit sequence'),
)

#: Model parameters that plant and kalman accept at run time (same number of states).
RUNTIME_MODEL = ('model.T', 'model.K', 'model.parameter_values')


def _runtime_model(specs: tuple[Spec, ...]) -> tuple[Spec, ...]:
    return tuple(replace(spec, read_only=False) if spec.name in RUNTIME_MODEL else spec
                 for spec in specs)


PLANT = _runtime_model(MODEL) + NOISE + EXCITATION + (
    Spec('x0', None, 'initial state (n numbers, or the plant states only)'),
    Spec('seed', 0, 'seed of the process and measurement noise'),
    Spec('real_time_factor', 1.0, 'simulated seconds per wall-clock second, > 0'),
    Spec('samples', 0, 'stop after this many samples (0: run until stopped)'),
    Spec('wait_for_subscribers', 0, 'start only when plant/input and plant/measurement '
         'have at least this many subscribers each'),
    Spec('wait_for_state_subscribers', 0, 'start only when plant/state has at least this '
         'many subscribers (a recorder, an evaluation)'),
)

KALMAN = _runtime_model(MODEL) + NOISE + (
    Spec('mode', 'time_varying', 'time_varying (propagates P) | steady_state (fixed gain) | '
         'ekf (extended) | ukf (unscented); ekf and ukf run any model, the other two linear '
         'ones only'),
    Spec('ukf.alpha', 1e-3, 'ukf: sigma-point spread alpha, 0 < alpha <= 1'),
    Spec('ukf.beta', 2.0, 'ukf: prior knowledge beta (2: Gaussian), >= 0'),
    Spec('ukf.kappa', 0.0, 'ukf: secondary scaling kappa, n + kappa > 0'),
    Spec('x0', None, 'initial estimate x(0|-1) (default zeros)'),
    Spec('P0', None, 'initial covariance P(0|-1), n*n row-major (default identity)'),
)

OBSERVER = MODEL + (
    Spec('design', 'butterworth', 'butterworth (order = plant order, response time Tr) | '
         'poles (poles_real, poles_imag)'),
    Spec('Tr', 2.0, 'butterworth: response time [s]; T = Tr/n', False),
    Spec('poles_real', None, 'poles design: real parts of the continuous-time poles [1/s]',
         False),
    Spec('poles_imag', None, 'poles design: imaginary parts (empty: all real) [rad/s]', False),
    Spec('x0', None, 'initial estimate (default zeros)'),
)

RLS = (
    Spec('Ts', 0.1, 'sample period [s], > 0'),
    Spec('input_name', 'u', 'name of the input in plant/input'),
    Spec('output_name', 'y', 'name of the output in plant/measurement'),
    Spec('method', 'rls', 'rls (least squares with forgetting) | kalman (random-walk '
         'parameters)'),
    Spec('order.na', 1, 'ARX poles a1..a_na (1 with nb = 1: also T, K, DC gain)', False),
    Spec('order.nb', 1, 'ARX input taps b1..b_nb', False),
    Spec('delay', 0, 'input delay [samples] beyond the hold (tau = delay * Ts)', False),
    Spec('forgetting', 0.99, 'rls: forgetting factor lambda in (0, 1]; memory about '
         '1/(1 - lambda) samples', False),
    Spec('tracker.q', 1e-8, 'kalman: random-walk variance per sample of each parameter',
         False),
    Spec('tracker.r', 1e-2, 'kalman: equation-error variance [output units^2]', False),
    Spec('P0', None, 'initial parameter covariance scale (rls default 1e4, kalman 1e2)',
         False),
    Spec('adapt.target', '', 'name of a kalman node to retune (empty: no adaptive loop)'),
    Spec('adapt.max_rel_std', 0.02, 'send a model only when std(T)/T and std(K)/K are '
         'below this', False),
    Spec('adapt.min_interval', 5.0, 'at most one model per this much sample time [s]', False),
    Spec('adapt.min_change', 0.02, 'send only when T or K changed by more than this '
         '(relative) since the last model sent', False),
    Spec('adapt.min_updates', 100, 'updates before the first model is sent', False),
)

RECORD = (
    Spec('topics', ['plant/input', 'plant/measurement', 'plant/state'],
         'topics to record; relative names resolve in the node namespace'),
    Spec('output', '', 'bag folder to create (empty: bag_YYYYmmdd_HHMMSS in the current '
         'directory); never overwritten'),
    Spec('max_duration', 0.0, 'stop after this many seconds of recording [s], counted from '
         'the first subscription; 0: no limit'),
    Spec('max_messages', 0, 'stop after this many messages (all topics together); 0: no '
         'limit'),
    Spec('flush_period', 1.0, 'how often the open MCAP chunk is closed and flushed to disk '
         '[s]; a SIGKILL loses at most this much'),
)

REPLAY = (
    Spec('bag', '', 'bag to play: rosbag2 folder or .mcap file (required)'),
    Spec('topics', None, 'topics to play (recorded names); unset: every topic whose type is '
         'importable in this ROS install'),
    Spec('rate', 1.0, 'timing factor: 2.0 plays twice as fast'),
    Spec('clock', False, 'also publish rosgraph_msgs/Clock on /clock with the recorded log '
         'time'),
    Spec('wait_for_subscribers', 0, 'before playing, wait until every played topic has at '
         'least this many subscriptions'),
    Spec('wait_timeout', 30.0, 'how long to wait for the subscribers [s]'),
)


def declare_all(node: Node, specs: Iterable[Spec]) -> dict[str, Any]:
    """
    Declare every parameter of the table and return the values by name.

    Raises ConfigError for a parameter the params file sets that the node does not have
    (a typo would otherwise be ignored silently).

    """
    specs = tuple(specs)
    for spec in specs:
        descriptor = ParameterDescriptor(description=spec.description,
                                         read_only=spec.read_only, dynamic_typing=True)
        node.declare_parameter(spec.name, spec.default, descriptor)
    known = {spec.name for spec in specs} | {'use_sim_time'}
    # rclpy keeps overrides for undeclared names without a word; only this private map has them.
    unknown = sorted(set(node._parameter_overrides) - known)  # noqa: SLF001
    if unknown:
        raise ConfigError(f'unknown parameter {unknown[0]!r} for node {node.get_name()!r} '
                          f'(misspelled?); its parameters are: {", ".join(sorted(known))}')
    return parameter_values(node, (spec.name for spec in specs))


def parameter_values(node: Node, names: Iterable[str]) -> dict[str, Any]:
    """Return the current values of the named parameters (None for unset ones)."""
    values = {}
    for name in names:
        param = node.get_parameter(name)
        values[name] = None if param.type_ == Parameter.Type.NOT_SET else param.value
    return values
