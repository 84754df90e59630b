"""
Node parameters -> nonlinear models, simulators and estimators (EKF, UKF, RLS).

Keys, as flat ROS 2 names:

- ``model.type``: ``tank`` | ``tanks2`` | ``entry`` (besides the linear ``state_space`` and
  ``fopdt`` of :mod:`sysid.io.config`);
- ``model.entry_point`` for ``entry``: ``NAME``, an entry point of the group
  ``estimation_nodes.models`` of an installed package, or ``PATH.py:FUNCTION``, a function of
  a module file (see :func:`sysid.models.tanks.load_entry_point`); nothing else is imported;
- ``model.parameter_names`` / ``model.parameter_values``: the physical parameters, as two
  lists of equal length (ROS 2 parameters cannot be free-form maps);
- ``model.substeps``: RK4 steps per Ts (default 10);
- ``mode`` of the kalman node: ``time_varying`` | ``steady_state`` (linear models only) |
  ``ekf`` | ``ukf`` (any model; a linear one runs as f = A x + B u);
- ``ukf.alpha``, ``ukf.beta``, ``ukf.kappa``: sigma-point scaling (default 1e-3, 2, 0).
"""
from __future__ import annotations

from typing import Any, Mapping, TYPE_CHECKING, Union

from sysid.checks import as_count, as_matrix, as_number, as_positive
from sysid.errors import ConfigError
from sysid.estimators.kalman import KalmanFilter
from sysid.estimators.rls import KalmanParameterTracker, RecursiveLeastSquares
from sysid.io.config import initial_state, model_from_params, noise_from_params
from sysid.models.nonlinear import linear_as_nonlinear, NonlinearModel, with_noise_matrix
from sysid.models.statespace import LinearModel
from sysid.models.tanks import model_factory
from sysid.sim.nonlinear import NonlinearPlantSimulator
from sysid.sim.plant import PlantSimulator

if TYPE_CHECKING:
    # Imported where used: they need scipy.linalg, which a linear kalman node's start-up
    # does without (bench/NOTES.md).
    from sysid.estimators.ekf import ExtendedKalmanFilter
    from sysid.estimators.ukf import UnscentedKalmanFilter

__all__ = ['ESTIMATOR_MODES', 'NONLINEAR_TYPES', 'RLS_METHODS', 'estimator_from_params',
           'is_nonlinear', 'nonlinear_model_from_params', 'plant_model_from_params',
           'rls_from_params', 'simulator_from_params']

Params = Mapping[str, Any]
AnyModel = Union[LinearModel, NonlinearModel]
NONLINEAR_TYPES = ('tank', 'tanks2', 'entry')
ESTIMATOR_MODES = ('time_varying', 'steady_state', 'ekf', 'ukf')
RLS_METHODS = ('rls', 'kalman')


def _get(params: Params, name: str, default: Any = None) -> Any:
    value = params.get(name)
    if value is None or (isinstance(value, (list, tuple)) and len(value) == 0):
        return default
    return value


def is_nonlinear(params: Params) -> bool:
    """Return True if ``model.type`` names a nonlinear family."""
    return _get(params, 'model.type', 'state_space') in NONLINEAR_TYPES


def physical_parameters(params: Params) -> dict[str, float]:
    """Return the ``model.parameter_names`` / ``model.parameter_values`` pairs as a mapping."""
    names = _get(params, 'model.parameter_names', [])
    values = _get(params, 'model.parameter_values', [])
    if not isinstance(names, (list, tuple)) or not all(isinstance(n, str) for n in names):
        raise ConfigError(f'model.parameter_names must be a list of names, e.g. [area, '
                          f'k_pump]; got {names!r}'[:300])
    if not isinstance(values, (list, tuple)) or \
            any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in values):
        raise ConfigError(f'model.parameter_values must be a list of numbers; got '
                          f'{values!r}'[:300])
    if len(names) != len(values):
        raise ConfigError(f'model.parameter_names and model.parameter_values must have the '
                          f'same length; got {len(names)} and {len(values)}')
    if len(set(names)) != len(names):
        raise ConfigError(f'model.parameter_names repeats a name: {names!r}')
    return {name: as_number(f'model.parameter_values[{i}] ({name})', value)
            for i, (name, value) in enumerate(zip(names, values))}


def nonlinear_model_from_params(params: Params) -> NonlinearModel:
    """Build the nonlinear model of ``model.type`` tank | tanks2 | entry at ``Ts``."""
    if _get(params, 'Ts') is None:
        raise ConfigError('Ts is required (the sample period in seconds)')
    dt = as_positive('Ts', _get(params, 'Ts'), 's')
    kind = _get(params, 'model.type')
    if kind == 'entry':
        spec = _get(params, 'model.entry_point')
        if not spec:
            raise ConfigError('model.entry_point is required for model.type entry (NAME, an '
                              'installed entry point, or PATH.py:FUNCTION)')
        factory = model_factory(f'entry:{spec}')
    elif kind in NONLINEAR_TYPES:
        factory = model_factory(str(kind))
    else:
        raise ConfigError(f'model.type must be one of {", ".join(NONLINEAR_TYPES)} here; got '
                          f'{kind!r}')
    values: dict[str, float] = {'dt': dt, **physical_parameters(params)}
    substeps = _get(params, 'model.substeps')
    if substeps is not None:
        values['substeps'] = as_count('model.substeps', substeps, low=1)
    model = factory(values)
    if _get(params, 'model.G') is not None:
        model = with_noise_matrix(model, _get(params, 'model.G'))
    return model


def plant_model_from_params(params: Params) -> AnyModel:
    """Build the linear (:func:`sysid.io.config.model_from_params`) or nonlinear model."""
    return nonlinear_model_from_params(params) if is_nonlinear(params) \
        else model_from_params(params)


def simulator_from_params(params: Params, model: AnyModel, seed: int | None
                          ) -> PlantSimulator | NonlinearPlantSimulator:
    """Build the plant's simulator (same noise draws for both kinds)."""
    noise = noise_from_params(params, model, require_r_definite=False)  # type: ignore[arg-type]
    x0 = initial_state(params, model)  # type: ignore[arg-type]
    if isinstance(model, NonlinearModel):
        return NonlinearPlantSimulator(model, noise.Q, noise.R, x0=x0, seed=seed)
    return PlantSimulator(model, noise.Q, noise.R, x0=x0, seed=seed)


def estimator_from_params(params: Params, x0: Any = None, P0: Any = None
                          ) -> KalmanFilter | ExtendedKalmanFilter | UnscentedKalmanFilter:
    """
    Build the kalman node's estimator: linear filter, EKF or UKF by ``mode``.

    Parameters
    ----------
    params : mapping
        The node's flat parameters.
    x0, P0 : array_like, optional
        Override the prior (a model update keeps the running estimate).

    """
    mode = str(_get(params, 'mode', 'time_varying'))
    if mode not in ESTIMATOR_MODES:
        raise ConfigError(f'mode must be one of {", ".join(ESTIMATOR_MODES)}; got {mode!r}')
    model = plant_model_from_params(params)
    noise = noise_from_params(params, model, require_r_definite=True)  # type: ignore[arg-type]
    start = initial_state(params, model) if x0 is None else x0  # type: ignore[arg-type]
    prior = P0
    if prior is None and _get(params, 'P0') is not None:
        prior = as_matrix('P0', _get(params, 'P0'), rows=model.n, cols=model.n)
    if mode in ('time_varying', 'steady_state'):
        if isinstance(model, NonlinearModel):
            raise ConfigError(f'mode {mode} needs a linear model; use mode ekf or ukf for '
                              f'model.type {_get(params, "model.type")}')
        return KalmanFilter(model, noise.Q, noise.R, x0=start, P0=prior, mode=mode)
    nl = model if isinstance(model, NonlinearModel) else linear_as_nonlinear(model)
    if mode == 'ekf':
        from sysid.estimators.ekf import ExtendedKalmanFilter
        return ExtendedKalmanFilter(nl, noise.Q, noise.R, x0=start, P0=prior)
    from sysid.estimators.ukf import UKF_DEFAULTS, UnscentedKalmanFilter
    return UnscentedKalmanFilter(
        nl, noise.Q, noise.R, x0=start, P0=prior,
        alpha=_get(params, 'ukf.alpha', UKF_DEFAULTS[0]),
        beta=_get(params, 'ukf.beta', UKF_DEFAULTS[1]),
        kappa=_get(params, 'ukf.kappa', UKF_DEFAULTS[2]))


def rls_from_params(params: Params) -> RecursiveLeastSquares | KalmanParameterTracker:
    """
    Build the rls node's estimator: recursive least squares or the random-walk tracker.

    Reads ``Ts``, ``method``, ``order.na``, ``order.nb``, ``delay`` [samples],
    ``forgetting`` (rls), ``tracker.q`` and ``tracker.r`` (kalman) and ``P0``.

    """
    method = str(_get(params, 'method', 'rls'))
    if method not in RLS_METHODS:
        raise ConfigError(f'method must be one of {", ".join(RLS_METHODS)}; got {method!r}')
    common = {'na': _get(params, 'order.na', 1), 'nb': _get(params, 'order.nb', 1),
              'delay': _get(params, 'delay', 0), 'dt': _get(params, 'Ts')}
    if common['dt'] is None:
        raise ConfigError('Ts is required (the sample period in seconds)')
    if method == 'rls':
        return RecursiveLeastSquares(**common, forgetting=_get(params, 'forgetting', 0.99),
                                     P0=_get(params, 'P0', 1e4))
    return KalmanParameterTracker(**common, q=_get(params, 'tracker.q', 1e-8),
                                  r=_get(params, 'tracker.r', 1e-2),
                                  P0=_get(params, 'P0', 1e2))

