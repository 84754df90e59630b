"""
Read the parameter sets of the nodes' YAML files into sysid objects, with the checks.

This is the one place where parameters become models, noise covariances, estimators and
excitations: the nodes pass their parameters here and hold what comes back.

Parameters arrive as one flat mapping with dotted names, exactly as ROS 2 holds them
(``model.A``, ``noise.Q``); :func:`flatten` turns the nested ``ros__parameters`` section of
a YAML file into that form. Missing or ``None`` entries take their defaults. Every error
names the parameter as it is written in the YAML file.

Matrices are flat row-major lists: ``model.A`` has n*n numbers, ``model.B`` n*m,
``model.C`` p*n, ``model.D`` p*m, ``model.G`` n*g, ``noise.Q`` g*g, ``noise.R`` p*p.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Protocol, TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_count, as_matrix, as_number, as_positive, as_vector
from sysid.errors import ConfigError
from sysid.estimators.guard import DEFAULT_GATE_FALSE_ALARM, DEFAULT_REINIT_AFTER, GuardSettings
from sysid.estimators.kalman import KalmanFilter
from sysid.estimators.pairing import Timing
from sysid.models.fopdt import first_order_plus_dead_time
from sysid.models.statespace import LinearModel, MAX_ENTRY, noise_covariances
from sysid.timebase import whole_samples
from sysid.userfiles import load_yaml

if TYPE_CHECKING:
    # Imported where used: the kalman node then starts without python-control and
    # scipy.signal (pole design, excitation signals).
    from sysid.estimators.luenberger import LuenbergerObserver
    from sysid.sim.excitation import Excitation

__all__ = ['MAX_TS', 'MIN_TS', 'MODEL_TYPES', 'NoiseCovariances', 'continuous_model_from_params',
           'excitation_from_params', 'flatten', 'guard_settings_from_params', 'initial_state',
           'kalman_from_params', 'load_params', 'model_from_params', 'noise_from_params',
           'observer_from_params', 'operating_point', 'parameters_section',
           'poles_from_params', 'read_params_document', 'sample_period', 'timing_from_params']

Array = NDArray[np.float64]
Params = Mapping[str, Any]
MODEL_TYPES = ('state_space', 'fopdt')
#: Sample periods a model may have [s]: beyond these exp(A Ts) and the delay-state counts
#: lose all precision (1 ns is far below any ROS sampling; 1e9 s is 31 years).
MIN_TS, MAX_TS = 1e-9, 1e9
#: Most sample periods a time constant T may span: beyond it exp(-Ts/T) rounds to 1 to
#: within 1e-12 and the discrete model loses the plant's dynamics.
MAX_T_OVER_TS = 1e12


@dataclass(frozen=True)
class NoiseCovariances:
    """Process-noise covariance Q (g x g, through G) and measurement-noise covariance R (p x p)."""

    Q: Array
    R: Array


def flatten(section: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Turn nested parameter dictionaries into dotted names, as ROS 2 does."""
    flat: dict[str, Any] = {}
    for key, value in section.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def parameters_section(source: str, name: str, section: Any) -> dict[str, Any] | None:
    """
    Return the flat ``ros__parameters`` of the node section ``name`` of a params file.

    None when there is no such section (``section`` None) or it has no ``ros__parameters``;
    ConfigError naming ``source`` (the file) and the section when either is not a mapping.

    """
    if section is None:
        return None
    if not isinstance(section, Mapping):
        raise ConfigError(f'{source}: {name} must be a mapping with a ros__parameters entry; '
                          f'got a {type(section).__name__}')
    if 'ros__parameters' not in section:
        return None
    parameters = section['ros__parameters']
    if parameters is None:
        return {}
    if not isinstance(parameters, Mapping):
        raise ConfigError(f'{source}: {name}.ros__parameters must be a mapping of parameter '
                          f'names to values; got a {type(parameters).__name__}')
    return flatten(parameters)


def read_params_document(path: str | Path, what: str = 'params file') -> Mapping[Any, Any]:
    """
    Read a params file under the reader contract (:func:`sysid.userfiles.load_yaml`).

    Returns its top-level mapping of node sections (empty for an empty file); ConfigError
    naming the file otherwise.

    """
    document = load_yaml(path, what, ConfigError)
    if document is None:
        return {}
    if not isinstance(document, Mapping):
        raise ConfigError(f'{what} {path} must be a mapping of node sections ("kalman: '
                          f'ros__parameters: ..."); got a {type(document).__name__}')
    return document


def load_params(path: str | Path, node: str) -> dict[str, Any]:
    """
    Read the flat parameters of ``node`` from a params file, merging sections as rcl does.

    Every section that applies to the node is merged in file order (a later one wins):
    ``/**`` (and other wildcard sections such as ``/**/node``), ``node`` and ``/node``.
    The file is read under the reader contract (regular file, bounded size and depth,
    UTF-8, each key once).

    """
    fqn = '/' + node.lstrip('/')
    merged: dict[str, Any] = {}
    found = False
    for key, section in read_params_document(path).items():
        name = '/' + str(key).lstrip('/')
        applies = name in ('/**', fqn) or (name.startswith('/**/') and
                                           fqn.endswith(name[3:]))
        flat = parameters_section(f'params file {path}', str(key), section) if applies else None
        if flat is not None:
            merged.update(flat)
            found = True
    if not found:
        raise ConfigError(f'params file {path} has no section "{node}: ros__parameters:" '
                          '(nor /**)')
    return merged


def _get(params: Params, name: str, default: Any = None) -> Any:
    value = params.get(name)
    if value is None or (isinstance(value, (list, tuple)) and len(value) == 0):
        return default
    return value


def _names_param(params: Params, name: str) -> list[str] | None:
    names = _get(params, name)
    if names is None:
        return None
    if not isinstance(names, (list, tuple)) or \
            not all(isinstance(n, (str, bool, int, float)) for n in names):
        raise ConfigError(f'{name} must be a list of names, e.g. ["level"]; got {names!r}')
    if any(isinstance(n, bool) for n in names):
        raise ConfigError(f'{name} has a true/false entry {list(names)!r}: YAML reads unquoted '
                          'y, n, yes, no, on, off as booleans; quote the names, e.g. ["y"]')
    return [str(n) for n in names]


def model_from_params(params: Params) -> LinearModel:
    """
    Build the discrete model at sample period ``Ts`` from the ``model.*`` parameters.

    ``model.type`` is ``state_space`` (``model.A/B/C/D/G``; ``model.continuous`` true means
    A, B, C, D are continuous-time and are ZOH-discretized at Ts; ``model.input_delay`` [s]
    becomes delay states) or ``fopdt`` (``model.T``, ``model.K``, ``model.tau`` of
    dx/dt = -x/T + K u(t - tau), DC gain K*T).

    """
    dt = sample_period(params)
    kind = _get(params, 'model.type', 'state_space')
    if kind == 'fopdt':
        return _fopdt_from_params(params, dt)
    if kind != 'state_space':
        raise ConfigError(f'model.type must be one of {", ".join(MODEL_TYPES)}; got {kind!r}')
    if _get(params, 'model.A') is None:
        raise ConfigError('model.A is required for model.type state_space '
                          '(a flat row-major list of n*n numbers)')
    model = LinearModel.from_matrices(
        _get(params, 'model.A'), _get(params, 'model.B'), _get(params, 'model.C'),
        _get(params, 'model.D'), _get(params, 'model.G'),
        dt=None if bool(_get(params, 'model.continuous', True)) else dt,
        state_names=_names_param(params, 'model.state_names'),
        input_names=_names_param(params, 'model.input_names'),
        output_names=_names_param(params, 'model.output_names'), prefix='model.')
    if model.dt is None:
        model = model.discretize(dt)
    delay = as_number('model.input_delay', _get(params, 'model.input_delay', 0.0))
    return model.with_input_delay(whole_samples('model.input_delay', delay, dt))


def sample_period(params: Params) -> float:
    """Return ``Ts`` [s], required, in [MIN_TS, MAX_TS]; ConfigError naming it otherwise."""
    if _get(params, 'Ts') is None:
        raise ConfigError('Ts is required (the sample period in seconds)')
    dt = as_positive('Ts', _get(params, 'Ts'), 's')
    if not MIN_TS <= dt <= MAX_TS:
        raise ConfigError(f'Ts must be in [{MIN_TS:g}, {MAX_TS:g}] s; got {dt:g}: no model can '
                          'be sampled at such a period')
    return dt


def _check_fopdt(T: float, K: float, dt: float) -> None:
    """Refuse T, K that no simulation or filter can work with at sample period dt."""
    if T <= 0:
        return  # fopdt_coefficients says what is wrong
    if T > MAX_T_OVER_TS * dt:
        raise ConfigError(f'model.T = {T:g} s is more than {MAX_T_OVER_TS:.0e} sample periods '
                          f'(Ts = {dt:g} s): exp(-Ts/T) rounds to 1 and the model loses its '
                          'dynamics; raise Ts or model it as an integrator (state_space)')
    for name, value, what in (('model.K', abs(K), '|K|'), ('model.T', 1.0 / T, '1/T'),
                              ('model.K', abs(K * T), 'the DC gain |K*T|')):
        if value > MAX_ENTRY:
            raise ConfigError(f'{name}: {what} = {value:.3g} is beyond {MAX_ENTRY:.0e} '
                              f'(T = {T:g} s, K = {K:g}); rescale the units of the model')


def _fopdt_from_params(params: Params, dt: float) -> LinearModel:
    names = {}
    for key in ('input_names', 'output_names'):
        given = _names_param(params, f'model.{key}') or [key[0]]
        if len(given) != 1:
            raise ConfigError(f'model.{key} must list exactly one name for model.type fopdt; '
                              f'got {list(given)!r}')
        names[key] = str(given[0])
    values = {}
    for key in ('T', 'K', 'tau'):
        value = _get(params, f'model.{key}')
        if value is None:
            raise ConfigError(f'model.{key} is required for model.type fopdt '
                              '(dx/dt = -x/T + K u(t - tau))')
        values[key] = value
    _check_fopdt(as_number('model.T', values['T']), as_number('model.K', values['K']), dt)
    return first_order_plus_dead_time(values['T'], values['K'], values['tau'], dt,
                                      input_name=names['input_names'],
                                      output_name=names['output_names'], prefix='model.')


def noise_from_params(params: Params, model: LinearModel, *,
                      require_r_definite: bool) -> NoiseCovariances:
    """
    Read ``noise.Q`` (g x g, PSD) and ``noise.R`` (p x p), both flat row-major.

    Estimators need R positive definite (``require_r_definite``); a simulator accepts a
    positive semi-definite R, zero included (no measurement noise). Both default to zero.

    """
    g, p = model.G.shape[1], model.p
    q, r = noise_covariances(model, _get(params, 'noise.Q', np.zeros(g * g)),
                             _get(params, 'noise.R', np.zeros(p * p)),
                             r_definite=require_r_definite)
    return NoiseCovariances(q, r)


def initial_state(params: Params, model: LinearModel, name: str = 'x0') -> Array:
    """
    Read an initial state: n numbers, or plant_order numbers with the delay states at zero.

    Defaults to zeros.

    """
    value = _get(params, name)
    if value is None:
        return np.zeros(model.n)
    vector = as_vector(name, value)
    if vector.size == model.plant_order and model.delay_states:
        return np.concatenate([vector, np.zeros(model.delay_states)])
    if vector.size != model.n:
        extra = f' (or {model.plant_order} without the delay states)' if model.delay_states else ''
        raise ConfigError(f'{name} must have {model.n} entries{extra}, one per state '
                          f'{list(model.state_names[:model.plant_order])!r}; got {vector.size}')
    return vector


class SignalCounts(Protocol):
    """What :func:`operating_point` needs of a model, linear or not."""

    @property
    def m(self) -> int:
        """Number of inputs."""

    @property
    def p(self) -> int:
        """Number of outputs."""


def operating_point(params: Params, model: SignalCounts) -> tuple[Array, Array]:
    """
    Read the operating point ``model.u0`` (m numbers) and ``model.y0`` (p numbers).

    The model describes deviations: x[k+1] = A x + B (u - u0) + G w and
    y = y0 + C x + D (u - u0) + v, so a model identified on data around y = 5 V runs on
    the raw signals unchanged. Both default to zeros.

    """
    out = []
    for name, size, what in (('model.u0', model.m, 'input'), ('model.y0', model.p, 'output')):
        value = _get(params, name)
        if value is None:
            out.append(np.zeros(size))
            continue
        vector = as_vector(name, value)
        if vector.size != size:
            raise ConfigError(f'{name} must have {size} entries, one per {what}; got '
                              f'{vector.size}')
        out.append(vector)
    return out[0], out[1]


def kalman_from_params(params: Params) -> KalmanFilter:
    """Build the Kalman filter of the ``kalman`` node from its parameters."""
    model = model_from_params(params)
    noise = noise_from_params(params, model, require_r_definite=True)
    p0 = _get(params, 'P0')
    p0_matrix = None if p0 is None else as_matrix('P0', p0, rows=model.n, cols=model.n)
    return KalmanFilter(model, noise.Q, noise.R, x0=initial_state(params, model),
                        P0=p0_matrix, mode=str(_get(params, 'mode', 'time_varying')))


def guard_settings_from_params(params: Params) -> GuardSettings:
    """
    Read the estimator guard's ``gating.false_alarm`` and ``gating.reinit_after``.

    Defaults: 1e-6 (gate at NIS 23.9 for one output) and 10 consecutive gated samples.
    See :mod:`sysid.estimators.guard`.

    """
    false_alarm = as_number('gating.false_alarm',
                            _get(params, 'gating.false_alarm', DEFAULT_GATE_FALSE_ALARM))
    reinit = as_count('gating.reinit_after',
                      _get(params, 'gating.reinit_after', DEFAULT_REINIT_AFTER), low=1)
    return GuardSettings(gate_false_alarm=false_alarm, reinit_after=reinit)


def poles_from_params(params: Params, order: int, dt: float) -> NDArray[np.complex128]:
    """Discrete observer poles of ``order`` plant states at sample period dt [s]."""
    from sysid.design.poles import observer_poles
    return observer_poles(design=str(_get(params, 'design', 'butterworth')), dt=dt,
                          order=order, Tr=_get(params, 'Tr'),
                          poles_real=_get(params, 'poles_real', ()),
                          poles_imag=_get(params, 'poles_imag', ()))


def observer_from_params(params: Params) -> LuenbergerObserver:
    """Build the Luenberger observer of the ``observer`` node from its parameters."""
    model = model_from_params(params)
    poles = poles_from_params(params, model.plant_order, model.require_discrete('the observer'))
    from sysid.estimators.luenberger import LuenbergerObserver
    return LuenbergerObserver(model, poles, x0=initial_state(params, model))


_EXCITATION_OPTIONS = ('level', 'amplitude', 'step_time', 'period', 'f0', 'f1', 'sweep_time',
                       'seed', 'prbs_bits', 'chirp_method', 'harmonics', 'file', 'column',
                       'at_end')


def excitation_from_params(params: Params, dt: float, inputs: int) -> Excitation | None:
    """
    Build the plant's excitation of ``inputs`` inputs at sample period dt [s].

    Returns None when the input follows plant/command (``excitation.type`` topic).

    """
    kind = str(_get(params, 'excitation.type', 'constant'))
    if kind == 'topic':
        return None
    options = {key: params[f'excitation.{key}'] for key in _EXCITATION_OPTIONS
               if _get(params, f'excitation.{key}') is not None}
    from sysid.sim.excitation import make_excitation
    return make_excitation(kind, dt=dt, inputs=inputs, **options)


def continuous_model_from_params(params: Mapping[str, Any]) -> LinearModel | None:
    """
    Return the continuous-time model of a parameter set, or None when it runs on the grid.

    Only ``model.type: state_space`` with ``model.continuous: true`` and no input delay is
    predicted over real intervals, by the linear filters; FOPDT models (delay states),
    discrete and nonlinear models, and the EKF and UKF (``mode``) run on the Ts grid.

    """
    def get(name: str, default: Any = None) -> Any:
        value = params.get(name)
        return default if value is None or (isinstance(value, (list, tuple)) and not value) \
            else value

    if get('model.type', 'state_space') != 'state_space' or not bool(get('model.continuous',
                                                                         True)) or \
            get('model.A') is None or str(get('mode', '')) in ('ekf', 'ukf'):
        return None  # the EKF and UKF step on the Ts grid
    if as_number('model.input_delay', get('model.input_delay', 0.0)) != 0.0:
        return None
    return LinearModel.from_matrices(get('model.A'), get('model.B'), get('model.C'),
                                     get('model.D'), get('model.G'), prefix='model.')


def timing_from_params(params: Mapping[str, Any], model: Any) -> Timing:
    """Build the timing of an estimator node from its parameters (``input_tolerance``, ...)."""
    def fraction(name: str, default: float) -> float:
        value = params.get(name)
        return default if value is None else as_number(name, value)

    restart_after = params.get('restart_after')
    return Timing(dt=float(model.dt or 0.0), grid=continuous_model_from_params(params) is None,
                  input_tolerance=fraction('input_tolerance', 0.1),
                  grid_tolerance=fraction('grid_tolerance', 0.5),
                  input_wait=fraction('input_wait', 0.5),
                  input_mode=str(params.get('input_mode') or 'periodic'),
                  restart_after=5 if restart_after is None else
                  as_count('restart_after', restart_after))
