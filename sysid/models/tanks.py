"""
Built-in nonlinear model families, and users' models from entry points.

Families are factory functions of a parameter mapping (see :data:`NONLINEAR_MODELS`):
``tank`` (one tank) and ``tanks2`` (two in cascade). A user's model is an installed
``module:function`` entry point of the same signature, imported (never evaluated) by
:func:`load_entry_point`.
"""
from __future__ import annotations

import importlib
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_number
from sysid.errors import ConfigError
from sysid.models.nonlinear import ModelFactory, NonlinearModel, SQRT_FLOOR

__all__ = ['NONLINEAR_MODELS', 'TANK_PARAMETERS', 'TANKS2_PARAMETERS', 'cascaded_tanks_model',
           'load_entry_point', 'model_factory', 'tank_model']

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
                     'offset', 'substeps')


def tank_model(params: Mapping[str, float]) -> NonlinearModel:
    """
    One tank: dh/dt = (k_pump u - k_valve sqrt(h)) / area, y = h + offset.

    The level is held in [0, height]: inflow beyond a full tank overflows and is lost.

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
        return np.array([(kp * u[0] - kv * np.sqrt(max(x[0], 0.0))) / area])

    def fjac(x: Array, u: Array) -> Array:
        return np.array([[-kv / (2.0 * area * np.sqrt(max(x[0], SQRT_FLOOR)))]])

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
    dh2/dt = (k_valve1 sqrt(h1) - k_valve2 sqrt(h2)) / area2, y = h2 + offset.
    Both levels are held in [0, height]; overflow of either tank is lost.

    Parameters
    ----------
    params : mapping
        ``dt`` [s]; ``area1``, ``area2`` [m^2] (default 1); ``k_pump``; ``k_valve1``,
        ``k_valve2``; ``height`` [m] (default inf); ``offset`` [m] (default 0);
        ``substeps`` (default 10).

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
    substeps = int(_param(params, 'substeps', fam, default=10))

    def f(x: Array, u: Array) -> Array:
        q1 = k1 * np.sqrt(max(x[0], 0.0))
        return np.array([(kp * u[0] - q1) / a1, (q1 - k2 * np.sqrt(max(x[1], 0.0))) / a2])

    def fjac(x: Array, u: Array) -> Array:
        d1 = k1 / (2.0 * np.sqrt(max(x[0], SQRT_FLOOR)))
        d2 = k2 / (2.0 * np.sqrt(max(x[1], SQRT_FLOOR)))
        return np.array([[-d1 / a1, 0.0], [d1 / a2, -d2 / a2]])

    return NonlinearModel(
        f=f, h=lambda x, u: np.array([x[1] + offset]), n=2, m=1, p=1, dt=dt,
        f_jacobian=fjac, h_jacobian=lambda x, u: np.array([[0.0, 1.0]]),
        lower=np.zeros(2), upper=np.full(2, height), substeps=substeps,
        state_names=('upper', 'lower'), input_names=('pump',), output_names=('lower',),
        parameters={'area1': a1, 'area2': a2, 'k_pump': kp, 'k_valve1': k1, 'k_valve2': k2,
                    'height': height, 'offset': offset}, family=fam)


#: Built-in model families: name -> factory of a parameter mapping.
NONLINEAR_MODELS: dict[str, ModelFactory] = {'tank': tank_model, 'tanks2': cascaded_tanks_model}


def load_entry_point(spec: str) -> ModelFactory:
    """
    Import a user's model factory named ``module:function`` (imported, never evaluated).

    The function takes a mapping of parameters (``dt`` and the user's names) and returns
    a :class:`NonlinearModel`.

    """
    module_name, sep, func_name = spec.partition(':')
    if not sep or not module_name or not func_name.isidentifier():
        raise ConfigError(f'model.entry_point must be "module:function"; got {spec!r}')
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise ConfigError(f'model.entry_point {spec!r}: cannot import {module_name!r} '
                          f'({err}); install the module or fix its name') from err
    func = getattr(module, func_name, None)
    if not callable(func):
        raise ConfigError(f'model.entry_point {spec!r}: {module_name} has no function '
                          f'{func_name!r}')
    return _checked_factory(spec, func)


def _checked_factory(spec: str, func: Callable[..., Any]) -> ModelFactory:
    def factory(params: Mapping[str, float]) -> NonlinearModel:
        model = func(params)
        if not isinstance(model, NonlinearModel):
            raise ConfigError(f'model.entry_point {spec!r} must return a NonlinearModel; got '
                              f'{type(model).__name__}')
        return model
    return factory


def model_factory(kind: str) -> ModelFactory:
    """Return the factory of ``tank``, ``tanks2`` or ``entry:module:function``."""
    if kind.startswith('entry:'):
        return load_entry_point(kind[len('entry:'):])
    if kind not in NONLINEAR_MODELS:
        raise ConfigError(f'nonlinear model must be one of {", ".join(NONLINEAR_MODELS)} or '
                          f'entry:module:function; got {kind!r}')
    return NONLINEAR_MODELS[kind]
