"""
The two FOPDT fitting methods behind :func:`sysid.ident.fopdt.fit.fit_fopdt`.

'oe': ARX delay search, then output-error refinement of T, K, tau and x0 on the exactly
sampled model (``scipy.optimize.least_squares``). 'euler-ls': the course's Euler least
squares with a given delay. Both work on a :class:`FitSplit`, the record cut into its
estimation part with the delay range that part can support.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable

import numpy as np
from numpy.typing import NDArray
from scipy import optimize

from sysid.errors import IdentificationError
from sysid.ident.arx import arx_delay_scan, first_order_arx
from sysid.ident.data import IOData
from sysid.ident.fopdt.euler import euler_fopdt_ls
from sysid.ident.fopdt.output_error import OutputErrorProblem
from sysid.ident.fopdt.uncertainty import euler_covariance
from sysid.models.fopdt import simulate_fopdt
from sysid.timebase import split_samples

__all__ = ['FitSplit', 'OeFit', 'fit_euler', 'fit_oe']

Array = NDArray[np.float64]
Progress = Callable[[float, str], None]


@dataclass(frozen=True)
class FitSplit:
    """The record to fit: data, estimation samples 0..n_est-1, delay range, notes."""

    data: IOData
    n_est: int
    d_max: int
    notes: tuple[str, ...]


def _start_from_arx(a: float, b: float, dt: float) -> tuple[float, float]:
    a = min(max(a, 0.01), 1.0 - 1e-6)  # a start only: keep it a stable, positive pole
    T = -dt / math.log(a)
    return T, b / (T * (1.0 - a))


#: An intercept in the first-order ARX whose F statistic exceeds this (|t| > 5) means the
#: record sits at an operating point: the fit then estimates the output offset. Below it
#: the record is taken as deviations, as fits of simulated plants at rest have it.
OFFSET_F = 25.0


@dataclass(frozen=True)
class OeFit:
    """Outcome of :func:`fit_oe`: parameters, their Jacobian and what was decided."""

    params: Array  # T, K, tau, x0 (x0: the state's deviation at fit_start)
    jac: Array  # columns T, K, [tau,] x0; the offset's share projected out
    start: int
    sigma2: float
    d_best: int | None
    free: int  # parameters fitted (the offset included)
    u0: float = 0.0
    y0: float = 0.0
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class _Refinement:
    """One output-error refinement: its ARX start, sample range and optimum."""

    d: int
    start: int
    result: optimize.OptimizeResult

    @property
    def tau(self) -> float:
        return float(self.result.x[2])


def _solve_oe(u: Array, y: Array, dt: float, start: int, stop: int, p0: Array,
              tau_hi: float, tau_fixed: float | None, offset: bool) -> optimize.OptimizeResult:
    # Typical sizes, so that the trust region treats the parameters alike.
    spread = float(np.std(y[start:stop])) + 1e-12
    scale = np.array([abs(p0[0]) + dt, abs(p0[1]) + 1e-9, dt, abs(p0[3]) + spread,
                      abs(p0[-1]) + spread])
    lo = np.array([1e-3 * dt, -np.inf, 0.0, -np.inf, -np.inf])
    hi = np.array([np.inf, np.inf, tau_hi, np.inf, np.inf])
    keep = [k for k in range(5) if not (k == 2 and tau_fixed is not None)
            and not (k == 4 and not offset)]
    p0, scale, lo, hi = p0[keep], scale[keep], lo[keep], hi[keep]
    p0 = np.clip(p0, lo, hi)
    # The N-sample problem compressed to n + 1 rows with the same J^T J, J^T r and r^T r
    # (sysid.ident.fopdt.output_error): least_squares takes the same steps on it.
    problem = OutputErrorProblem(u, y, dt, start, stop, tau_fixed, offset)
    return optimize.least_squares(problem.residuals, p0, jac=problem.jacobian,
                                  bounds=(lo, hi), x_scale=scale, ftol=1e-10, xtol=1e-10,
                                  gtol=1e-10, max_nfev=2000)


def _offset_test(u: Array, y: Array, n_est: int, d_max: int, d: int) -> float:
    """F statistic of an intercept in y[k+1] = a y[k] + b u[k-d] (+ c), k = d_max..n_est-2."""
    k = np.arange(d_max, n_est - 1)
    phi = np.column_stack([y[k], u[k - d], np.ones(k.size)])
    target = y[k + 1]
    ssr = []
    for cols in (2, 3):
        theta = np.linalg.lstsq(phi[:, :cols], target, rcond=None)[0]
        r = target - phi[:, :cols] @ theta
        ssr.append(float(r @ r))
    if ssr[1] <= 0.0:
        return math.inf if ssr[0] > 0.0 else 0.0
    return (ssr[0] - ssr[1]) / (ssr[1] / max(k.size - 3, 1))


def fit_oe(split: FitSplit, tau: float | None, progress: Progress | None,
           offset: bool | None = None) -> OeFit:
    """
    Output error on the estimation part; ``offset`` None decides from the data.

    With an offset the model is y = y0 + x, dx/dt = -x/T + K (u - u0): u0 is the input's
    mean over the estimation part (fixed), y0 is fitted.
    """
    data, n_est, d_max = split.data, split.n_est, split.d_max
    u, y, dt = data.u, data.y, data.dt
    d_best, starts = _arx_starts(u, y, n_est, d_max, tau, progress)
    notes: tuple[str, ...] = ()
    if offset is None:
        stat = _offset_test(u, y, n_est, d_max, max(d_best, 0))
        offset = stat > OFFSET_F
        if offset:
            notes = (f'the record sits at an operating point (an intercept in the ARX delay '
                     f'search has F = {stat:.3g} > {OFFSET_F:g}): the output offset y0 is '
                     'fitted',)
    u0 = float(np.mean(u[:n_est])) if offset else 0.0
    if offset:
        u = u - u0
        d_best, starts = _arx_starts(u, y - float(np.mean(y[:n_est])), n_est, d_max, tau,
                                     progress)
    refinements = _refine_rounds(u, y, dt, starts, d_best, split, tau, progress, offset)
    best = _pick(refinements, u, y, dt, n_est, d_max, tau, offset)
    res, start = best.result, best.start
    x = res.x
    params = x[:4] if tau is None else np.array([x[0], x[1], tau, x[2]])
    y0 = float(x[-1]) if offset else 0.0
    _check_optimum(res, params, dt)
    free = x.size
    sigma2 = 2.0 * float(res.cost) / (n_est - start - free)  # cost = SSR / 2
    jac = _without_offset(np.asarray(res.jac)) if offset else np.asarray(res.jac)
    if offset:
        notes += (f'operating point: u0 = {u0:.6g} (the input\'s mean), y0 = {y0:.6g} '
                  '(fitted): y = y0 + x, dx/dt = -x/T + K (u - u0)',)
    return OeFit(params=np.asarray(params, dtype=float), jac=jac, start=start, sigma2=sigma2,
                 d_best=d_best if tau is None else d_best, free=free, u0=u0, y0=y0,
                 notes=notes)


def _arx_starts(u: Array, y: Array, n_est: int, d_max: int, tau: float | None,
                progress: Progress | None) -> tuple[int, list[tuple[int, float, float]]]:
    """Return the ARX delay pick and the (d, a, b) starts of the refinement around it."""
    if tau is not None:
        d_best = d_max - 1
        a, b, _ = first_order_arx(u, y, max(d_best, 0), n_est - 1, max(d_best, 0))
        return d_best, [(d_best, a, b)]
    d_best, coeffs = arx_delay_scan(u, y, n_est, d_max, progress)
    return d_best, [(d, *coeffs[d]) for d in (d_best, d_best - 1, d_best + 1)
                    if 0 <= d <= d_max]


def _refine_rounds(u: Array, y: Array, dt: float, starts: list[tuple[int, float, float]],
                   d_best: int, split: FitSplit, tau: float | None, progress: Progress | None,
                   offset: bool) -> list[_Refinement]:
    """
    Refine from every start; again over the whole range if the best ran into the margin.

    Compare only samples whose inputs u[k-d-1] are on record: start after the delay range
    searched around the ARX pick (a few samples of margin), so nothing is assumed about
    the input before the record; x0 is the state there. If the delay runs into that
    margin, refine again over the whole range searched.
    """
    n_est, d_max = split.n_est, split.d_max
    start = min(d_max, d_best + 1 + max(5, d_best // 10)) + 1
    first = _refine(u, y, dt, starts, start, n_est, tau, progress, offset)
    best = min(first, key=lambda r: float(r.result.cost))
    if tau is None and start <= d_max and best.tau >= (start - 1.5) * dt:
        return first + _refine(u, y, dt, starts, d_max + 1, n_est, tau, progress, offset)
    return first


def _refine(u: Array, y: Array, dt: float, starts: list[tuple[int, float, float]], start: int,
            stop: int, tau: float | None, progress: Progress | None, offset: bool
            ) -> list[_Refinement]:
    """Output-error fits on samples start..stop-1, one from each ARX start."""
    out = []
    level = float(np.mean(y[start:stop])) if offset else 0.0
    for i, (d, a, b) in enumerate(starts):
        if progress is not None:
            progress(0.3 + 0.7 * i / len(starts), f'output-error refinement from d = {d}')
        T0, K0 = _start_from_arx(a, b, dt)
        p0 = np.array([T0, K0, d * dt if tau is None else tau, y[start] - level, level])
        res = _solve_oe(u, y, dt, start, stop, p0, (start - 1) * dt, tau, offset)
        out.append(_Refinement(d, start, res))
    return out


def _inside(ref: _Refinement, dt: float, d_max: int, span: float) -> bool:
    """
    Tell whether the optimum is a minimum with its delay inside its range.

    A first round's range ends before its margin. The time constant must be below 10 times
    the record's span: a larger one is an integrator's drift, no minimum of the model.
    """
    if not (ref.result.status > 0 and 0.0 < float(ref.result.x[0]) <= 10.0 * span):
        return False
    if ref.start <= d_max:
        return ref.tau < (ref.start - 1.5) * dt
    return ref.tau < (ref.start - 1) * dt - 1e-6 * dt


def _pick(refinements: list[_Refinement], u: Array, y: Array, dt: float, n_est: int,
          d_max: int, tau: float | None, offset: bool) -> _Refinement:
    """
    Return the best refinement whose delay is inside its range; refuse, listing all, if none.

    One round: the smallest cost (all on the same samples). Two rounds: the smallest
    mean squared error on the samples both compared, d_max + 1 .. n_est - 1.
    """
    if tau is not None:
        return min(refinements, key=lambda r: float(r.result.cost))
    inside = [r for r in refinements if _inside(r, dt, d_max, n_est * dt)]
    if not inside:
        raise IdentificationError(_delays_tried(refinements, u, y, dt, n_est, d_max, offset))
    if len({r.start for r in refinements}) == 1:
        return min(inside, key=lambda r: float(r.result.cost))
    return min(inside, key=lambda r: _common_mse(r, u, y, dt, n_est, d_max, offset))


def _common_mse(ref: _Refinement, u: Array, y: Array, dt: float, n_est: int, d_max: int,
                offset: bool) -> float:
    """Mean squared output error of a refinement on samples d_max + 1 .. n_est - 1."""
    x = ref.result.x
    y0 = float(x[-1]) if offset else 0.0
    sim = y0 + simulate_fopdt(x[0], x[1], x[2], x[3], u[:n_est], dt, ref.start)
    err = y[d_max + 1:n_est] - sim[d_max + 1 - ref.start:]
    return float(np.mean(err * err))


def _delays_tried(refinements: list[_Refinement], u: Array, y: Array, dt: float, n_est: int,
                  d_max: int, offset: bool) -> str:
    tried = '; '.join(
        f'from d = {r.d}: tau {r.tau:.4g} s (range {(r.start - 1) * dt:g} s), T '
        f'{float(r.result.x[0]):.4g} s, RMS error '
        f'{math.sqrt(_common_mse(r, u, y, dt, n_est, d_max, offset)):.4g}'
        for r in refinements)
    top = max(r.start for r in refinements)
    span = n_est * dt
    if all(float(r.result.x[0]) <= 10.0 * span for r in refinements):
        return (f'the delay estimate reached the end of the range searched ({(top - 1) * dt:g} '
                f's) from every start ({tried}): raise --max-delay (and record longer) or '
                'check that the input drives this output')
    return (f'no refinement ended at a first-order minimum: each reached the end of its delay '
            f'range or a time constant beyond 10 times the record ({10 * span:g} s, an '
            f'integrator, not a first-order plant) ({tried}): fit --model arx, oe or ss, or '
            'check that the input drives this output')


def _without_offset(jac: Array) -> Array:
    """
    Return the Jacobian's columns but the last, with the last's direction projected out.

    Its Gram matrix is the Schur complement of the offset in J^T J, whose inverse is the
    (T, K, [tau,] x0) block of the full inverse: the intervals then carry the offset's
    uncertainty without listing it.
    """
    last = jac[:, -1]
    norm2 = float(last @ last)
    rest = jac[:, :-1]
    if norm2 == 0.0:
        return np.asarray(rest, dtype=float)
    return np.asarray(rest - np.outer(last, last @ rest) / norm2, dtype=float)


def _check_optimum(res: optimize.OptimizeResult, params: Array, dt: float) -> None:
    if not np.all(np.isfinite(params)) or not np.isfinite(res.cost):
        raise IdentificationError('the output-error fit ended at a non-finite optimum; check '
                                  'the data for outliers and that the input excites the plant')
    if res.status <= 0:
        raise IdentificationError(f'the output-error fit did not converge ({res.message}); '
                                  'check that the data follow a first-order plant with delay')
    # T below dt/10 makes a = exp(-dt/T) < 5e-5: a static gain, T and K no longer separate.
    if params[0] < 0.1 * dt:
        raise IdentificationError(
            f'the fitted time constant T = {params[0]:.3g} s is not positive or far below the '
            f'sample period {dt:g} s: the data show no first-order dynamics (check the topics, '
            'sample faster or lower the noise)')


def fit_euler(split: FitSplit, tau: float) -> tuple[Array, Array, int, float]:
    """Euler LS: return (T, K, tau, x0), covariance (T, K block), fit_start, LS sigma2."""
    data, n_est = split.data, split.n_est
    fit = euler_fopdt_ls(data.u[:n_est], data.y[:n_est], data.dt, tau)
    if not (np.isfinite(fit.T) and fit.T > 0):
        raise IdentificationError(
            f'the Euler least-squares time constant T = {fit.T:.3g} s is not positive: the '
            'data do not show first-order dynamics with this tau (check --tau)')
    cov_tk = euler_covariance(fit, data.dt)
    start = split_samples(tau, data.dt)[0] + 1
    x0 = _best_initial_state(fit.T, fit.K, tau, data.u, data.y, data.dt, start, n_est)
    return np.array([fit.T, fit.K, tau, x0]), cov_tk, start, float(fit.result.sigma2)


def _best_initial_state(T: float, K: float, tau: float, u: Array, y: Array, dt: float,
                        start: int, stop: int) -> float:
    """x0 minimizing the output error for given T, K, tau (linear least squares)."""
    forced = simulate_fopdt(T, K, tau, 0.0, u[:stop], dt, start)
    free = np.exp(-dt / T) ** np.arange(stop - start)
    return float(free @ (y[start:stop] - forced) / (free @ free))

