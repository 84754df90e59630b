"""
Built-in nonlinear model families, and users' models.

Families are factory functions of a parameter mapping (see :data:`NONLINEAR_MODELS`):
``tank`` (one tank) and ``tanks2`` (two in cascade). A user's factory of the same signature
comes from one of two places only (:func:`load_entry_point`): an entry point of the group
:data:`ENTRY_POINT_GROUP` that an installed package registers (``entry:NAME``), or a
function in a module file the user names by its path (``entry:PATH.py:FUNCTION``). Any
other ``module:function`` is refused before anything is imported: a params file must not
be able to call ``os:system`` or ``subprocess:run`` with its parameters.
"""
from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import math
from pathlib import Path
import sys
from types import ModuleType
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_number
from sysid.errors import ConfigError
from sysid.models.nonlinear import ModelFactory, NonlinearModel
from sysid.userfiles import library_errors, regular_file

__all__ = ['ENTRY_POINT_GROUP', 'NONLINEAR_MODELS', 'SQRT_SMOOTHING', 'TANK_PARAMETERS',
           'TANKS2_PARAMETERS', 'cascaded_tanks_model', 'load_entry_point', 'model_factory',
           'smooth_sqrt', 'smooth_sqrt_slope', 'tank_model', 'tank_rate', 'tanks2_rates']

Array = NDArray[np.float64]


def _param(params: Mapping[str, Any], name: str, family: str, positive: bool = True,
           default: float | None = None) -> float:
    if name not in params or params[name] is None:
        if default is not None:
            return default
        raise ConfigError(f'model parameter {name!r} is required for model.type {family}')
    value = as_number(f'model parameter {name}', params[name])
    if positive and value <= 0:
        raise ConfigError(f'model parameter {name} must be > 0 for model.type {family}; '
                          f'got {value!r}')
    return value


def _unknown(params: Mapping[str, Any], known: Sequence[str], family: str) -> None:
    extra = sorted(set(params) - set(known))
    if extra:
        raise ConfigError(f'unknown parameter {extra[0]!r} for model.type {family}; its '
                          f'parameters are: {", ".join(known)}')


TANK_PARAMETERS = ('dt', 'area', 'k_pump', 'k_valve', 'height', 'offset', 'substeps')
TANKS2_PARAMETERS = ('dt', 'area1', 'area2', 'k_pump', 'k_valve1', 'k_valve2', 'height',
                     'offset', 'gain', 'overflow', 'substeps')

#: Level [length units] below which the square root of the outflow law is replaced by a
#: parabola: d sqrt(h)/dh is infinite at h = 0, which made fits of nearly empty tanks
#: singular. Above it the law is sqrt(h) exactly.
SQRT_SMOOTHING = 1e-3
_ROOT = math.sqrt(SQRT_SMOOTHING)


def smooth_sqrt(level: float) -> float:
    """
    Return the outflow law's sqrt(h), smoothed below eps = :data:`SQRT_SMOOTHING`.

    sqrt(h) for h >= eps; below, sqrt(eps) (h/eps) (3/2 - h/(2 eps)), which meets it
    with the same value and slope at eps and has the finite slope 1.5/sqrt(eps) at 0; 0
    for h <= 0. Plain floats: the compiled free runs of :mod:`sysid.models.tank_runs`
    use this same function.

    """
    if level >= SQRT_SMOOTHING:
        return math.sqrt(level)
    if level <= 0.0:
        return 0.0
    ratio = level / SQRT_SMOOTHING
    return _ROOT * ratio * (1.5 - 0.5 * ratio)


def smooth_sqrt_slope(level: float) -> float:
    """Return d smooth_sqrt / dh: 1 / (2 sqrt(h)) above eps, finite (1.5/sqrt(eps)) at 0."""
    if level >= SQRT_SMOOTHING:
        return 0.5 / math.sqrt(level)
    ratio = max(level, 0.0) / SQRT_SMOOTHING
    return _ROOT / SQRT_SMOOTHING * (1.5 - ratio)


def tank_rate(level: float, u: float, area: float, k_pump: float, k_valve: float) -> float:
    """Return dh/dt of one tank: (k_pump u - k_valve sqrt(h)) / area, sqrt smoothed."""
    return (k_pump * u - k_valve * smooth_sqrt(level)) / area


def tanks2_rates(upper: float, lower: float, u: float, area1: float, area2: float,
                 k_pump: float, k_valve1: float, k_valve2: float, height: float,
                 overflow: float) -> tuple[float, float]:
    """
    Return (dh1/dt, dh2/dt) of the cascade; a full upper tank spills its net inflow.

    Of the spilled water the fraction ``overflow`` reaches the lower tank (the rest is
    lost): the upper tank of a real rig overflows into the lower one, in part.

    """
    q1 = k_valve1 * smooth_sqrt(upper)
    net = k_pump * u - q1
    spill = net if upper >= height and net > 0.0 else 0.0
    return (net - spill) / area1, (q1 + overflow * spill - k_valve2 * smooth_sqrt(lower)) / area2


def tank_model(params: Mapping[str, float]) -> NonlinearModel:
    """
    One tank: dh/dt = (k_pump u - k_valve sqrt(h)) / area, y = h + offset.

    The level is held in [0, height]: inflow beyond a full tank overflows and is lost.
    sqrt is :func:`smooth_sqrt`.

    Parameters
    ----------
    params : mapping
        ``dt`` [s]; ``area`` [m^2] (default 1); ``k_pump`` [m^3/s per input unit];
        ``k_valve`` [m^2.5/s]; ``height`` [m] (default inf); ``offset`` [m] of the level
        sensor (default 0); ``substeps`` RK4 steps per dt (default 10).

    Returns
    -------
    NonlinearModel
        State ``level``, input ``pump``, output ``level``.

    """
    fam = 'tank'
    _unknown(params, TANK_PARAMETERS, fam)
    dt = _param(params, 'dt', fam)
    area = _param(params, 'area', fam, default=1.0)
    kp, kv = _param(params, 'k_pump', fam), _param(params, 'k_valve', fam)
    height = _param(params, 'height', fam, default=np.inf)
    offset = _param(params, 'offset', fam, positive=False, default=0.0)
    substeps = int(_param(params, 'substeps', fam, default=10))

    def f(x: Array, u: Array) -> Array:
        return np.array([tank_rate(x[0], u[0], area, kp, kv)])

    def fjac(x: Array, u: Array) -> Array:
        return np.array([[-kv * smooth_sqrt_slope(x[0]) / area]])

    return NonlinearModel(
        f=f, h=lambda x, u: np.array([x[0] + offset]), n=1, m=1, p=1, dt=dt,
        f_jacobian=fjac, h_jacobian=lambda x, u: np.ones((1, 1)), lower=np.zeros(1),
        upper=np.array([height]), substeps=substeps, state_names=('level',),
        input_names=('pump',), output_names=('level',),
        parameters={'area': area, 'k_pump': kp, 'k_valve': kv, 'height': height,
                    'offset': offset}, family=fam)


def cascaded_tanks_model(params: Mapping[str, float]) -> NonlinearModel:
    """
    Two tanks in cascade; the upper tank's outflow feeds the lower one.

    dh1/dt = (k_pump u - k_valve1 sqrt(h1)) / area1,
    dh2/dt = (k_valve1 sqrt(h1) - k_valve2 sqrt(h2)) / area2, y = gain h2 + offset, with
    sqrt the :func:`smooth_sqrt`. Both levels are held in [0, height]; a full upper tank
    spills, and the fraction ``overflow`` of what it spills reaches the lower tank
    (:func:`tanks2_rates`); what overflows the lower tank is lost.

    Parameters
    ----------
    params : mapping
        ``dt`` [s]; ``area1``, ``area2`` [m^2] (default 1); ``k_pump``; ``k_valve1``,
        ``k_valve2``; ``height`` [m] (default inf); ``offset`` [m] and ``gain`` (default
        0 and 1) of the level sensor; ``overflow`` in [0, 1] (default 0); ``substeps``
        (default 10).

    Returns
    -------
    NonlinearModel
        States ``upper``, ``lower``; input ``pump``; output ``lower``.

    """
    fam = 'tanks2'
    _unknown(params, TANKS2_PARAMETERS, fam)
    dt = _param(params, 'dt', fam)
    a1 = _param(params, 'area1', fam, default=1.0)
    a2 = _param(params, 'area2', fam, default=1.0)
    kp = _param(params, 'k_pump', fam)
    k1, k2 = _param(params, 'k_valve1', fam), _param(params, 'k_valve2', fam)
    height = _param(params, 'height', fam, default=np.inf)
    offset = _param(params, 'offset', fam, positive=False, default=0.0)
    gain = _param(params, 'gain', fam, default=1.0)
    overflow = _param(params, 'overflow', fam, positive=False, default=0.0)
    if not 0.0 <= overflow <= 1.0:
        raise ConfigError(f'model parameter overflow is the fraction of the upper tank\'s '
                          f'overflow that reaches the lower one, in [0, 1]; got {overflow!r}')
    substeps = int(_param(params, 'substeps', fam, default=10))

    def f(x: Array, u: Array) -> Array:
        return np.array(tanks2_rates(x[0], x[1], u[0], a1, a2, kp, k1, k2, height, overflow))

    def fjac(x: Array, u: Array) -> Array:
        d1, d2 = k1 * smooth_sqrt_slope(x[0]), k2 * smooth_sqrt_slope(x[1])
        if x[0] >= height and kp * u[0] - k1 * smooth_sqrt(x[0]) > 0.0:  # spilling
            return np.array([[0.0, 0.0], [(1.0 - overflow) * d1 / a2, -d2 / a2]])
        return np.array([[-d1 / a1, 0.0], [d1 / a2, -d2 / a2]])

    return NonlinearModel(
        f=f, h=lambda x, u: np.array([gain * x[1] + offset]), n=2, m=1, p=1, dt=dt,
        f_jacobian=fjac, h_jacobian=lambda x, u: np.array([[0.0, gain]]),
        lower=np.zeros(2), upper=np.full(2, height), substeps=substeps,
        state_names=('upper', 'lower'), input_names=('pump',), output_names=('lower',),
        parameters={'area1': a1, 'area2': a2, 'k_pump': kp, 'k_valve1': k1, 'k_valve2': k2,
                    'height': height, 'offset': offset, 'gain': gain, 'overflow': overflow},
        family=fam)


#: Built-in model families: name -> factory of a parameter mapping.
NONLINEAR_MODELS: dict[str, ModelFactory] = {'tank': tank_model, 'tanks2': cascaded_tanks_model}


#: The entry-point group (``importlib.metadata``) in which a package registers model factories:
#: ``[options.entry_points] estimation_nodes.models = my_tank = my_pkg.models:my_tank``.
ENTRY_POINT_GROUP = 'estimation_nodes.models'

_FORMS = (f'name an entry point of group {ENTRY_POINT_GROUP} (installed by your package) or a '
          'module file as PATH.py:FUNCTION')
#: Module files loaded so far, by resolved path: a model rebuilt on a parameter change does
#: not run its file again.
_MODULE_FILES: dict[Path, ModuleType] = {}


def load_entry_point(spec: str) -> ModelFactory:
    """
    Return a user's model factory: an installed entry point ``NAME`` or ``PATH.py:FUNCTION``.

    ``NAME`` is looked up in the entry-point group :data:`ENTRY_POINT_GROUP` of the
    installed packages; ``PATH.py`` is a module file (relative paths from the current
    directory), run once. Anything else, such as ``os:system``, is refused before anything
    is imported. The function takes a mapping of parameters (``dt`` and the user's names)
    and must return a :class:`NonlinearModel`; what it raises becomes one ConfigError line.

    """
    path, sep, func_name = spec.rpartition(':')
    if not sep:
        return _checked_factory(spec, _installed(spec))
    if not path.endswith('.py') or not func_name.isidentifier():
        raise ConfigError(f'model.entry_point {spec!r} is neither an entry point name nor '
                          f'PATH.py:FUNCTION; {_FORMS}')
    module = _module_file(spec, Path(path))
    func = getattr(module, func_name, None)
    if not callable(func):
        raise ConfigError(f'model.entry_point {spec!r}: {path} has no function {func_name!r}')
    return _checked_factory(spec, func)


def _installed(name: str) -> Callable[..., Any]:
    """Load the entry point ``name`` of :data:`ENTRY_POINT_GROUP`; ConfigError if absent."""
    found = importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)
    chosen = [point for point in found if point.name == name]
    if not chosen:
        names = ', '.join(sorted({point.name for point in found})) or 'none installed'
        raise ConfigError(f'model.entry_point {name!r}: no entry point {name!r} in group '
                          f'{ENTRY_POINT_GROUP} (installed: {names}); {_FORMS}')
    with library_errors(f'model.entry_point {name!r}', f'loading {chosen[0].value}',
                        ConfigError):
        func = chosen[0].load()
    if not callable(func):
        raise ConfigError(f'model.entry_point {name!r}: {chosen[0].value} is not a function')
    return func  # type: ignore[no-any-return]


def _module_file(spec: str, path: Path) -> ModuleType:
    """Run the module file ``path`` once (a regular file only) and return its module."""
    resolved = regular_file(path, f'model.entry_point {spec!r}: module file',
                            ConfigError).resolve()
    if resolved in _MODULE_FILES:
        return _MODULE_FILES[resolved]
    digest = hashlib.sha256(str(resolved).encode()).hexdigest()[:16]
    name = f'_sysid_user_model_{resolved.stem}_{digest}'
    module_spec = importlib.util.spec_from_file_location(name, resolved)
    if module_spec is None or module_spec.loader is None:
        raise ConfigError(f'model.entry_point {spec!r}: {path} cannot be loaded as a module')
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[name] = module  # dataclasses and pickle look their module up by name
    try:
        with library_errors(f'model.entry_point {spec!r}', f'running {path}', ConfigError):
            module_spec.loader.exec_module(module)
    except ConfigError:
        del sys.modules[name]
        raise
    _MODULE_FILES[resolved] = module
    return module


def _checked_factory(spec: str, func: Callable[..., Any]) -> ModelFactory:
    def factory(params: Mapping[str, float]) -> NonlinearModel:
        with library_errors(f'model.entry_point {spec!r}', 'calling its factory', ConfigError):
            model = func(params)
        if not isinstance(model, NonlinearModel):
            raise ConfigError(f'model.entry_point {spec!r} must return a NonlinearModel; got '
                              f'{type(model).__name__}')
        return model
    return factory


def model_factory(kind: str) -> ModelFactory:
    """Return the factory of ``tank``, ``tanks2``, ``entry:NAME`` or ``entry:PATH.py:FUNCTION``."""
    if kind.startswith('entry:'):
        return load_entry_point(kind[len('entry:'):])
    if kind not in NONLINEAR_MODELS:
        raise ConfigError(f'nonlinear model must be one of {", ".join(NONLINEAR_MODELS)}, '
                          f'entry:NAME or entry:PATH.py:FUNCTION; got {kind!r}')
    return NONLINEAR_MODELS[kind]
