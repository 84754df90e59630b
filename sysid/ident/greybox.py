"""
Grey-box identification of nonlinear models by output error.

The model family is a factory of named physical parameters (``tank``, ``tanks2`` or a
user's ``entry:NAME`` or ``entry:PATH.py:FUNCTION``, see :mod:`sysid.models.tanks`). The free
parameters and the free initial states minimise the sum of squared output errors

    V(theta) = sum_k (y_k - h(x_k(theta), u_k))^2,   x_{k+1} = f_d(x_k, u_k; theta),

of the noise-free simulation from x_0 over the estimation part of the record (scipy
``least_squares``, trust-region reflective with bounds). What makes it hold on real records:

- **Scaled coordinates.** Positive constants (flows, areas, height, sensor gain) are
  fitted as their logarithms, so a start off by a factor of ten is as near as one off by
  ten per cent; the overflow fraction is bounded to [0, 1]; the levels to their bounds.
- **Several starts.** The given start (``sysid fit``: the equation-error fit,
  :func:`equation_error_start`) and ``starts - 1`` random ones around it (the flows
  scaled by log-normal factors, 3 at one standard deviation, seeded) are screened by
  their free-run cost; the given start and the best-screened others, :data:`REFINED_STARTS`
  in all, are refined (the others first for a few iterations, then on only when they
  come near the best); the lowest final cost is kept. Every start's outcome is in
  :attr:`GreyBoxFit.starts`.
- **What the data do not determine is named.** Before fitting, the Jacobian of the
  output errors in the scaled coordinates (each column normalised) is checked: a column
  of zeros (a height the levels never reach) or a condition number beyond
  :data:`MAX_CONDITION` (``area`` free beside the flows it divides) names the parameter
  that spans the smallest singular direction; it is fixed at its start with a note and
  the fit goes on (``strict=True`` refuses instead).
- **Fast runs.** The built-in tank families run compiled
  (:mod:`sysid.models.tank_runs`), a user's model through its own steps.

Intervals: the covariance s^2 (J^T J)^-1 at the optimum in the model's own units, with
s^2 = V / (N - d) (white output errors assumed; with process noise the errors are coloured
and the intervals too narrow), J by central differences, and the t(N - d) 97.5 % quantile.
Validation: the model runs freely over the whole record (estimation part and the held-out
tail) and the tail gives the NRMSE fit and the RMS error.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy import optimize, stats

from sysid.checks import as_number, as_vector
from sysid.errors import ConfigError, IdentificationError, SysidError
from sysid.ident.validation.measures import nrmse_fit
from sysid.models.nonlinear import ModelFactory, NonlinearModel

__all__ = ['GreyBoxFit', 'MAX_CONDITION', 'POSITIVE_PARAMETERS', 'REFINED_STARTS',
           'StartOutcome', 'default_free', 'equation_error_start', 'fit_greybox', 'free_run']

Array = NDArray[np.float64]

#: Parameters that must stay > 0: fitted as their logarithms.
POSITIVE_PARAMETERS = ('area', 'area1', 'area2', 'k_pump', 'k_valve', 'k_valve1', 'k_valve2',
                       'height', 'gain')
#: Parameters that are fractions, bounded to [0, 1].
FRACTIONS = ('overflow',)
#: Flow constants the random starts scale (a grid of the others would not find more).
_SCALED_BY_STARTS = ('k_pump', 'k_valve', 'k_valve1', 'k_valve2')
#: Starts refined: the given one and the best others by their screened free-run cost.
REFINED_STARTS = 3
#: Iterations (per unknown) of the best-screened start, and of the probe of each other.
FULL_ITERATIONS, PROBE_ITERATIONS = 30, 3
#: Condition number of the column-normalised Jacobian beyond which a parameter is not
#: determined by the data (finite differences resolve about 1e-8 of a cost's change).
MAX_CONDITION = 1e6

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
class StartOutcome:
    """
    One start of :func:`fit_greybox`.

    Attributes
    ----------
    start : dict of str to float
        The fitted quantities at the start.
    start_rms : float
        RMS output error of the free run from it (estimation part).
    rms : float or None
        RMS output error after refinement; None when the screening left it out.
    evaluations : int
        Free runs the refinement took (0 when not refined).

    """

    start: dict[str, float]
    start_rms: float
    rms: float | None
    evaluations: int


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
        Warnings (a parameter at its bound, one the data do not determine).
    undetermined : dict of str to str
        Quantities asked to be free that the data do not determine, with the reason; each
        was held at its start.
    starts : tuple of StartOutcome
        Every start, in the order tried.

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
    undetermined: dict[str, str] = field(default_factory=dict)
    starts: tuple[StartOutcome, ...] = field(default=())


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



def equation_error_start(u: Any, y: Any, dt: float, offset: float = 0.0,
                         gain: float = 1.0) -> tuple[float, float]:
    """
    Return k_pump, k_valve (area 1) of one tank from least squares on the measured level.

    The slope of h = (y - offset) / gain regressed on u and -sqrt(h): the equation-error
    fit that starts the output-error one (``sysid fit`` uses it for both families; for two
    tanks in series the lower one sees the same steady flows).

    """
    level = np.clip((as_vector('y', y) - offset) / gain, 0.0, None)
    uu = np.asarray(u, dtype=float).reshape(level.size, -1)[:, 0]
    rows = np.column_stack([uu[:-1], -np.sqrt(level[:-1])])
    coef, *_ = np.linalg.lstsq(rows, np.diff(level) / dt, rcond=None)
    k_pump, k_valve = float(coef[0]), float(coef[1])
    if not (k_pump > 0 and k_valve > 0):
        raise IdentificationError(
            'cannot start the flows from the data (a least-squares slope fit gave '
            'non-positive k_pump or k_valve); give --param k_pump=.. --param k_valve=..')
    return k_pump, k_valve


def _build(factory: ModelFactory, params: Mapping[str, float]) -> NonlinearModel:
    try:
        return factory(params)
    except SysidError:
        raise
    except (ArithmeticError, ValueError, TypeError) as err:
        raise IdentificationError(f'the model could not be built with parameters '
                                  f'{dict(params)!r}: {err}') from err


class _Problem:
    """The output-error problem in scaled coordinates z of the free quantities."""

    def __init__(self, factory: ModelFactory, params: dict[str, float], u: Array, y: Array,
                 free: tuple[str, ...], x_start: Array, x_free: list[int], n_est: int,
                 family: str, output: int, model0: NonlinearModel) -> None:
        self.factory, self.params, self.u, self.y = factory, params, u, y
        self.free, self.x_start, self.x_free = free, x_start, x_free
        self.n_est, self.family, self.output = n_est, family, output
        self.names = free + tuple(f'x0[{i}]' for i in x_free)
        self.log = np.array([n in POSITIVE_PARAMETERS for n in free] + [False] * len(x_free))
        self.lower, self.upper = self._bounds(model0)
        self._compiled = self._compiled_runner(factory, family)
        self.runs = 0

    def _bounds(self, model0: NonlinearModel) -> tuple[Array, Array]:
        lower = [-np.inf if log else (0.0 if n in FRACTIONS else -np.inf)
                 for n, log in zip(self.free, self.log)]
        upper = [1.0 if n in FRACTIONS else np.inf for n in self.free]
        for i in self.x_free:
            lower.append(model0.lower[i] if model0.lower is not None else -np.inf)
            upper.append(model0.upper[i] if model0.upper is not None else np.inf)
        return np.array(lower, dtype=float), np.array(upper, dtype=float)

    @staticmethod
    def _compiled_runner(factory: ModelFactory, family: str) -> Callable[..., Any] | None:
        from sysid.models.tanks import NONLINEAR_MODELS
        if NONLINEAR_MODELS.get(family) is not factory:
            return None
        from sysid.models.tank_runs import compiled_free_run  # numba: only for a fit
        return compiled_free_run

    def values(self, z: Array) -> Array:
        """Return the free quantities in the model's units."""
        return np.where(self.log, np.exp(np.minimum(z, 700.0)), z)

    def to_z(self, values: Array) -> Array:
        """Return the scaled coordinates of the free quantities."""
        return np.where(self.log, np.log(np.maximum(values, 1e-300)), values)

    def unpack(self, values: Array) -> tuple[dict[str, float], Array]:
        """Return every model parameter and the initial state for these free values."""
        trial = dict(self.params)
        trial.update(zip(self.free, (float(v) for v in values[:len(self.free)])))
        start = self.x_start.copy()
        start[self.x_free] = values[len(self.free):]
        return trial, start

    def simulate(self, values: Array, samples: int | None = None) -> Array:
        """Return the free-run output over the first ``samples`` samples (all by default)."""
        self.runs += 1
        trial, start = self.unpack(values)
        u = self.u[:samples]
        if self._compiled is not None:
            _build(self.factory, trial)  # the factory's checks (overflow in [0, 1], ...)
            if self.output == 0:
                return np.asarray(self._compiled(self.family, trial, u, start))
        mdl = _build(self.factory, trial)
        return free_run(mdl, u, mdl.clip(start))[:, self.output]

    def residuals(self, z: Array) -> Array:
        error = self.y[:self.n_est] - self.simulate(self.values(z), self.n_est)
        # A run that diverged is a poor fit, not an error: the optimizer steps back.
        return np.where(np.isfinite(error), error, 1e10)

    def jacobian(self, z: Array) -> Array:
        """Return the Jacobian of the residuals in z by central differences, (n_est, d)."""
        # Small: the levels switch at the height (clip, spill), so the output is kinked in
        # it, and a wide step straddles more switches and blurs a direction of no change.
        step = 1e-7 * np.maximum(1.0, np.abs(z))
        columns = []
        for i in range(z.size):
            up, down = z.copy(), z.copy()
            up[i] = min(z[i] + step[i], self.upper[i])
            down[i] = max(z[i] - step[i], self.lower[i])
            columns.append((self.residuals(up) - self.residuals(down)) / (up[i] - down[i]))
        return np.column_stack(columns)


def fit_greybox(factory: ModelFactory, parameters: Mapping[str, Any], u: Any, y: Any, *,
                free: Sequence[str], x0: Any = None, free_x0: Sequence[int] | bool = True,
                validation_fraction: float = 1.0 / 3.0, family: str = 'nonlinear',
                output: int = 0, strict: bool = False, starts: int = 8, seed: int = 0,
                progress: Callable[[str], None] | None = None) -> GreyBoxFit:
    """
    Fit named parameters and initial states of a nonlinear model by output error.

    Parameters
    ----------
    factory : callable
        Model factory of a parameter mapping (``NONLINEAR_MODELS[name]`` or an entry point).
    parameters : mapping of str to float
        Every parameter the factory needs (``dt`` included): starting values of the free
        ones, the values of the fixed ones. A free ``height`` should start at or below the
        highest level measured (``sysid fit`` does): above it, the data say nothing of it.
    u : (N,) or (N, m) array_like
        Inputs.
    y : (N,) array_like
        Measured output number ``output`` of the model.
    free : sequence of str
        Parameters to fit (e.g. ``k_pump``, ``k_valve``, ``offset``, ``height``, ``gain``,
        ``overflow``).
    x0 : (n,) array_like, optional
        Initial state (start value if free); default: the first measurement for every state.
    free_x0 : bool or sequence of int
        Which initial states to fit: True all, False none, or their indices.
    validation_fraction : float
        Share of the record held out at the end, 0 <= f < 1.
    family : str
        Name for the report and the params file (``tank``, ``tanks2`` run compiled).
    output : int
        Which model output y is.
    strict : bool
        Refuse (IdentificationError) when the data do not determine a free quantity,
        instead of holding it at its start with a note.
    starts : int
        Starts screened (the given one and ``starts - 1`` random ones), >= 1.
    seed : int
        Seed of the random starts.
    progress : callable, optional
        Called with a line after the check and after each refined start.

    Returns
    -------
    GreyBoxFit
        Estimates, standard deviations, 95 % intervals, validation and every start.

    """
    problem, _ = _problem(factory, parameters, u, y, free, x0, free_x0, validation_fraction,
                          family, output)
    say = progress or (lambda line: None)
    undetermined: dict[str, str] = {}
    best: Any = None
    outcomes: tuple[StartOutcome, ...] = ()
    # Checked at the start, and again at the optimum: a direction the data do not
    # determine may show only near it (a scale of the levels against the sensor gain).
    for where in ('start', 'optimum'):
        z = problem.to_z(_start_values(problem)) if best is None else best.x
        held = _undetermined(problem, z)
        if held and strict:
            raise IdentificationError(
                'the data do not determine '
                + '; '.join(f'{name} ({why})' for name, why in held.items())
                + '; fix them (--param) or excite more levels')
        if held:
            undetermined.update(held)
            say(f'grey-box: held at their start, not determined by the data at the {where}: '
                + '; '.join(f'{name} ({why})' for name, why in held.items()))
            problem, _ = _problem(factory, parameters, u, y,
                                  [n for n in problem.free if n not in held], x0,
                                  [i for i in problem.x_free if f'x0[{i}]' not in held],
                                  validation_fraction, family, output)
            if not problem.names:
                raise IdentificationError('the data determine none of the free quantities; '
                                          'free others or excite more levels')
        elif best is not None:
            break
        best, outcomes = _refine_starts(problem, max(int(starts), 1), seed, say)
    return _result(problem, best, outcomes, undetermined)


def _problem(factory: ModelFactory, parameters: Mapping[str, Any], u: Any, y: Any,
             free: Sequence[str], x0: Any, free_x0: Sequence[int] | bool,
             validation_fraction: float, family: str,
             output: int) -> tuple[_Problem, NonlinearModel]:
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
    level = (yy[0] - params.get('offset', 0.0)) / params.get('gain', 1.0)
    x_start = np.full(model0.n, level) if x0 is None else as_vector('x0', x0, model0.n)
    x_start = model0.clip(x_start)
    x_free = list(range(model0.n)) if free_x0 is True else [] if free_x0 is False else \
        [int(i) for i in free_x0]
    n_est = int(round(yy.size * (1.0 - validation_fraction)))
    if n_est - len(free) - len(x_free) < 10:
        raise IdentificationError(f'{n_est} estimation samples are too few for '
                                  f'{len(free) + len(x_free)} unknowns')
    return _Problem(factory, params, uu, yy, free, x_start, x_free, n_est, family, output,
                    model0), model0


def _undetermined(problem: _Problem, z: Array) -> dict[str, str]:
    """Name the free quantities the data do not determine at ``z``, with the reason."""
    jac = problem.jacobian(z)
    held: dict[str, str] = {}
    active = list(range(len(problem.names)))
    while active:
        cols = jac[:, active]
        norms = np.linalg.norm(cols, axis=0)
        if not np.all(np.isfinite(norms)):
            break
        dead = [i for i, norm in zip(active, norms) if norm <= 1e-9 * max(norms.max(), 1e-300)]
        if dead:
            for i in dead:
                held[problem.names[i]] = 'it does not change the output over the record'
                active.remove(i)
            continue
        _, singular, vt = np.linalg.svd(cols / norms, full_matrices=False)
        condition = singular[0] / max(singular[-1], 1e-300)
        if condition <= MAX_CONDITION:
            break
        weights = np.abs(vt[-1])
        worst = active[int(np.argmax(weights))]
        partners = [problem.names[i] for i, w in zip(active, weights)
                    if w > 0.3 and i != worst]
        held[problem.names[worst]] = (
            f'not separable from {", ".join(partners) or "the others"}: the scaled '
            f'Jacobian has condition number {condition:.2g}')
        active.remove(worst)
    return held


def _start_values(problem: _Problem) -> Array:
    return np.array([problem.params[n] for n in problem.free]
                    + [problem.x_start[i] for i in problem.x_free])


def _random_starts(problem: _Problem, count: int, seed: int) -> list[Array]:
    z0 = np.clip(problem.to_z(_start_values(problem)), problem.lower, problem.upper)
    rng = np.random.default_rng(seed)
    scaled = np.array([n in _SCALED_BY_STARTS for n in problem.free]
                      + [False] * len(problem.x_free))
    out = [z0]
    for _ in range(count - 1):
        out.append(np.where(scaled, z0 + rng.normal(0.0, math.log(3.0), z0.size), z0))
    return out


def _rms(residuals: Array) -> float:
    return float(np.sqrt(np.mean(residuals ** 2)))


def _least_squares(problem: _Problem, z: Array, iterations: int) -> Any:
    return optimize.least_squares(
        problem.residuals, z, jac='2-point', bounds=(problem.lower, problem.upper),
        x_scale='jac', method='trf', xtol=1e-10, ftol=1e-12, gtol=1e-10,
        max_nfev=iterations * z.size)


def _refine_starts(problem: _Problem, count: int, seed: int,
                   say: Callable[[str], None]) -> tuple[Any, tuple[StartOutcome, ...]]:
    candidates = _random_starts(problem, count, seed)
    screened = [_rms(problem.residuals(z)) for z in candidates]
    # The given start is refined in any case: a start's own cost says little of where its
    # refinement ends (an equation-error start screened last reached the optimum).
    chosen = [0] + sorted(range(1, count), key=lambda i: screened[i])[:REFINED_STARTS - 1]
    refined: dict[int, Any] = {}
    for rank, i in enumerate(chosen, 1):
        before = problem.runs
        # The given start gets the full budget; the others a probe, continued only when
        # it comes within twice the best RMS so far (a poor start costs little).
        res = _least_squares(problem, candidates[i], FULL_ITERATIONS if rank == 1
                             else PROBE_ITERATIONS)
        best = min((r.cost for r in refined.values()), default=math.inf)
        if rank > 1 and res.status == 0 and res.cost < 4.0 * best:
            res = _least_squares(problem, res.x, FULL_ITERATIONS)
        res.runs = problem.runs - before
        refined[i] = res
        say(f'grey-box: start {rank} of {len(chosen)} (of {count} screened): RMS '
            f'{screened[i]:.4g} -> {_rms(refined[i].fun):.4g} in {refined[i].runs} runs')
    outcomes = tuple(StartOutcome(
        start=dict(zip(problem.names, map(float, problem.values(z)))), start_rms=screened[i],
        rms=_rms(refined[i].fun) if i in refined else None,
        evaluations=refined[i].runs if i in refined else 0)
        for i, z in enumerate(candidates))
    best = min(refined.values(), key=lambda res: float(res.cost))
    return best, outcomes


def _result(problem: _Problem, best: Any, outcomes: tuple[StartOutcome, ...],
            undetermined: dict[str, str]) -> GreyBoxFit:
    z = best.x
    values = problem.values(z)
    names, n_est = problem.names, problem.n_est
    dof = n_est - len(names)
    residuals = problem.residuals(z)
    sigma2 = float(residuals @ residuals / dof)
    # Back to the model's units: dz = dp / p for a logarithmic coordinate.
    jac = problem.jacobian(z) / np.where(problem.log, values, 1.0)
    cov = sigma2 * np.linalg.pinv(jac.T @ jac)
    std = {n: float(np.sqrt(max(cov[i, i], 0.0))) for i, n in enumerate(names)}
    quant = float(stats.t.ppf(0.975, dof))
    estimate = {n: float(values[i]) for i, n in enumerate(names)}
    ci = {n: (estimate[n] - quant * std[n], estimate[n] + quant * std[n]) for n in names}
    notes = [f'{n} is at its bound {bound:g}' for i, n in enumerate(names)
             for bound in (problem.lower[i], problem.upper[i])
             if not problem.log[i] and math.isfinite(bound)
             and abs(z[i] - bound) <= 1e-9 * max(1.0, abs(bound))]
    notes += [f'{n} held at its start: the data do not determine it ({why})'
              for n, why in undetermined.items()]
    fitted, start = problem.unpack(values)
    y_sim = problem.simulate(values)
    yy = problem.y
    n_val = yy.size - n_est
    return GreyBoxFit(
        family=problem.family, parameters=fitted, free=names, estimate=estimate, std=std,
        ci=ci, x0=start, sigma2=sigma2, n_estimation=n_est, n_validation=n_val,
        nrmse_estimation=nrmse_fit(yy[:n_est], y_sim[:n_est]),
        nrmse_validation=nrmse_fit(yy[n_est:], y_sim[n_est:]) if n_val > 1 else None,
        rms_validation=_rms(yy[n_est:] - y_sim[n_est:]) if n_val else None,
        y_sim=y_sim, notes=tuple(notes), undetermined=dict(undetermined), starts=outcomes)
