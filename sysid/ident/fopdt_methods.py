"""
The two FOPDT fitting methods behind :func:`sysid.ident.fopdt.fit_fopdt`.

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
from sysid.ident.euler import euler_fopdt_ls
from sysid.ident.fastfit import OutputErrorProblem
from sysid.ident.uncertainty import euler_covariance
from sysid.models.fopdt import simulate_fopdt
from sysid.timebase import split_samples

__all__ = ['FitSplit', 'fit_euler', 'fit_oe']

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


def _solve_oe(u: Array, y: Array, dt: float, start: int, stop: int, p0: Array,
              tau_hi: float, tau_fixed: float | None) -> optimize.OptimizeResult:
    # Typical sizes, so that the trust region treats the four parameters alike.
    scale = np.array([abs(p0[0]) + dt, abs(p0[1]) + 1e-9, dt,
                      abs(p0[3]) + float(np.std(y[start:stop])) + 1e-12])
    lo = np.array([1e-3 * dt, -np.inf, 0.0, -np.inf])
    hi = np.array([np.inf, np.inf, tau_hi, np.inf])
    if tau_fixed is not None:
        keep = [0, 1, 3]
        p0, scale, lo, hi = p0[keep], scale[keep], lo[keep], hi[keep]
    p0 = np.clip(p0, lo, hi)
    # The N-sample problem compressed to n + 1 rows with the same J^T J, J^T r and r^T r
    # (sysid.ident.fastfit): least_squares takes the same steps on it.
    problem = OutputErrorProblem(u, y, dt, start, stop, tau_fixed)
    return optimize.least_squares(problem.residuals, p0, jac=problem.jacobian,
                                  bounds=(lo, hi), x_scale=scale, ftol=1e-10, xtol=1e-10,
                                  gtol=1e-10, max_nfev=2000)


def fit_oe(split: FitSplit, tau: float | None, progress: Progress | None
            ) -> tuple[Array, Array, int, float, int | None]:
    """Output error: return (T, K, tau, x0; Jacobian; fit_start; sigma2; ARX delay)."""
    data, n_est, d_max = split.data, split.n_est, split.d_max
    u, y, dt = data.u, data.y, data.dt
    if tau is not None:
        d_best = d_max - 1
        a, b, _ = first_order_arx(u, y, max(d_best, 0), n_est - 1, max(d_best, 0))
        starts = [(d_best, a, b)]
    else:
        d_best, coeffs = arx_delay_scan(u, y, n_est, d_max, progress)
        starts = [(d, *coeffs[d]) for d in (d_best, d_best - 1, d_best + 1) if 0 <= d <= d_max]
    # Compare only samples whose inputs u[k-d-1] are on record: start after the delay range
    # searched around the ARX pick (a few samples of margin), so nothing is assumed about
    # the input before the record; x0 is the state there. If the delay runs into that
    # margin, refine again over the whole range searched.
    start = min(d_max, d_best + 1 + max(5, d_best // 10)) + 1
    best = _refine(u, y, dt, starts, start, n_est, tau, progress)
    if tau is None and start <= d_max and best.x[2] >= (start - 1.5) * dt:
        start = d_max + 1
        best = _refine(u, y, dt, starts, start, n_est, tau, progress)
    params = best.x if tau is None else np.array([best.x[0], best.x[1], tau, best.x[2]])
    _check_optimum(best, params, dt, (start - 1) * dt if tau is None else None)
    sigma2 = 2.0 * float(best.cost) / (n_est - start - best.x.size)  # cost = SSR / 2
    return params, np.asarray(best.jac), start, sigma2, d_best


def _refine(u: Array, y: Array, dt: float, starts: list[tuple[int, float, float]], start: int,
            stop: int, tau: float | None, progress: Progress | None) -> optimize.OptimizeResult:
    """Output-error fits on samples start..stop-1 from each ARX start; return the best."""
    best = None
    for i, (d, a, b) in enumerate(starts):
        if progress is not None:
            progress(0.3 + 0.7 * i / len(starts), f'output-error refinement from d = {d}')
        T0, K0 = _start_from_arx(a, b, dt)
        p0 = np.array([T0, K0, d * dt if tau is None else tau, y[start]])
        res = _solve_oe(u, y, dt, start, stop, p0, (start - 1) * dt, tau)
        if best is None or res.cost < best.cost:
            best = res
    assert best is not None
    return best


def _check_optimum(res: optimize.OptimizeResult, params: Array, dt: float,
                   tau_hi: float | None) -> None:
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
    if tau_hi is not None and params[2] >= tau_hi - 1e-6 * dt:
        raise IdentificationError(
            f'the delay estimate reached the end of the range searched ({tau_hi:g} s): raise '
            '--max-delay (and record longer) or check that the input drives this output')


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

