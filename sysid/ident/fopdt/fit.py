"""
Identification of the first-order-plus-dead-time (FOPDT) model from input/output records.

The model is dx/dt = -x/T + K u(t - tau), y = x + v: time constant T [s], input gain K,
delay tau [s], DC gain K*T, transfer function K*T/(T s + 1) e^(-tau s). It is sampled
exactly with a zero-order hold, fractional delays included (:func:`sysid.models.fopdt.
fopdt_coefficients`): x[k+1] = a x[k] + b1 u[k-d] + b2 u[k-d-1].

Written by hand because no library offers it: the delay search and the output-error
criterion for this model (``scipy.optimize.least_squares`` does the minimization,
``scipy.signal.lfilter`` the simulation, ``scipy.stats`` the t quantile).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from sysid.errors import ConfigError, IdentificationError
from sysid.ident.data import IOData
from sysid.ident.fopdt.methods import fit_euler, fit_oe, FitSplit
from sysid.ident.fopdt.noise import fopdt_noise_from_residuals
from sysid.ident.fopdt.uncertainty import intervals, oe_covariance
from sysid.ident.validation.measures import nrmse_fit, whiteness_test, WhitenessResult
from sysid.models.fopdt import first_order_plus_dead_time, simulate_fopdt
from sysid.models.statespace import LinearModel
from sysid.timebase import split_samples

__all__ = ['FOPDT_METHODS', 'FopdtFit', 'fit_fopdt']

Array = NDArray[np.float64]
Progress = Callable[[float, str], None]

FOPDT_METHODS = ('oe', 'euler-ls')
# Fewest samples left for the fit after the longest delay searched.
MIN_FIT_SAMPLES = 20
# Default cap of the delay search [samples].
MAX_DELAY_SAMPLES = 200


@dataclass(frozen=True)
class FopdtFit:
    """
    An identified FOPDT model dx/dt = -x/T + K u(t - tau), y = x + v, with its uncertainty.

    Attributes
    ----------
    T, K, tau, dc_gain : float
        Time constant [s], input gain [output/(input s)], delay [s], DC gain K*T.
    ci : dict of str to (lo, hi)
        95 % confidence intervals of 'T', 'K', 'tau', 'dc_gain' (a given tau: (tau, tau)).
    std : dict of str to float
        Standard errors of the same.
    x0 : float
        Estimated state at the first fitted sample (time ``t[fit_start]``).
    sigma2 : float
        Residual variance of the method's criterion (output error for 'oe', equation
        error for 'euler-ls') [output units^2].
    method : str
        'oe' or 'euler-ls'.
    dt : float
        Sample period [s].
    data : IOData
        The samples fitted and validated (the longest gap-free stretch).
    fit_start, n_estimation : int
        Samples fit_start .. n_estimation-1 are the estimation part; the rest, up to
        data.N, the validation part.
    y_sim : (data.N,) ndarray
        Simulated output from x0 at fit_start on (NaN before).
    residuals : (n_estimation - fit_start,) ndarray
        Output error y - y_sim on the estimation part.
    nrmse_estimation, nrmse_validation : float
        Fit [%] (:func:`sysid.ident.validation.measures.nrmse_fit`) on each part; validation
        is None
        without a validation part.
    whiteness : WhitenessResult
        Whiteness test of the one-step prediction errors of the identified model with its
        noise estimates (for Q = 0 these are the output errors). The output error alone is
        coloured by any process noise, which the model then describes through Q.
    Q, R : float
        Process- and measurement-noise variances, maximum likelihood from the residuals
        (:func:`fopdt_noise_from_residuals`).
    delay_start : int or None
        Delay [samples] picked by the ARX search ('oe' only).
    notes : tuple of str
        What was decided on the way (stretch used, operating point, ...).
    u0, y0 : float
        Operating point: the model is y = y0 + x, dx/dt = -x/T + K (u - u0), x0 the
        deviation at fit_start. Both 0 unless an output offset was fitted ('oe' with
        ``offset`` True, or decided from the data); u0 is then the input's mean over the
        estimation part, y0 the fitted offset.

    """

    T: float
    K: float
    tau: float
    dc_gain: float
    ci: dict[str, tuple[float, float]]
    std: dict[str, float]
    x0: float
    sigma2: float
    method: str
    dt: float
    data: IOData
    fit_start: int
    n_estimation: int
    y_sim: Array
    residuals: Array
    nrmse_estimation: float
    nrmse_validation: float | None
    whiteness: WhitenessResult
    Q: float
    R: float
    delay_start: int | None = None
    notes: tuple[str, ...] = field(default=())
    u0: float = 0.0
    y0: float = 0.0

    @property
    def n_validation(self) -> int:
        """Number of validation samples."""
        return self.data.N - self.n_estimation

    def model(self, dt: float | None = None) -> LinearModel:
        """Return the exactly sampled model at dt [s] (default the data's sample period)."""
        return first_order_plus_dead_time(self.T, self.K, self.tau, self.dt if dt is None
                                          else dt, self.data.input_name, self.data.output_name)


def _prepare(data: IOData, validation_fraction: float, max_delay: float | None,
             tau: float | None) -> FitSplit:
    if not 0.0 <= validation_fraction < 1.0:
        raise ConfigError('validation_fraction must be in [0, 1) (the share of the record held '
                          f'out for validation); got {validation_fraction!r}')
    notes: tuple[str, ...] = ()
    if data.gaps:
        part = data.longest_stretch()
        notes += (f'the record has {len(data.gaps)} gap(s); fitted the longest gap-free '
                  f'stretch, t = {part.t[0]:.6g} .. {part.t[-1]:.6g} s ({part.N} of '
                  f'{data.N} samples)',)
        data = part
    n_est = int(round(data.N * (1.0 - validation_fraction)))
    if tau is not None:
        d_max = split_samples(tau, data.dt)[0] + 1
        what = f'a delay of {tau:g} s'
    elif max_delay is not None:
        if not (math.isfinite(max_delay) and max_delay >= data.dt):
            # Below one sample the delay search has nothing to search (no delay: --tau 0).
            raise ConfigError(f'max_delay must be at least one sample period (dt = '
                              f'{data.dt:g} s) in seconds; got {max_delay!r} (for no delay '
                              'give tau = 0)')
        d_max = split_samples(max_delay, data.dt)[0]
        what = f'delays up to {max_delay:g} s'
    else:
        d_max = min(MAX_DELAY_SAMPLES, max((n_est - 1) // 3, 0))
        what = f'delays up to {d_max * data.dt:g} s'
    need = max(3 * d_max + 1, d_max + 1 + MIN_FIT_SAMPLES)
    if n_est < need:
        total = int(math.ceil(need / (1.0 - validation_fraction)))
        hint = 'or lower --max-delay' if tau is None else 'or check --tau'
        raise IdentificationError(
            f'{data.N} samples cannot support {what}: record at least {total:.6g} samples '
            f'({total * data.dt:g} s at dt = {data.dt:g} s) {hint}')
    _check_excitation(data.u[:n_est], data.input_name)
    return FitSplit(data, n_est, d_max, notes)


def _check_excitation(u: Array, name: str) -> None:
    spread, level = float(np.std(u)), float(np.mean(np.abs(u)))
    if spread == 0.0 or spread < 1e-6 * level:
        raise IdentificationError(
            f'the input {name!r} is constant over the estimation part (std {spread:.3g}, mean '
            f'{float(np.mean(u)):.6g}), so it does not excite the plant: use a step, PRBS or '
            'chirp input')


def fit_fopdt(data: IOData, *, method: str = 'oe', max_delay: float | None = None,
              tau: float | None = None, validation_fraction: float = 1.0 / 3.0,
              progress: Progress | None = None, offset: bool | None = None) -> FopdtFit:
    """
    Identify T, K and tau of dx/dt = -x/T + K u(t - tau), y = x + v, with 95 % intervals.

    The first ``1 - validation_fraction`` of the record is the estimation part, the rest
    is held out: the model is simulated through it from the estimated initial state and
    compared (NRMSE). With gaps in the stamps, the longest gap-free stretch is used.

    Method 'oe' (default), output error with the delay estimated from the data:

    1. Delay search: ARX least squares y[k+1] = a y[k] + b u[k-d] for every d in
       0..max_delay/dt on one common sample set; the d with the smallest residual is
       the start.
    2. Refinement: T, K, tau (continuous, through the exact fractional-delay ZOH
       sampling) and the initial state x0 minimize sum (y - y_sim)^2 over the
       estimation part (``scipy.optimize.least_squares``), started from the ARX
       estimates at the best d and at d +/- 1; the best optimum is kept. When that optimum's
       delay runs into the margin after the ARX pick, the starts are refined again over
       the whole range searched; of all the refinements whose delay stayed inside its
       range the one with the smallest error on the samples both rounds compare is kept.
       Only when every one reached the end of its range is the fit refused, and the
       message lists each start with the delay, time constant and error it gave.

    Operating point: a real record sits at one (a heat exchanger at 85 deg C, 1 l/s),
    which a model through the origin cannot follow: its delay search and refinement then
    chase the offset. With ``offset`` None (default) an intercept in the ARX equation at
    the picked delay decides: when its F statistic exceeds 25 (|t| > 5) the model is
    y = y0 + x, dx/dt = -x/T + K (u - u0), with u0 the input's mean over the estimation
    part and y0 fitted along with T, K, tau and x0 (the delay search then runs on the
    deviations from the means). A note says so. True or False forces the choice.

    The ARX (equation-error) estimate alone is biased when the output is measured with
    noise: y[k] is a regressor, and its noise correlates with the equation error, which
    pulls a towards zero (T too small). The output-error criterion compares the
    noise-free simulation with the measurement, so white measurement noise does not bias
    T and K. Intervals come from the Jacobian J at the optimum: cov = sigma2 (J^T J)^-1,
    t quantile with N - 4 degrees of freedom; the DC gain's by the delta method.

    With ``tau`` given, method 'oe' keeps the delay fixed and fits T, K and x0.

    Method 'euler-ls': the course material's least squares on the Euler discretization
    (:func:`sysid.ident.fopdt.euler.euler_fopdt_ls`) with the given ``tau``; intervals from its LS
    covariance. It carries the Euler discretization error (1 - dt/T instead of
    exp(-dt/T)) and the equation-error noise bias described above.

    Parameters
    ----------
    data : IOData
        Aligned input and output (:func:`align_io` or :meth:`IOData.from_arrays`).
    method : str
        'oe' or 'euler-ls'.
    max_delay : float, optional
        Longest delay searched [s]; default a third of the estimation part, at most
        200 samples.
    tau : float, optional
        Known delay [s]; required for 'euler-ls'.
    validation_fraction : float
        Share of the record held out for validation, in [0, 1).
    progress : callable, optional
        ``progress(fraction, text)`` is called during the search and refinement.
    offset : bool, optional
        Fit an output offset ('oe' only): True, False, or None to decide from the data.

    Returns
    -------
    FopdtFit
        Estimates, intervals, validation, residual whiteness and noise estimates.

    Raises
    ------
    IdentificationError
        Constant input, too few samples for the delay range, a non-finite or
        non-converged optimum, T <= 0, or 'euler-ls' without tau.

    """
    if method not in FOPDT_METHODS:
        raise ConfigError(f'method must be one of {", ".join(FOPDT_METHODS)}; got {method!r}')
    if tau is not None and not (math.isfinite(tau) and tau >= 0):
        raise ConfigError(f'tau must be a non-negative delay in seconds; got {tau!r}')
    if method == 'euler-ls' and tau is None:
        raise IdentificationError('method euler-ls needs the delay: give --tau (seconds), or '
                                  'use method oe, which estimates it')
    if offset is not None and method != 'oe':
        raise ConfigError('offset is an option of method oe; method euler-ls fits the '
                          'record through the origin (remove the operating point first)')
    split = _prepare(data, validation_fraction, max_delay, tau)
    if method == 'oe':
        oe = fit_oe(split, tau, progress, offset)
        params, start, sigma2, d_best = oe.params, oe.start, oe.sigma2, oe.d_best
        cov = oe_covariance(oe.jac, sigma2, tau is not None)
        dof = split.n_est - start - oe.free
        point, notes = (oe.u0, oe.y0), split.notes + oe.notes
    else:
        assert tau is not None
        params, cov, start, sigma2 = fit_euler(split, tau)
        d_best = None
        dof = split.n_est - start - 2
        point, notes = (0.0, 0.0), split.notes
    if progress is not None:
        progress(1.0, 'validation')
    ci, std = intervals(params, cov, dof, tau is not None)
    return _finish(split, method, params, ci, std, start, sigma2, d_best, notes, point)


def _finish(split: FitSplit, method: str, params: Array, ci: dict[str, tuple[float, float]],
            std: dict[str, float], start: int, sigma2: float, d_best: int | None,
            notes: tuple[str, ...], point: tuple[float, float]) -> FopdtFit:
    data, n_est = split.data, split.n_est
    T, K, tau, x0 = (float(v) for v in params)
    u0, y0 = point
    y_sim = np.full(data.N, np.nan)
    y_sim[start:] = y0 + simulate_fopdt(T, K, tau, x0, data.u - u0, data.dt, start)
    residuals = data.y[start:n_est] - y_sim[start:n_est]
    lags = min(25, residuals.size - 1)
    q, big_r, innovations, noise_notes = fopdt_noise_from_residuals(residuals,
                                                                    math.exp(-data.dt / T))
    nrmse_val = nrmse_fit(data.y[n_est:], y_sim[n_est:]) if data.N - n_est >= 2 else None
    return FopdtFit(T=T, K=K, tau=tau, dc_gain=K * T, ci=ci, std=std, x0=x0, sigma2=sigma2,
                    method=method, dt=data.dt, data=data, fit_start=start, n_estimation=n_est,
                    y_sim=y_sim, residuals=residuals,
                    nrmse_estimation=nrmse_fit(data.y[start:n_est], y_sim[start:n_est]),
                    nrmse_validation=nrmse_val, whiteness=whiteness_test(innovations, lags),
                    Q=q, R=big_r, delay_start=d_best, notes=notes + noise_notes, u0=u0,
                    y0=y0)
