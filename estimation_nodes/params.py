"""
Parameter tables of the nodes: each parameter declared once, with its type and description.

Types are fixed (no dynamic typing): ``ros2 param set /kalman noise.R 0.02`` (a number where
a list is declared) is refused with rclpy's reason. One conversion is made, because YAML
and the command line cannot tell 1 from 1.0: an integer (or a list of integers) given for
a double (or a list of doubles) parameter is taken as that double, at start and at run
time, so ``Ts: 1`` works. Bounds that a range can say are in the descriptor
(FloatingPointRange / IntegerRange) and rclpy enforces them; the checks that need more
(shapes, definiteness) live in sysid, which names the parameter in its one-line errors.
Parameters that cannot change at run time are read-only. Unset optional parameters stay
NOT_SET; ``null`` or ``~`` for them in a params file (what ``ros2 param dump`` writes for
an unset parameter) leaves them unset.

``ros2 param load NODE dump.yaml`` of the node's own dump restores it. ros2param sends every
value of the file as text re-read in YAML 1.1 (``_from_ros2cli``): a double (list) may
arrive as the text of its numbers ('1e-06', '[0.0001, 0.0, 0.0, 1e-07]') and is taken as
that double (list); an unset parameter arrives as 'None' and stays unset. Parameters sent
with the value they already have are taken without a change, read-only ones too, so the
whole dump loads; a read-only parameter given a new value is still refused.

Params files: a section that names this node (``kalman:``, ``/kalman:``) may only hold the
node's parameters; keys of wildcard sections (``/**:``) that the node does not use are
ignored with one info line, so one shared file serves plant, kalman and observer. A params
file of which no section applies to the node is an error naming the node and the sections.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import math
import re
from typing import Any, Iterable, Sequence

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from sysid.errors import ConfigError, SysidError
from sysid.io.config import parameters_section, read_params_document
from sysid.userfiles import parse_yaml

__all__ = ['COMMON_ESTIMATOR', 'EXCITATION', 'KALMAN', 'MODEL', 'NOISE', 'OBSERVER', 'PLANT',
           'ParamsFiles', 'RECORD', 'REPLAY', 'RLS', 'RUNTIME_MODEL', 'SENSORS', 'Spec',
           'check_overrides', 'check_types', 'declare_all', 'parameter_values',
           'params_files_from_args', 'plant_sensor_specs', 'PLANT_SENSORS', 'sensor_specs',
           'widen_integers']

INF = math.inf
INT_MAX = 2**31 - 1
T = Parameter.Type


@dataclass(frozen=True)
class Spec:
    """
    One parameter: name, default, description with units, read-only, type and range.

    ``kind`` is the type when the default is None (unset); ``low``/``high`` give a range
    (FloatingPointRange or IntegerRange) for a number.

    """

    name: str
    default: Any
    description: str
    read_only: bool = True
    kind: Parameter.Type | None = None
    low: float | None = None
    high: float | None = None

    @property
    def type(self) -> Parameter.Type:
        """The declared type."""
        return self.kind or Parameter.Type.from_parameter_value(self.default)

    def descriptor(self) -> ParameterDescriptor:
        """Build the descriptor: type, description, read-only and range."""
        descriptor = ParameterDescriptor(description=self.description,
                                         read_only=self.read_only, type=self.type.value)
        if self.default is None:
            # rclpy answers get_parameters for no name at all once one statically typed
            # parameter is unset (so `ros2 param dump` would print nothing); an unset
            # parameter is declared with dynamic typing and its type kept by check_types.
            descriptor.type = T.NOT_SET.value
            descriptor.dynamic_typing = True
        if self.low is not None and self.type == T.DOUBLE:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(self.low), to_value=float(INF if self.high is None
                                                           else self.high), step=0.0)]
        elif self.low is not None and self.type == T.INTEGER:
            descriptor.integer_range = [IntegerRange(
                from_value=int(self.low), to_value=int(INT_MAX if self.high is None
                                                       else self.high), step=1)]
        return descriptor


MODEL = (
    Spec('Ts', 0.1, 'sample period [s], > 0', low=0.0),
    Spec('model.type', 'state_space', 'state_space | fopdt | tank | tanks2 | entry '
         '(nonlinear: tank, tanks2, a user entry point)'),
    Spec('model.continuous', True, 'true: A, B, C, D are continuous-time and are '
         'ZOH-discretized at Ts; false: they are already discrete at Ts'),
    Spec('model.A', None, 'state matrix, n*n numbers row-major', kind=T.DOUBLE_ARRAY),
    Spec('model.B', None, 'input matrix, n*m numbers row-major', kind=T.DOUBLE_ARRAY),
    Spec('model.C', None, 'output matrix, p*n numbers row-major', kind=T.DOUBLE_ARRAY),
    Spec('model.D', None, 'feed-through matrix, p*m numbers row-major (default zeros)',
         kind=T.DOUBLE_ARRAY),
    Spec('model.G', None, 'discrete process-noise input matrix, n*g row-major '
         '(default identity)', kind=T.DOUBLE_ARRAY),
    Spec('model.input_delay', 0.0, 'input delay [s], a multiple of Ts; becomes delay states',
         low=0.0),
    Spec('model.T', None, 'fopdt: time constant T [s] of dx/dt = -x/T + K u(t - tau)',
         kind=T.DOUBLE, low=0.0),
    Spec('model.K', None, 'fopdt: input gain K (DC gain is K*T)', kind=T.DOUBLE),
    Spec('model.tau', None, 'fopdt: input delay tau [s]', kind=T.DOUBLE, low=0.0),
    Spec('model.entry_point', None, 'entry: the model factory, NAME (an entry point of group '
         'estimation_nodes.models) or PATH.py:FUNCTION (a module file)', kind=T.STRING),
    Spec('model.parameter_names', None, 'tank | tanks2 | entry: names of the physical '
         'parameters (tank: area, k_pump, k_valve, height, offset; tanks2: area1, area2, '
         'k_pump, k_valve1, k_valve2, height, offset, gain, overflow)', kind=T.STRING_ARRAY),
    Spec('model.parameter_values', None, 'tank | tanks2 | entry: their values, same order',
         kind=T.DOUBLE_ARRAY),
    Spec('model.substeps', None, 'tank | tanks2 | entry: RK4 steps per Ts (default 10)',
         kind=T.INTEGER),
    Spec('model.state_names', None, 'names of the n states (JointState names)',
         kind=T.STRING_ARRAY),
    Spec('model.input_names', None, 'names of the m inputs', kind=T.STRING_ARRAY),
    Spec('model.output_names', None, 'names of the p outputs', kind=T.STRING_ARRAY),
    Spec('model.u0', None, 'input operating point, m numbers: the model sees u - u0 '
         '(default zeros)', kind=T.DOUBLE_ARRAY),
    Spec('model.y0', None, 'output operating point, p numbers: y = y0 + C x + D (u - u0) + v '
         '(default zeros)', kind=T.DOUBLE_ARRAY),
)

NOISE = (
    Spec('noise.Q', None, 'process-noise covariance (through G), g*g row-major, PSD', False,
         kind=T.DOUBLE_ARRAY),
    Spec('noise.R', None, 'measurement-noise covariance, p*p row-major', False,
         kind=T.DOUBLE_ARRAY),
)

EXCITATION = (
    Spec('excitation.type', 'updown', 'constant | step | prbs | rbs | chirp | updown | '
         'multisine | file | topic (file: play a CSV; topic: follow plant/command)'),
    Spec('excitation.level', 0.0, 'base input level [input units]'),
    Spec('excitation.amplitude', 1.0, 'step height, PRBS/RBS/up-down swing, chirp amplitude or '
         'multisine peak [input units]'),
    Spec('excitation.step_time', 0.0, 'step: time of the step [s]', low=0.0),
    Spec('excitation.period', 1.0, 'prbs, rbs: clock period (bit hold time) [s]; updown: time '
         'at each level [s]; multisine: base period [s] (lines at harmonics/period Hz)',
         low=0.0),
    Spec('excitation.prbs_bits', 10, 'prbs: shift-register length n, 2..24 (period 2^n - 1 '
         'clock periods)', low=2, high=24),
    Spec('excitation.f0', 0.01, 'chirp: start frequency [Hz]', low=0.0),
    Spec('excitation.f1', 1.0, 'chirp: end frequency [Hz]', low=0.0),
    Spec('excitation.sweep_time', 100.0, 'chirp: sweep duration [s]', low=0.0),
    Spec('excitation.chirp_method', 'linear', 'chirp: linear | logarithmic (needs f0 > 0)'),
    Spec('excitation.harmonics', None, 'multisine: the lines, integer multiples of 1/period '
         '(default the first ten below Nyquist); Schroeder phases', kind=T.INTEGER_ARRAY),
    Spec('excitation.seed', 0, 'prbs: which shift of the sequence; rbs: seed of the bits',
         low=0),
    Spec('excitation.file', '', 'file: CSV to play, row k as sample k (relative to the '
         'working directory); a time column must step by Ts'),
    Spec('excitation.column', '', 'file: column(s) to play, names or 0-based indices '
         '(quoted in YAML), comma-separated; default the only data column'),
    Spec('excitation.at_end', 'stop', 'file: after the last row: stop (the run ends) | hold '
         '(keep the last value) | repeat (play the file again)'),
)

#: Model parameters that plant and kalman accept at run time (same number of states).
RUNTIME_MODEL = ('model.T', 'model.K', 'model.parameter_values')


def _runtime_model(specs: tuple[Spec, ...]) -> tuple[Spec, ...]:
    return tuple(replace(spec, read_only=False) if spec.name in RUNTIME_MODEL else spec
                 for spec in specs)


#: The plant's outputs on several topics (issue 23): ``sensors.NAME.*`` of each
#: (:func:`plant_sensor_specs`) are declared once ``sensors`` is read.
PLANT_SENSORS = (
    Spec('sensors', None, 'also publish outputs as sensors, each on its own topic, every '
         'few samples, with a delay (sensors.NAME.topic, .outputs, .every, .delay); '
         'plant/measurement still carries every output at every sample',
         kind=T.STRING_ARRAY),
)


def plant_sensor_specs(name: str) -> tuple[Spec, ...]:
    """Return the plant's parameters of one sensor named in ``sensors``."""
    prefix = f'sensors.{name}.'
    return (
        Spec(prefix + 'topic', f'plant/{name}', "the sensor's JointState topic"),
        Spec(prefix + 'outputs', None, 'the model outputs (names) it publishes (default every '
             'output)', kind=T.STRING_ARRAY),
        Spec(prefix + 'every', 1, 'publish every this many samples (rate 1/(every Ts))',
             low=1),
        Spec(prefix + 'delay', 0.0, 'publish this many seconds (simulated) after the '
             "sample's stamp, stamped with the sample (a late gateway)", low=0.0,
             high=3600.0),
    )


PLANT = _runtime_model(MODEL) + NOISE + EXCITATION + PLANT_SENSORS + (
    Spec('x0', None, 'initial state (n numbers, or the plant states only)',
         kind=T.DOUBLE_ARRAY),
    Spec('seed', 0, 'seed of the process and measurement noise', low=0),
    Spec('real_time_factor', 1.0, 'simulated seconds per wall-clock second, > 0', low=0.0),
    Spec('samples', 0, 'stop after this many samples (0: run until stopped)', low=0),
    Spec('wait_for_subscribers', 0, 'start only when plant/input and plant/measurement '
         '(with sensors: plant/input and each sensor topic) have at least this many '
         'subscribers each', low=0),
    Spec('wait_for_state_subscribers', 0, 'start only when plant/state has at least this '
         'many subscribers (a recorder, an evaluation)', low=0),
    Spec('frame_id', '', 'header.frame_id of the published messages'),
    Spec('ack_timeout', 5.0, 'with samples set, how long to wait at the end [s] until '
         'reliable subscribers have acknowledged every sample (the count of those that were '
         'not is logged)', low=0.0),
)

COMMON_ESTIMATOR = (
    Spec('frame_id', '', 'header.frame_id of the published estimates (empty: that of the '
         'measurement)'),
    Spec('input_tolerance', 0.1, 'an input stamped up to this fraction of Ts after a '
         'measurement still applies to it (u and y from different clocks)', low=0.0,
         high=0.49),
    Spec('grid_tolerance', 0.5, 'models on the Ts grid (discrete, delay states): how far off '
         'the grid [fraction of Ts] a measurement may lie before it is dropped', low=0.0,
         high=0.5),
    Spec('input_mode', 'periodic', 'periodic (an input stamped with every sample: a '
         'measurement waits for its own) | on_change (an input published only when it '
         'changes: a later measurement also releases one)'),
    Spec('input_wait', 0.5, 'longest wait [s] of a measurement for its input; then the last '
         'input applies (periodic: counted input_timeouts); 0: never wait', low=0.0,
         high=3600.0),
    Spec('restart_after', 5, 'consecutive measurements off the time line (more than 10 Ts '
         'back or 100 Ts ahead) that restart the estimator there; fewer are stray stamps',
         low=1, high=1000),
    Spec('lifecycle', False, 'true: a managed node, waiting for configure and activate '
         '(ros2 lifecycle set); false: configures and activates itself'),
)

#: Several sensors fused into one estimate (issue 23); ``sensors.NAME.*`` of each sensor
#: (:func:`sensor_specs`) are declared once ``sensors`` is read.
SENSORS = (
    Spec('sensors', None, 'names of sensors fused into one estimate, each on its own topic '
         'at its own rate (sensors.NAME.topic, .outputs, .R, .timeout); unset: one '
         'measurement on plant/measurement with every output', kind=T.STRING_ARRAY),
    Spec('input_topic', 'plant/input', 'with sensors: the input topic; empty: no input '
         '(u = 0, a sensor-only estimator)'),
    Spec('history_length', 1.0, 'with sensors: seconds of history kept for measurements '
         'that arrive out of sequence (re-run from their stamp); older ones are dropped and '
         'counted late', low=0.0, high=3600.0),
    Spec('publish_rate', 0.0, 'with sensors: rate [Hz] of ~/estimate_now and '
         '~/covariance_now, the estimate predicted to the time of the node clock; 0: off',
         low=0.0, high=10000.0),
)


def sensor_specs(name: str) -> tuple[Spec, ...]:
    """Return the parameters of one sensor named in ``sensors``."""
    prefix = f'sensors.{name}.'
    return (
        Spec(prefix + 'topic', f'plant/{name}', 'the sensor\'s JointState topic'),
        Spec(prefix + 'outputs', None, 'the model outputs (names) its message carries, rows '
             'of C (default every output)', kind=T.STRING_ARRAY),
        Spec(prefix + 'R', None, 'its noise covariance, q*q row-major or q variances '
             '(default the rows of noise.R)', kind=T.DOUBLE_ARRAY),
        Spec(prefix + 'timeout', 0.0, 'silence [s] after which its diagnostics warn; 0: '
             'never', low=0.0),
        Spec(prefix + 'type', 'joint_state', 'its message type: joint_state | fluid_pressure '
             '| temperature | range (sensor_msgs; the last three carry one output)'),
        Spec(prefix + 'use_message_variance', False, 'R from each message: the variance '
             'field of fluid_pressure, temperature and range, effort (one variance per name) of '
             'joint_state; modes time_varying, ekf and ukf only'),
    )


KALMAN = _runtime_model(MODEL) + NOISE + COMMON_ESTIMATOR + SENSORS + (
    Spec('mode', 'time_varying', 'time_varying (propagates P) | steady_state (fixed gain) | '
         'ekf (extended) | ukf (unscented); ekf and ukf run any model, the other two linear '
         'ones only'),
    Spec('ukf.alpha', 1e-3, 'ukf: sigma-point spread alpha, 0 < alpha <= 1'),
    Spec('ukf.beta', 2.0, 'ukf: prior knowledge beta (2: Gaussian), >= 0'),
    Spec('ukf.kappa', 0.0, 'ukf: secondary scaling kappa, n + kappa > 0'),
    Spec('x0', None, 'initial estimate x(0|-1) (default zeros); a change applies at the next '
         '~/reset', False, kind=T.DOUBLE_ARRAY),
    Spec('P0', None, 'initial covariance P(0|-1), n*n row-major (default identity); a change '
         'applies at the next ~/reset', False, kind=T.DOUBLE_ARRAY),
    Spec('gating.false_alarm', 1e-6, 'innovation gate: probability that a consistent '
         "filter's measurement is gated (NIS above the chi-square quantile of 1 - this); "
         '0: no gating', low=0.0, high=1.0),
    Spec('gating.reinit_after', 10, 'consecutive gated measurements after which the filter '
         're-initializes from x0, P0', low=1),
)

OBSERVER = MODEL + COMMON_ESTIMATOR + (
    Spec('design', 'butterworth', 'butterworth (order = plant order, response time Tr) | '
         'poles (poles_real, poles_imag)'),
    Spec('Tr', 2.0, 'butterworth: response time [s]; T = Tr/n', False, low=0.0),
    Spec('poles_real', None, 'poles design: real parts of the continuous-time poles [1/s]',
         False, kind=T.DOUBLE_ARRAY),
    Spec('poles_imag', None, 'poles design: imaginary parts (empty: all real) [rad/s]', False,
         kind=T.DOUBLE_ARRAY),
    Spec('x0', None, 'initial estimate (default zeros); a change applies at the next '
         '~/reset', False, kind=T.DOUBLE_ARRAY),
)

# No ranges here: the rls node's own checks give its messages (sysid.io.nonlinear).
RLS = COMMON_ESTIMATOR + (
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
         False, kind=T.DOUBLE),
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
         'the first subscription; 0: no limit', low=0.0),
    Spec('max_messages', 0, 'stop after this many messages (all topics together); 0: no '
         'limit', low=0),
    Spec('flush_period', 1.0, 'how often the open MCAP chunk is closed and flushed to disk '
         '[s]; a SIGKILL loses at most this much', low=0.0),
)

REPLAY = (
    Spec('bag', '', 'bag to play: rosbag2 folder or .mcap file (required)'),
    Spec('topics', None, 'topics to play (recorded names); unset: every topic whose type is '
         'importable in this ROS install', kind=T.STRING_ARRAY),
    Spec('rate', 1.0, 'timing factor: 2.0 plays twice as fast', low=0.0),
    Spec('clock', False, 'also publish rosgraph_msgs/Clock on /clock, consistent with the '
         'recorded header stamps'),
    Spec('wait_for_subscribers', 0, 'before playing, wait until every played topic has at '
         'least this many subscriptions', low=0),
    Spec('wait_timeout', 30.0, 'how long to wait for the subscribers [s]', low=0.0),
    Spec('ack_timeout', 5.0, 'at the end, how long to wait [s] until reliable subscribers '
         'have acknowledged every message (the count of those that were not is logged)',
         low=0.0),
    Spec('allow_damaged', False, 'play what can be read of a damaged bag (chunks failing '
         'their CRC, a cut-off file, a file named twice) and skip messages logged far from '
         'the rest, with warnings; false: refuse such a bag (exit 1)'),
)

_WHAT = {T.DOUBLE: 'a number', T.INTEGER: 'an integer', T.BOOL: 'true or false',
         T.STRING: 'a string', T.DOUBLE_ARRAY: 'a list of numbers',
         T.INTEGER_ARRAY: 'a list of integers', T.STRING_ARRAY: 'a list of strings',
         T.BOOL_ARRAY: 'a list of true/false'}
# 'None': what ros2param load sends for the null of an unset parameter (str(None)).
_UNSET_WORDS = ('null', '~', 'Null', 'NULL', 'None')
_ARRAYS = (T.BYTE_ARRAY, T.BOOL_ARRAY, T.INTEGER_ARRAY, T.DOUBLE_ARRAY, T.STRING_ARRAY)


def widen_integers(param: Parameter, declared: Parameter.Type) -> Parameter:
    """
    Return ``param`` as a double (list) when it is an integer (list) and a double is declared.

    YAML and ``-p`` read ``1`` as an integer; for a double parameter it means 1.0. Any other
    type is returned unchanged (rclpy then refuses it with the reason).

    """
    if declared == T.DOUBLE and param.type_ == T.INTEGER:
        return Parameter(param.name, T.DOUBLE, float(param.value))
    if declared == T.DOUBLE_ARRAY and param.type_ == T.INTEGER_ARRAY:
        return Parameter(param.name, T.DOUBLE_ARRAY, [float(v) for v in param.value])
    return param


def _from_ros2cli(param: Parameter, declared: Parameter.Type) -> Parameter:
    """
    Return a value in the form ros2param load sends it as the declared type, when it is one.

    ros2param load reads the file, writes each value back as text (``str()``) and guesses
    its type in YAML 1.1, where a number without a dot (``1e-07``, as ``str()`` writes it)
    is a string: a list of numbers holding one arrives as the string '[0.0001, 0.0, 0.0,
    1e-07]', a list of such numbers only as a string array (['1e-05']), the double 1e-06 as
    '1e-06', and an empty list as an empty bool array. Those become the declared double
    (list); anything else is returned unchanged (and refused with rclpy's reason if it is
    of another type).

    """
    if declared in _ARRAYS and param.type_ in _ARRAYS and len(param.value) == 0:
        return Parameter(param.name, declared, [])
    if declared == T.DOUBLE_ARRAY and param.type_ == T.STRING_ARRAY:
        numbers = [_number(item) for item in param.value]
        return param if None in numbers else Parameter(param.name, declared, numbers)
    if param.type_ != T.STRING or declared not in (T.DOUBLE, T.DOUBLE_ARRAY):
        return param
    try:
        value = parse_yaml(param.value, f'parameter {param.name}')
    except SysidError:
        return param
    items = value if declared == T.DOUBLE_ARRAY and isinstance(value, list) else [value]
    numbers = [_number(item) for item in items]
    if any(number is None for number in numbers) or (declared == T.DOUBLE and
                                                     isinstance(value, list)):
        return param
    if declared == T.DOUBLE:
        return Parameter(param.name, T.DOUBLE, numbers[0])
    return Parameter(param.name, T.DOUBLE_ARRAY, numbers)


def _number(value: Any) -> float | None:
    """Return a YAML item as a float: a number, or the text of one; None otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        return None
    try:
        return float(value)
    except ValueError:
        return None


def _is_unset_word(spec: Spec, param: Parameter) -> bool:
    """Whether a value means 'unset' for this parameter (null in a file or from ros2cli)."""
    return param.type_ == T.STRING and param.value in _UNSET_WORDS and \
        (spec.type != T.STRING or spec.default is None)


def _type_error(spec: Spec, param: Parameter) -> ConfigError:
    hint = ''
    if spec.type == T.STRING and param.type_ in (T.INTEGER, T.DOUBLE):
        hint = f"; quote it: '{param.value}'"
    if spec.type == T.STRING_ARRAY and param.type_ == T.BOOL_ARRAY:
        hint = ('; YAML reads unquoted y, n, yes, no, on, off as booleans: quote the names, '
                'e.g. ["y"]')
    return ConfigError(f'{spec.name} must be {_WHAT.get(spec.type, spec.type.name)}; got '
                       f'{param.value!r} ({_WHAT.get(param.type_, param.type_.name)}){hint}')


def declare_all(node: Node, specs: Iterable[Spec]) -> dict[str, Any]:
    """
    Declare every parameter of the table with its fixed type; return the values by name.

    Overrides from params files and ``-p`` are checked first: integers widened for doubles,
    ``null`` for an unset parameter dropped, any other type mismatch a ConfigError naming
    the parameter. Undeclared overrides are checked by :func:`check_overrides` once every
    publisher and subscription (and so every ``qos_overrides.*`` parameter) exists.

    """
    specs = tuple(specs)
    overrides = node._parameter_overrides  # noqa: SLF001 (rclpy keeps them only here)
    for spec in specs:
        given = overrides.get(spec.name)
        if given is None:
            continue
        # null (what `ros2 param dump` writes for an unset parameter) reaches us as the
        # string 'null': unset, for any parameter that may be unset or is not a string.
        if given.type_ == T.NOT_SET or _is_unset_word(spec, given):
            del overrides[spec.name]
            continue
        given = widen_integers(given, spec.type)
        if given.type_ != spec.type:
            raise _type_error(spec, given)
        overrides[spec.name] = given
    for spec in specs:
        try:
            node.declare_parameter(spec.name, spec.default, spec.descriptor())
        except InvalidParameterValueException as err:  # the descriptor's range
            reason = str(err.args[0]).split('Reason: ', 1)[-1]
            raise ConfigError(f'{spec.name}: {reason} (the range of its descriptor)') from err
    types = {spec.name: spec.type for spec in specs}
    node.add_pre_set_parameters_callback(lambda params: [_converted(p, types) for p in params])
    node.add_on_set_parameters_callback(lambda params: check_types(params, types))
    _take_unchanged_values(node, {spec.name: spec for spec in specs})
    return parameter_values(node, (spec.name for spec in specs))


def _converted(param: Parameter, types: dict[str, Parameter.Type]) -> Parameter:
    """Apply the run-time conversions: integers widened for doubles, ros2param's text forms."""
    declared = types.get(param.name, T.NOT_SET)
    return _from_ros2cli(widen_integers(param, declared), declared)


def _take_unchanged_values(node: Node, specs: dict[str, Spec]) -> None:
    """
    Let the parameter services take a value a parameter already has (and 'unset' for one).

    rclpy refuses a read-only parameter even at its own value, and its pre-set callbacks
    cannot drop a parameter (an empty list fails; NOT_SET undeclares it), so ``ros2 param
    load`` of the node's own dump would fail for every read-only and every unset
    parameter. The node's ``set_parameters_atomically``, which the services call once per
    parameter (``set_parameters``) or once for all, is wrapped here: parameters whose
    converted value equals the current one, or that say unset for an unset one, succeed
    without a change; the rest go to rclpy as before.

    """
    set_atomically = node.set_parameters_atomically
    types = {name: spec.type for name, spec in specs.items()}

    def set_parameters_atomically(parameter_list: list[Parameter]) -> SetParametersResult:
        changes = [p for p in parameter_list
                   if not _unchanged(node, _converted(p, types), specs.get(p.name))]
        if parameter_list and not changes:
            return SetParametersResult(successful=True, reason='unchanged')
        return set_atomically(changes)

    node.set_parameters_atomically = set_parameters_atomically  # type: ignore[method-assign]


def _unchanged(node: Node, param: Parameter, spec: Spec | None) -> bool:
    """Whether setting param would leave the node's parameter as it is."""
    if not node.has_parameter(param.name):
        return False  # rclpy refuses an undeclared name with its own reason
    current = node.get_parameter(param.name)
    if current.type_ == T.NOT_SET:
        return spec is not None and _is_unset_word(spec, param)
    return current.type_ == param.type_ and bool(_plain(current.value) == _plain(param.value))


def _plain(value: Any) -> Any:
    """Return a parameter value comparable with ==: arrays (array.array, tuples) as lists."""
    if isinstance(value, str):
        return value
    return list(value) if isinstance(value, Sequence) or hasattr(value, 'tolist') else value


def check_types(params: Iterable[Parameter], types: dict[str, Parameter.Type]) -> Any:
    """Refuse a value of another type than the table's (rclpy's words, for every parameter)."""
    for param in params:
        declared = types.get(param.name)
        if declared is not None and param.type_ != declared:
            return SetParametersResult(successful=False, reason=(
                f"Wrong parameter type, expected '{declared}' got '{param.type_}'"))
    return SetParametersResult(successful=True)


def parameter_values(node: Node, names: Iterable[str]) -> dict[str, Any]:
    """Return the current values of the named parameters (None for unset ones)."""
    values = {}
    for name in names:
        param = node.get_parameter_or(name)
        values[name] = None if param.type_ == Parameter.Type.NOT_SET else param.value
    return values


@dataclass(frozen=True)
class ParamsFiles:
    """What the params files of a command line say about one node."""

    wildcard_keys: frozenset[str]
    specific_keys: frozenset[str]
    wildcard_sections: tuple[str, ...]


def _pattern(key: str) -> str:
    return key if key.startswith('/') else '/' + key


def _section_matches(key: str, fqn: str) -> bool:
    """Match a params-file section to a node as rcl does: ``*`` one token, ``**`` any."""
    parts = []
    for token in _pattern(key).strip('/').split('/'):
        parts.append('.*' if token == '**' else '[^/]*' if token == '*' else re.escape(token))
    regex = '/' + '/'.join(parts)
    regex = regex.replace('/.*', '(/.*)?') if '**' in key else regex
    return re.fullmatch(regex, fqn) is not None or (key.strip('/') == '**')


def params_files_from_args(args: Sequence[str], fqn: str) -> ParamsFiles:
    """
    Read the ``--params-file`` files of a command line as they apply to node ``fqn``.

    Raises ConfigError for a file of which no section applies to the node (its sections
    are named), since rcl would ignore the whole file without a word.

    """
    wildcard: set[str] = set()
    specific: set[str] = set()
    sections: list[str] = []
    for flag, path in zip(args, args[1:]):
        if flag != '--params-file':
            continue
        document = read_params_document(path)
        keys = [str(k) for k in document]
        applying = [k for k in keys if _section_matches(k, fqn)]
        if not applying:
            raise ConfigError(f'no section of params file {path} applies to node {fqn} '
                              f'(sections: {", ".join(keys) or "none"}); name a section '
                              f'after the node ({fqn}:) or use /**:')
        by_name = {str(k): v for k, v in document.items()}
        for key in applying:
            flat = parameters_section(f'params file {path}', key, by_name[key]) or {}
            if '*' in key:
                wildcard.update(flat)
                sections.append(key)
            else:
                specific.update(flat)
    for flag, value in zip(args, args[1:]):
        if flag in ('-p', '--param') and ':=' in value:
            specific.add(value.split(':=', 1)[0].split(':')[-1])
    return ParamsFiles(frozenset(wildcard), frozenset(specific), tuple(sections))


def check_overrides(node: Node, specs: Iterable[Spec], files: ParamsFiles) -> None:
    """
    Refuse overrides of parameters the node did not declare; ignore unused wildcard keys.

    Call it once the node has declared everything (its table, rclpy's own parameters and
    the ``qos_overrides.*`` of its publishers and subscriptions). Logs one info line for
    wildcard keys the node does not use; raises ConfigError for any other unknown name.

    """
    declared = set(node._parameters)  # noqa: SLF001 (every declared name)
    unknown = sorted(set(node._parameter_overrides) - declared)  # noqa: SLF001
    shared = [n for n in unknown if n in files.wildcard_keys and n not in files.specific_keys]
    wrong = [n for n in unknown if n not in shared]
    if wrong:
        names = sorted({spec.name for spec in specs} | {'use_sim_time'})
        raise ConfigError(f'unknown parameter {wrong[0]!r} for node {node.get_name()!r} '
                          f'(misspelled?); its parameters are: {", ".join(names)} '
                          '(and qos_overrides.<topic>.<publisher|subscription>.<policy>)')
    if shared:
        node.get_logger().info(f'ignoring {len(shared)} parameter(s) of the shared section(s) '
                               f'{", ".join(files.wildcard_sections)} that this node does not '
                               f'use: {", ".join(shared)}')
