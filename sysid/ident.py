"""
Identification of the first-order-plus-dead-time (FOPDT) model from input/output records.

The model is dx/dt = -x/T + K u(t - tau), y = x + v: time constant T [s], input gain K,
delay tau [s], DC gain K*T, transfer function K*T/(T s + 1) e^(-tau s). It is sampled
exactly with a zero-order hold, fractional delays included (:func:`sysid.models.
fopdt_coefficients`): x[k+1] = a x[k] + b1 u[k-d] + b2 u[k-d-1].

Written by hand because no library offers it: the delay search and the output-error
criterion for this model (``scipy.optimize.least_squares`` does the minimization,
``scipy.signal.lfilter`` the simulation, ``scipy.stats`` the t quantile).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Callable, Protocol, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize, signal as sps, stats

from sysid.checks import as_positive, as_vector
from sysid.errors import ConfigError, IdentificationError
from sysid.fastident import arx_delay_costs, fopdt_oe_jacobian
from sysid.lsq import euler_fopdt_ls
from sysid.models import first_order_plus_dead_time, fopdt_coefficients, LinearModel
from sysid.validation import nrmse_fit, whiteness_test, WhitenessResult

__all__ = ['FOPDT_METHODS', 'FopdtFit', 'IOData', 'align_io', 'fit_fopdt',
           'fopdt_noise_from_residuals', 'simulate_fopdt']

Array = NDArray[np.float64]
Progress = Callable[[float, str], None]

FOPDT_METHODS = ('oe', 'euler-ls')
# A stamp step above this many sample periods is a gap (1.5: one lost sample gives 2).
GAP_FACTOR = 1.5
# Fewest samples left for the fit after the longest delay searched.
MIN_FIT_SAMPLES = 20
# Default cap of the delay search [samples].
MAX_DELAY_SAMPLES = 200
_PARAMS = ('T', 'K', 'tau', 'x0')


class SignalLike(Protocol):
    """What :func:`align_io` needs of a :class:`sysid.bagio.Signal`."""

    topic: str
    names: Sequence[str]
    t: Array
    values: Array
    problems: Sequence[str]


@dataclass(frozen=True)
class IOData:
    """
    One input and one output on a common sample grid.

    Attributes
    ----------
    t : (N,) ndarray
        Sample times [s] (the output's header stamps).
    u : (N,) ndarray
        Input held at each sample (zero-order hold) [input units].
    y : (N,) ndarray
        Measured output [output units].
    dt : float
        Sample period [s].
    gaps : tuple of (t_start, t_end)
        Stamp steps longer than 1.5 dt: the last sample before and the first after [s].
    problems : tuple of str
        What was dropped or odd (NaN samples, samples before the first input, ...).
    input_name, output_name : str
        Signal names.

    """

    t: Array
    u: Array
    y: Array
    dt: float
    gaps: tuple[tuple[float, float], ...] = ()
    problems: tuple[str, ...] = ()
    input_name: str = 'u'
    output_name: str = 'y'

    @classmethod
    def from_arrays(cls, u: ArrayLike, y: ArrayLike, dt: float, t: ArrayLike | None = None,
                    input_name: str = 'u', output_name: str = 'y') -> IOData:
        """
        Build IOData from equally long arrays; samples with NaN in u or y are dropped.

        Parameters
        ----------
        u, y : (N,) array_like
            Input and output of the same samples (u[k] applied over sample k).
        dt : float
            Sample period [s], > 0.
        t : (N,) array_like, optional
            Sample times [s]; default k*dt.
        input_name, output_name : str
            Signal names.

        """
        dt = as_positive('dt', dt, 's')
        uu = np.asarray(u, dtype=float).reshape(-1)
        yy = np.asarray(y, dtype=float).reshape(-1)
        if uu.size != yy.size:
            raise IdentificationError(f'u and y must have the same number of samples; got '
                                      f'{uu.size} and {yy.size}')
        tt = np.arange(yy.size) * dt if t is None else np.asarray(t, dtype=float).reshape(-1)
        if tt.size != yy.size:
            raise IdentificationError(f't must have one time per sample ({yy.size}); got '
                                      f'{tt.size}')
        keep = np.isfinite(uu) & np.isfinite(yy) & np.isfinite(tt)
        problems = _dropped('sample(s) with NaN or inf in u, y or t', int(np.sum(~keep)))
        return _grid(tt[keep], uu[keep], yy[keep], dt, problems, input_name, output_name)

    @property
    def N(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    def stretches(self) -> list[slice]:
        """Return the gap-free stretches as index slices, in time order."""
        breaks = np.flatnonzero(np.diff(self.t) > GAP_FACTOR * self.dt) + 1
        edges = [0, *breaks.tolist(), self.N]
        return [slice(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]

    def longest_stretch(self) -> IOData:
        """Return the longest gap-free stretch (the first one if two are equally long)."""
        part = max(self.stretches(), key=lambda s: s.stop - s.start)
        return IOData(self.t[part], self.u[part], self.y[part], self.dt, (), self.problems,
                      self.input_name, self.output_name)


def _dropped(what: str, count: int) -> tuple[str, ...]:
    return (f'dropped {count} {what}',) if count else ()


def _grid(t: Array, u: Array, y: Array, dt: float, problems: tuple[str, ...],
          input_name: str, output_name: str) -> IOData:
    if t.size < 2:
        raise IdentificationError(f'only {t.size} usable sample(s) of {output_name!r} with a '
                                  'matching input; record a longer experiment')
    order = np.argsort(t, kind='stable')
    if np.any(order != np.arange(t.size)):
        problems += ('stamps were out of order; sorted them',)
        t, u, y = t[order], u[order], y[order]
    steps = np.diff(t)
    big = np.flatnonzero(steps > GAP_FACTOR * dt)
    gaps = tuple((float(t[i]), float(t[i + 1])) for i in big)
    return IOData(t, u, y, dt, gaps, problems, input_name, output_name)


def _single_column(sig: SignalLike, role: str) -> tuple[str, Array]:
    values = np.asarray(sig.values, dtype=float)
    if values.ndim == 1:
        values = values.reshape(-1, 1)
    names = list(sig.names)
    if values.shape[1] != 1:
        raise IdentificationError(
            f'the {role} topic {sig.topic!r} carries {values.shape[1]} signals {names!r}; '
            f'pick one as TOPIC:NAME, e.g. {sig.topic}:{names[0] if names else "NAME"}')
    return (names[0] if names else role), values[:, 0]


def align_io(u: SignalLike, y: SignalLike, dt: float | None = None) -> IOData:
    """
    Put an input and an output signal on the output's sample grid.

    Samples are paired by header stamp: the grid is y's stamps, and u is held
    (zero-order hold): each y sample gets the last u stamped at or before it, as the plant
    held it over the sample. Samples with NaN are dropped and counted, as are y samples
    older than the first u. Stamp steps longer than 1.5 dt are gaps; they are reported
    (``gaps``), and :func:`fit_fopdt` fits the longest gap-free stretch.

    Parameters
    ----------
    u, y : sysid.bagio.Signal
        Input and output signals, one value column each (``values`` (N, 1), ``t`` (N,) [s]).
    dt : float, optional
        Sample period [s]; default the median step of y's stamps.

    Returns
    -------
    IOData
        Aligned samples, gaps and the problems met (the signals' own problems included).

    """
    u_name, u_val = _single_column(u, 'input')
    y_name, y_val = _single_column(y, 'output')
    t_u, t_y = np.asarray(u.t, dtype=float), np.asarray(y.t, dtype=float)
    # Both signals carry the bag's own problems; keep each message once.
    problems = tuple(dict.fromkeys([*u.problems, *y.problems]))
    keep_u, keep_y = np.isfinite(u_val) & np.isfinite(t_u), np.isfinite(y_val) & np.isfinite(t_y)
    problems += _dropped(f'{u.topic} sample(s) with NaN', int(np.sum(~keep_u)))
    problems += _dropped(f'{y.topic} sample(s) with NaN', int(np.sum(~keep_y)))
    t_u, u_val, t_y, y_val = t_u[keep_u], u_val[keep_u], t_y[keep_y], y_val[keep_y]
    if t_u.size == 0 or t_y.size < 2:
        raise IdentificationError(f'{u.topic} has {t_u.size} and {y.topic} {t_y.size} usable '
                                  'samples; record an experiment with both topics')
    order = np.argsort(t_u, kind='stable')
    t_u, u_val = t_u[order], u_val[order]
    # Stamps are whole nanoseconds, so the median step is rounded to 1 ns: 0.1, not the
    # 0.09999999999999432 that float subtraction of large times gives.
    step = as_positive('dt', dt, 's') if dt is not None else \
        round(float(np.median(np.diff(np.sort(t_y)))) * 1e9) / 1e9
    if not step > 0:
        raise IdentificationError(f'the stamps of {y.topic} do not advance (median step '
                                  f'{step!r} s); the sample grid needs increasing stamps')
    # A tolerance of 1e-6 dt so that u and y of the same sample pair up despite round-off.
    idx = np.searchsorted(t_u, t_y + 1e-6 * step, side='right') - 1
    early = idx < 0
    problems += _dropped(f'{y.topic} sample(s) stamped before the first input', int(early.sum()))
    idx, t_y, y_val = idx[~early], t_y[~early], y_val[~early]
    stale = int(np.sum(t_y - t_u[idx] > GAP_FACTOR * step))
    if stale:
        problems += (f'{stale} sample(s) hold an input older than 1.5 dt (input messages '
                     'missing there)',)
    return _grid(t_y, u_val[idx], y_val, step, problems, u_name, y_name)


def simulate_fopdt(T: float, K: float, tau: float, x0: float, u: ArrayLike, dt: float,
                   start: int = 0) -> Array:
    """
    Simulate the exactly sampled FOPDT model from sample ``start`` on.

    x[start] = x0 and x[k+1] = a x[k] + b1 u[k-d] + b2 u[k-d-1]; inputs before sample 0
    are taken as zero (a plant at rest), which matters only while k - d - 1 < 0.

    Parameters
    ----------
    T, K, tau : float
        Time constant [s], input gain, delay [s].
    x0 : float
        State (= noise-free output) at sample ``start``.
    u : (N,) array_like
        Input, held over each sample.
    dt : float
        Sample period [s].
    start : int
        First simulated sample.

    Returns
    -------
    (N - start,) ndarray
        Simulated output y_sim[start:].

    """
    inp = np.asarray(u, dtype=float).reshape(-1)
    a, b1, b2, d = fopdt_coefficients(T, K, tau, dt)
    padded = np.concatenate([np.zeros(d + 1), inp])
    # u[k-d], u[k-d-1] for k = start..N-2, as slices of the padded input (no gather).
    forcing = b1 * padded[start + 1:inp.size] + b2 * padded[start:inp.size - 1]
    # a^s as exp(s log a): the vectorized exp, ~20x faster than a float power over 10^6
    # samples, equal to round-off.
    out = np.exp(np.arange(inp.size - start) * math.log(a))
    out *= x0
    if forcing.size:
        out[1:] += sps.lfilter([1.0], [1.0, -a], forcing)
    return out


def _innovations(r: Array, a: float, ratio: float) -> tuple[Array, float]:
    """Steady-state Kalman innovations of r = x_w + v for q/R = ratio; and S/R."""
    # P/R solves the scalar Riccati equation p^2 + p (1 - a^2 - ratio) - ratio = 0.
    b = 1.0 - a * a - ratio
    p = 0.5 * (-b + math.sqrt(b * b + 4.0 * ratio))
    gain = p / (p + 1.0)
    x_hat = sps.lfilter([0.0, a * gain], [1.0, -a * (1.0 - gain)], r)
    return r - x_hat, p + 1.0


def fopdt_noise_from_residuals(residuals: ArrayLike, a: float
                               ) -> tuple[float, float, Array, tuple[str, ...]]:
    """
    Maximum-likelihood process and measurement noise of the FOPDT model from its residuals.

    With x[k+1] = a x + b u + w (var w = q) and y = x + v (var v = R), the output error of
    the fitted model is r = x_w + v with x_w[k+1] = a x_w + w. A steady-state Kalman filter
    for that pair turns r into innovations e with variance S = R (p + 1), where p = P/R
    depends on q/R only. Maximizing the Gaussian likelihood over R gives
    R = mean(e^2)/(p + 1), which leaves a one-dimensional search of q/R minimizing mean(e^2)
    (the one-step prediction error); done with scipy's bounded scalar minimizer over
    log10(q/R) in [-10, 2]. This uses every lag of the residual autocovariance, so q is
    found even when it is small against R (a moment estimate from the lag-1 covariance is
    then mostly noise). A ratio at the lower bound is reported as q = 0.

    Parameters
    ----------
    residuals : (N,) array_like
        Output error y - y_sim of the fitted model [output units].
    a : float
        Discrete pole exp(-dt/T), in (0, 1).

    Returns
    -------
    q : float
        Process-noise variance of w (on the state x) [output units^2].
    R : float
        Measurement-noise variance [output units^2].
    innovations : (N,) ndarray
        One-step prediction errors of the model with these noise variances; white when
        the model, its noise part included, describes the data.
    notes : tuple of str
        Whether q was found to be zero.

    """
    r = as_vector('residuals', residuals)
    r = r - r.mean()

    def cost(log_ratio: float) -> float:
        e, _ = _innovations(r, a, 10.0 ** log_ratio)
        return float(np.mean(e * e))

    best = optimize.minimize_scalar(cost, bounds=(-10.0, 2.0), method='bounded',
                                    options={'xatol': 1e-3})
    ratio = 10.0 ** float(best.x)
    e, s_over_r = _innovations(r, a, ratio)
    big_r = float(np.mean(e * e)) / s_over_r
    if best.x < -9.9:
        return 0.0, big_r, e, ('noise.Q: the residuals show no process noise; set to 0',)
    return ratio * big_r, big_r, e, ()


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
        Fit [%] (:func:`sysid.validation.nrmse_fit`) on each part; validation is None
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
        What was decided on the way (stretch used, clips, ...).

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

    @property
    def n_validation(self) -> int:
        """Number of validation samples."""
        return self.data.N - self.n_estimation

    def model(self, dt: float | None = None) -> LinearModel:
        """Return the exactly sampled model at dt [s] (default the data's sample period)."""
        return first_order_plus_dead_time(self.T, self.K, self.tau, self.dt if dt is None
                                          else dt, self.data.input_name, self.data.output_name)


@dataclass(frozen=True)
class _Split:
    data: IOData
    n_est: int
    d_max: int
    notes: tuple[str, ...]


def _prepare(data: IOData, validation_fraction: float, max_delay: float | None,
             tau: float | None) -> _Split:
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
        d_max = int(math.floor(tau / data.dt + 1e-9)) + 1
        what = f'a delay of {tau:g} s'
    elif max_delay is not None:
        if not (math.isfinite(max_delay) and max_delay >= 0):
            raise ConfigError(f'max_delay must be a non-negative number of seconds; got '
                              f'{max_delay!r}')
        d_max = int(math.floor(max_delay / data.dt + 1e-9))
        what = f'delays up to {max_delay:g} s'
    else:
        d_max = min(MAX_DELAY_SAMPLES, max((n_est - 1) // 3, 0))
        what = f'delays up to {d_max * data.dt:g} s'
    need = max(3 * d_max + 1, d_max + 1 + MIN_FIT_SAMPLES)
    if n_est < need:
        total = int(math.ceil(need / (1.0 - validation_fraction)))
        hint = 'or lower --max-delay' if tau is None else 'or check --tau'
        raise IdentificationError(
            f'{data.N} samples cannot support {what}: record at least {total} samples '
            f'({total * data.dt:g} s at dt = {data.dt:g} s) {hint}')
    _check_excitation(data.u[:n_est], data.input_name)
    return _Split(data, n_est, d_max, notes)


def _check_excitation(u: Array, name: str) -> None:
    spread, level = float(np.std(u)), float(np.mean(np.abs(u)))
    if spread == 0.0 or spread < 1e-6 * level:
        raise IdentificationError(
            f'the input {name!r} is constant over the estimation part (std {spread:.3g}, mean '
            f'{float(np.mean(u)):.6g}), so it does not excite the plant: use a step, PRBS or '
            'chirp input')


def _arx_scan(u: Array, y: Array, n_est: int, d_max: int,
              progress: Progress | None) -> tuple[int, dict[int, tuple[float, float]]]:
    """ARX y[k+1] = a y[k] + b u[k-d] for d = 0..d_max on one common sample set."""
    k = np.arange(d_max, n_est - 1)
    # All delays from sufficient statistics (sysid.fastident); the few best are refitted by
    # least squares so that round-off in the normal equations cannot change the pick.
    costs, theta = arx_delay_costs(u, y, n_est, d_max)
    coeffs = {d: (float(theta[d, 0]), float(theta[d, 1])) for d in range(d_max + 1)}
    exact = {}
    for d in np.argsort(costs, kind='stable')[:3].tolist():
        a, b, exact[d] = _arx(u, y, k, d)
        coeffs[d] = (a, b)
    if progress is not None:
        progress(0.3, f'delay search: d = 0..{d_max} samples')
    d_best = min(exact, key=lambda d: (exact[d], d))
    for d in (d_best - 1, d_best + 1):  # the other refinement starts, exact as well
        if 0 <= d <= d_max and d not in exact:
            a, b, _ = _arx(u, y, k, d)
            coeffs[d] = (a, b)
    return d_best, coeffs


def _start_from_arx(a: float, b: float, dt: float) -> tuple[float, float]:
    a = min(max(a, 0.01), 1.0 - 1e-6)  # a start only: keep it a stable, positive pole
    T = -dt / math.log(a)
    return T, b / (T * (1.0 - a))


def _oe_residuals(p: Array, u: Array, y: Array, dt: float, start: int, stop: int,
                  tau_fixed: float | None) -> Array:
    T, K, tau, x0 = (p[0], p[1], p[2], p[3]) if tau_fixed is None else \
        (p[0], p[1], tau_fixed, p[2])
    return simulate_fopdt(T, K, tau, x0, u[:stop], dt, start) - y[start:stop]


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
    return optimize.least_squares(_oe_residuals, p0, jac=_oe_jacobian, bounds=(lo, hi),
                                  x_scale=scale, ftol=1e-10, xtol=1e-10, gtol=1e-10,
                                  max_nfev=2000, args=(u, y, dt, start, stop, tau_fixed))


def _oe_jacobian(p: Array, u: Array, y: Array, dt: float, start: int, stop: int,
                 tau_fixed: float | None) -> Array:
    """Analytic Jacobian of :func:`_oe_residuals` by recursive filtering (fastident)."""
    T, K, tau, x0 = (p[0], p[1], p[2], p[3]) if tau_fixed is None else \
        (p[0], p[1], tau_fixed, p[2])
    return fopdt_oe_jacobian(float(T), float(K), float(tau), float(x0), u[:stop], dt, start,
                             tau_fixed is not None)


def _fit_oe(split: _Split, tau: float | None, progress: Progress | None
            ) -> tuple[Array, Array, int, float, int | None]:
    """Return (params T, K, tau, x0; Jacobian; fit_start; output-error sigma2; ARX delay)."""
    data, n_est, d_max = split.data, split.n_est, split.d_max
    u, y, dt = data.u, data.y, data.dt
    if tau is not None:
        d_best = d_max - 1
        a, b = _arx_at(u, y, n_est, d_best)
        starts = [(d_best, a, b)]
    else:
        d_best, coeffs = _arx_scan(u, y, n_est, d_max, progress)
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


def _arx(u: Array, y: Array, k: Array, d: int) -> tuple[float, float, float]:
    """Least squares y[k+1] = a y[k] + b u[k-d] on the samples k; return a, b and the SSR."""
    phi = np.column_stack([y[k], u[k - d]])
    theta, *_ = np.linalg.lstsq(phi, y[k + 1], rcond=None)
    return float(theta[0]), float(theta[1]), float(np.sum((y[k + 1] - phi @ theta) ** 2))


def _arx_at(u: Array, y: Array, n_est: int, d: int) -> tuple[float, float]:
    d = max(d, 0)
    a, b, _ = _arx(u, y, np.arange(d, n_est - 1), d)
    return a, b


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


def _euler_fit(split: _Split, tau: float) -> tuple[Array, Array, int, float]:
    """Return (T, K, tau, x0), their covariance (T, K block only), fit_start, LS sigma2."""
    data, n_est = split.data, split.n_est
    fit = euler_fopdt_ls(data.u[:n_est], data.y[:n_est], data.dt, tau)
    if not (np.isfinite(fit.T) and fit.T > 0):
        raise IdentificationError(
            f'the Euler least-squares time constant T = {fit.T:.3g} s is not positive: the '
            'data do not show first-order dynamics with this tau (check --tau)')
    cov_tk = _euler_covariance(fit, data.dt)
    start = int(math.floor(tau / data.dt + 1e-9)) + 1
    x0 = _best_initial_state(fit.T, fit.K, tau, data.u, data.y, data.dt, start, n_est)
    return np.array([fit.T, fit.K, tau, x0]), cov_tk, start, float(fit.result.sigma2)


def _euler_covariance(fit: Any, dt: float) -> Array:
    """
    Covariance of (T, K) from the LS covariance of theta = (a, b) by the delta method.

    sysid.lsq.euler_fopdt_ls fits y[k+1] = a y[k] + b u[k-d] with a = 1 - dt/T, b = K dt,
    so T = dt/(1 - a), dT/da = dt/(1 - a)^2 and K = b/dt, dK/db = 1/dt.
    """
    a = float(np.asarray(fit.result.theta, dtype=float)[0])
    cov = np.asarray(fit.result.covariance, dtype=float)
    jac = np.array([[dt / (1.0 - a) ** 2, 0.0], [0.0, 1.0 / dt]])
    full = np.zeros((4, 4))
    full[:2, :2] = jac @ cov @ jac.T
    return full


def _best_initial_state(T: float, K: float, tau: float, u: Array, y: Array, dt: float,
                        start: int, stop: int) -> float:
    """x0 minimizing the output error for given T, K, tau (linear least squares)."""
    forced = simulate_fopdt(T, K, tau, 0.0, u[:stop], dt, start)
    free = np.exp(-dt / T) ** np.arange(stop - start)
    return float(free @ (y[start:stop] - forced) / (free @ free))


def _intervals(params: Array, cov: Array, dof: int, fixed_tau: bool
               ) -> tuple[dict[str, tuple[float, float]], dict[str, float]]:
    """95 % intervals (t quantile) of T, K, tau and, by the delta method, of K*T."""
    T, K = params[0], params[1]
    var = {'T': cov[0, 0], 'K': cov[1, 1], 'tau': 0.0 if fixed_tau else cov[2, 2]}
    grad = np.array([K, T])  # d(K T)/dT, d(K T)/dK
    var['dc_gain'] = float(grad @ cov[:2, :2] @ grad)
    quant = float(stats.t.ppf(0.975, dof))
    values = {'T': T, 'K': K, 'tau': params[2], 'dc_gain': K * T}
    std = {key: float(math.sqrt(max(v, 0.0))) for key, v in var.items()}
    ci = {key: (float(values[key] - quant * std[key]), float(values[key] + quant * std[key]))
          for key in values}
    return ci, std


def _oe_covariance(jac: Array, sigma2: float, fixed_tau: bool) -> Array:
    """sigma2 (J^T J)^-1, expanded to (T, K, tau, x0) order with zeros for a fixed tau."""
    info = jac.T @ jac
    if not np.all(np.isfinite(info)) or np.linalg.cond(info) > 1e14:
        raise IdentificationError('the data do not determine T, K and tau separately (singular '
                                  'Jacobian); use a richer input such as PRBS or a chirp')
    cov = sigma2 * np.linalg.inv(info)
    if not fixed_tau:
        return np.asarray(cov, dtype=float)
    full = np.zeros((4, 4))
    keep = [0, 1, 3]
    full[np.ix_(keep, keep)] = cov
    return full


def fit_fopdt(data: IOData, *, method: str = 'oe', max_delay: float | None = None,
              tau: float | None = None, validation_fraction: float = 1.0 / 3.0,
              progress: Progress | None = None) -> FopdtFit:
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
       estimates at the best d and at d +/- 1; the best optimum is kept.

    The ARX (equation-error) estimate alone is biased when the output is measured with
    noise: y[k] is a regressor, and its noise correlates with the equation error, which
    pulls a towards zero (T too small). The output-error criterion compares the
    noise-free simulation with the measurement, so white measurement noise does not bias
    T and K. Intervals come from the Jacobian J at the optimum: cov = sigma2 (J^T J)^-1,
    t quantile with N - 4 degrees of freedom; the DC gain's by the delta method.

    With ``tau`` given, method 'oe' keeps the delay fixed and fits T, K and x0.

    Method 'euler-ls': the course material's least squares on the Euler discretization
    (:func:`sysid.lsq.euler_fopdt_ls`) with the given ``tau``; intervals from its LS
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
    split = _prepare(data, validation_fraction, max_delay, tau)
    if method == 'oe':
        params, jac, start, sigma2, d_best = _fit_oe(split, tau, progress)
        cov = _oe_covariance(jac, sigma2, tau is not None)
        dof = split.n_est - start - jac.shape[1]
    else:
        assert tau is not None
        params, cov, start, sigma2 = _euler_fit(split, tau)
        d_best = None
        dof = split.n_est - start - 2
    if progress is not None:
        progress(1.0, 'validation')
    ci, std = _intervals(params, cov, dof, tau is not None)
    return _finish(split, method, params, ci, std, start, sigma2, d_best, split.notes)


def _finish(split: _Split, method: str, params: Array, ci: dict[str, tuple[float, float]],
            std: dict[str, float], start: int, sigma2: float, d_best: int | None,
            notes: tuple[str, ...]) -> FopdtFit:
    data, n_est = split.data, split.n_est
    T, K, tau, x0 = (float(v) for v in params)
    y_sim = np.full(data.N, np.nan)
    y_sim[start:] = simulate_fopdt(T, K, tau, x0, data.u, data.dt, start)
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
                    Q=q, R=big_r, delay_start=d_best, notes=notes + noise_notes)
