"""
Grey-box identification of nonlinear models by output error.

The model family is a factory of named physical parameters (``tank``, ``tanks2`` or a
user's ``entry:NAME`` or ``entry:PATH.py:FUNCTION``, see :mod:`sysid.models.tanks`). The free
parameters and the free initial states minimise the sum of squared output errors

    V(theta) = sum_k (y_k - h(x_k(theta), u_k))^2,   x_{k+1} = f_d(x_k, u_k; theta),

of the noise-free simulation from x_0 over the estimation part of the record (scipy
``least_squares``, trust-region reflective with bounds, Jacobian by central differences
scaled per parameter). Intervals: the covariance s^2 (J^T J)^-1 at the optimum with
s^2 = V / (N - d) (white output errors assumed; with process noise the errors are coloured
and the intervals too narrow), and the t(N - d) 97.5 % quantile. Validation: the model
runs freely over the whole record (estimation part and the held-out tail) and the tail
gives the NRMSE fit and the RMS error.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy import optimize, stats

from sysid.checks import as_number, as_vector
from sysid.errors import ConfigError, IdentificationError, SysidError
from sysid.ident.validation import nrmse_fit
from sysid.models.nonlinear import ModelFactory, NonlinearModel

__all__ = ['GreyBoxFit', 'KINKED_PARAMETERS', 'POSITIVE_PARAMETERS', 'default_free', 'fit_greybox',
           'free_run']

Array = NDArray[np.float64]

#: Parameters that must stay > 0 (a lower bound of zero for the optimizer).
POSITIVE_PARAMETERS = ('area', 'area1', 'area2', 'k_pump', 'k_valve', 'k_valve1', 'k_valve2',
                       'height')

#: Parameters held at their start in a first pass (see :func:`fit_greybox`).
KINKED_PARAMETERS = ('height',)

_DEFAULT_FREE = {'tank': ('k_pump', 'k_valve'), 'tanks2': ('k_pump', 'k_valve1', 'k_valve2')}


def default_free(family: str) -> tuple[str, ...]:
    """
    Return the parameters a family frees by default.

    Areas are not among them: the level equations depend on k/area only, so with the
    areas free the flows would not be identifiable from levels (the areas are known
    geometry).

    """
    return _DEFAULT_FREE.get(family, ())


@dataclass(frozen=True)
class GreyBoxFit:
    """
    Result of :func:`fit_greybox`.

    Attributes
    ----------
    family : str
        Model family name (``tank``, ``tanks2``, ``entry:NAME``, ``entry:PATH.py:FUNCTION``).
    parameters : dict of str to float
        Every model parameter at the optimum (fixed ones as given).
    free : tuple of str
        Names of the fitted quantities: free parameters, then ``x0[i]`` initial states.
    estimate, std : dict of str to float
        Estimate and standard deviation of each fitted quantity.
    ci : dict of str to (float, float)
        95 % intervals.
    x0 : (n,) ndarray
        Initial state of the fit.
    sigma2 : float
        Residual variance V / (N - d) [output units^2].
    n_estimation, n_validation : int
        Samples used for the fit and held out.
    nrmse_estimation : float
        Fit [%] of the free-run simulation on the estimation part.
    nrmse_validation, rms_validation : float or None
        Fit [%] and RMS error of the free run on the validation part (None without one).
    y_sim : (N,) ndarray
        Free-run simulated output over the whole record (first output).
    notes : tuple of str
        Warnings (a parameter at its bound, a poorly determined parameter).

    """

    family: str
    parameters: dict[str, float]
    free: tuple[str, ...]
    estimate: dict[str, float]
    std: dict[str, float]
    ci: dict[str, tuple[float, float]]
    x0: Array
    sigma2: float
    n_estimation: int
    n_validation: int
    nrmse_estimation: float
    nrmse_validation: float | None
    rms_validation: float | None
    y_sim: Array
    notes: tuple[str, ...] = field(default=())


def free_run(model: NonlinearModel, u: Array, x0: Array) -> Array:
    """
    Noise-free simulation: outputs h(x_k, u_k), (N, p), from x_0 = x0.

    Parameters
    ----------
    model : NonlinearModel
        The model.
    u : (N, m) ndarray
        Inputs.
    x0 : (n,) ndarray
        Initial state.

    """
    x = model.clip(np.asarray(x0, dtype=float))
    out = np.empty((len(u), model.p))
    for k, u_k in enumerate(u):
        out[k] = model.output(x, u_k)
        x = model.step(x, u_k)
    return out


def _build(factory: ModelFactory, params: Mapping[str, float]) -> NonlinearModel:
    try:
        return factory(params)
    except SysidError:
        raise
    except (ArithmeticError, ValueError, TypeError) as err:
        raise IdentificationError(f'the model could not be built with parameters '
                                  f'{dict(params)!r}: {err}') from err


def fit_greybox(factory: ModelFactory, parameters: Mapping[str, Any], u: Any, y: Any, *,
                free: Sequence[str], x0: Any = None, free_x0: Sequence[int] | bool = True,
                validation_fraction: float = 1.0 / 3.0, family: str = 'nonlinear',
                output: int = 0) -> GreyBoxFit:
    """
    Fit named parameters and initial states of a nonlinear model by output error.

    A free saturation level (``height``) makes the cost kinked: where the simulated levels
    never reach it, its gradient is zero and the optimizer wanders off. So the fit runs in
    two passes, first with ``height`` held at its start value, then with everything free;
    start it at or below the highest level measured (``sysid fit`` does).

    Parameters
    ----------
    factory : callable
        Model factory of a parameter mapping (``NONLINEAR_MODELS[name]`` or an entry point).
    parameters : mapping of str to float
        Every parameter the factory needs (``dt`` included): starting values of the free
        ones, the values of the fixed ones.
    u : (N,) or (N, m) array_like
        Inputs.
    y : (N,) array_like
        Measured output number ``output`` of the model.
    free : sequence of str
        Parameters to fit (e.g. ``k_pump``, ``k_valve``, ``offset``, ``height``).
    x0 : (n,) array_like, optional
        Initial state (start value if free); default: the first measurement for every state.
    free_x0 : bool or sequence of int
        Which initial states to fit: True all, False none, or their indices.
    validation_fraction : float
        Share of the record held out at the end, 0 <= f < 1.
    family : str
        Name for the report and the params file.
    output : int
        Which model output y is.

    Returns
    -------
    GreyBoxFit
        Estimates, standard deviations, 95 % intervals and validation.

    """
    held = [name for name in free if name in KINKED_PARAMETERS]
    if held and len(held) < len(free):
        first = _fit_once(factory, parameters, u, y, free=[n for n in free if n not in held],
                          x0=x0, free_x0=free_x0, validation_fraction=validation_fraction,
                          family=family, output=output, check=False)
        parameters, x0 = first.parameters, first.x0
    return _fit_once(factory, parameters, u, y, free=free, x0=x0, free_x0=free_x0,
                     validation_fraction=validation_fraction, family=family, output=output,
                     check=True)


def _fit_once(factory: ModelFactory, parameters: Mapping[str, Any], u: Any, y: Any, *,
              free: Sequence[str], x0: Any, free_x0: Sequence[int] | bool,
              validation_fraction: float, family: str, output: int,
              check: bool) -> GreyBoxFit:
    params = {key: float(as_number(f'parameter {key}', val)) for key, val in parameters.items()}
    free = tuple(free)
    for name in free:
        if name not in params:
            raise ConfigError(f'free parameter {name!r} has no starting value; give it among '
                              f'the parameters ({", ".join(sorted(params))})')
    if not 0 <= validation_fraction < 1:
        raise ConfigError(f'validation fraction must be in [0, 1); got {validation_fraction!r}')
    model0 = _build(factory, params)
    uu = np.asarray(u, dtype=float).reshape(len(np.asarray(u)), -1)
    yy = as_vector('y', y)
    if uu.shape != (yy.size, model0.m):
        raise ConfigError(f'u must have shape ({yy.size}, {model0.m}); got {uu.shape}')
    x_start = np.full(model0.n, yy[0] - params.get('offset', 0.0)) if x0 is None else \
        as_vector('x0', x0, model0.n)
    x_start = model0.clip(x_start)
    x_free = list(range(model0.n)) if free_x0 is True else [] if free_x0 is False else \
        [int(i) for i in free_x0]
    n_est = int(round(yy.size * (1.0 - validation_fraction)))
    dof = n_est - len(free) - len(x_free)
    if dof < 10:
        raise IdentificationError(f'{n_est} estimation samples are too few for '
                                  f'{len(free) + len(x_free)} unknowns')

    def unpack(theta: Array) -> tuple[NonlinearModel, Array]:
        trial = dict(params)
        trial.update(zip(free, theta[:len(free)]))
        start = x_start.copy()
        start[x_free] = theta[len(free):]
        return _build(factory, trial), start

    def residuals(theta: Array) -> Array:
        mdl, start = unpack(theta)
        return yy[:n_est] - free_run(mdl, uu[:n_est], start)[:, output]

    theta0 = np.array([params[n] for n in free] + [x_start[i] for i in x_free])
    lower = np.array([0.0 if n in POSITIVE_PARAMETERS else -np.inf for n in free]
                     + [model0.lower[i] if model0.lower is not None else -np.inf
                        for i in x_free])
    upper = np.full(theta0.size, np.inf)
    theta0 = np.clip(theta0, lower + 1e-12 * np.maximum(1.0, np.abs(theta0)), upper)
    scale = np.maximum(np.abs(theta0), 1e-3)
    # Central differences: one-sided ones bias the Jacobian, hence the intervals.
    res = optimize.least_squares(residuals, theta0, jac='3-point', bounds=(lower, upper),
                                 x_scale=scale, method='trf', xtol=1e-10, ftol=1e-12,
                                 gtol=1e-10, max_nfev=200 * theta0.size)
    theta = res.x
    sigma2 = float(2.0 * res.cost / dof)
    info = res.jac.T @ res.jac
    scaled = info / np.outer(scale, scale)
    if check and (not np.all(np.isfinite(info)) or np.linalg.cond(scaled) > 1e12):
        raise IdentificationError(
            f'the data do not determine {", ".join(free)} and the initial states separately '
            '(singular Jacobian); fix some of them or excite more levels')
    cov = sigma2 * np.linalg.pinv(info)
    names = free + tuple(f'x0[{i}]' for i in x_free)
    std = {n: float(np.sqrt(max(cov[i, i], 0.0))) for i, n in enumerate(names)}
    quant = float(stats.t.ppf(0.975, dof))
    estimate = {n: float(theta[i]) for i, n in enumerate(names)}
    ci = {n: (estimate[n] - quant * std[n], estimate[n] + quant * std[n]) for n in names}
    notes = tuple(f'{n} is at its bound {lower[i]:g}' for i, n in enumerate(names)
                  if np.isfinite(lower[i]) and theta[i] <= lower[i] + 1e-9 * scale[i])
    model, start = unpack(theta)
    y_sim = free_run(model, uu, start)[:, output]
    n_val = yy.size - n_est
    val_fit = nrmse_fit(yy[n_est:], y_sim[n_est:]) if n_val > 1 else None
    val_rms = float(np.sqrt(np.mean((yy[n_est:] - y_sim[n_est:]) ** 2))) if n_val else None
    fitted = dict(params)
    fitted.update(zip(free, theta[:len(free)]))
    return GreyBoxFit(family=family, parameters=fitted, free=names, estimate=estimate, std=std,
                      ci=ci, x0=start, sigma2=sigma2, n_estimation=n_est, n_validation=n_val,
                      nrmse_estimation=nrmse_fit(yy[:n_est], y_sim[:n_est]),
                      nrmse_validation=val_fit, rms_validation=val_rms, y_sim=y_sim,
                      notes=notes)
