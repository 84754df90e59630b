"""
Preprocessing steps on input/output records, each recorded in the data's provenance.

Every step takes a :class:`Prepared` record and returns a new one: the samples, the
operating point (u0, y0) that was removed from them, the scale factors they were divided
by (:func:`normalize`), an input delay that was taken out, and the list of steps. An
identified model keeps u0, y0 and the provenance, and is scaled back to physical units
(``PolynomialModel.rescaled``, ``SubspaceModel.rescaled``), so that it describes the raw
signals again. Filters come from ``scipy.signal`` (Butterworth
``butter`` with zero-phase ``sosfiltfilt``, ``decimate`` with its anti-alias filter,
``medfilt`` for the outlier reference).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy import signal as sps

from sysid.errors import ConfigError, IdentificationError
from sysid.ident.data import IOData

__all__ = ['Prepared', 'bandpass', 'clip_outliers', 'detrend', 'downsample', 'lowpass',
           'normalize', 'prepare', 'remove_delay', 'resample', 'split']

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Prepared:
    """
    A record on the way to identification.

    Attributes
    ----------
    data : IOData
        Current samples (deviations once :func:`detrend` ran).
    u0, y0 : float
        Operating point removed so far [physical units].
    u_scale, y_scale : float
        Scale factors the samples were divided by (:func:`normalize`; 1 otherwise):
        raw u = u_scale data.u + u0, raw y = y_scale data.y + y0.
    delay : int
        Input delay [samples] removed by :func:`remove_delay`; a model fitted afterwards
        must add it back.
    steps : tuple of str
        What was done, in order (the provenance).

    """

    data: IOData
    u0: float = 0.0
    y0: float = 0.0
    delay: int = 0
    steps: tuple[str, ...] = ()
    u_scale: float = 1.0
    y_scale: float = 1.0

    @property
    def raw_u(self) -> Array:
        """The input in physical units, u_scale data.u + u0."""
        return np.asarray(self.u_scale * self.data.u + self.u0, dtype=float)

    @property
    def raw_y(self) -> Array:
        """The output in physical units, y_scale data.y + y0."""
        return np.asarray(self.y_scale * self.data.y + self.y0, dtype=float)

    def _with(self, data: IOData, step: str, **changes: float) -> Prepared:
        return replace(self, data=data, steps=self.steps + (step,), **changes)  # type: ignore


def prepare(data: IOData) -> Prepared:
    """Start a preprocessing chain from aligned data (its problems become the first steps)."""
    return Prepared(data=data, steps=tuple(f'data: {p}' for p in data.problems))


def _new(data: IOData, u: Array, y: Array, t: Array | None = None,
         dt: float | None = None) -> IOData:
    return IOData(data.t if t is None else t, u, y, data.dt if dt is None else dt, (),
                  data.problems, data.input_name, data.output_name)


def detrend(rec: Prepared, kind: str = 'mean') -> Prepared:
    """
    Remove the mean ('mean') or the least-squares line ('linear') of u and y.

    The means become the operating point (added to u0, y0, in physical units after a
    :func:`normalize`); a linear trend's slope is recorded in the provenance (a model
    cannot carry it).

    Parameters
    ----------
    rec : Prepared
        Record.
    kind : str
        'mean' or 'linear'.

    """
    d = rec.data
    mu = rec.u_scale * float(np.mean(d.u))
    my = rec.y_scale * float(np.mean(d.y))
    if kind == 'mean':
        return rec._with(_new(d, d.u - mu / rec.u_scale, d.y - my / rec.y_scale),
                         f'detrend mean: u0 += {mu:.6g}, y0 += {my:.6g}',
                         u0=rec.u0 + mu, y0=rec.y0 + my)
    if kind != 'linear':
        raise ConfigError(f'detrend kind must be mean or linear; got {kind!r}')
    u = sps.detrend(d.u, type='linear')
    y = sps.detrend(d.y, type='linear')
    su = rec.u_scale * float(np.polyfit(d.t - d.t[0], d.u, 1)[0])
    sy = rec.y_scale * float(np.polyfit(d.t - d.t[0], d.y, 1)[0])
    return rec._with(_new(d, u, y), f'detrend linear: u0 += {mu:.6g}, y0 += {my:.6g}, '
                     f'slopes {su:.3g}/s (u), {sy:.3g}/s (y) removed',
                     u0=rec.u0 + mu, y0=rec.y0 + my)


def normalize(rec: Prepared) -> Prepared:
    """
    Divide u and y by their standard deviations (about their means), e.g. after detrend.

    The factors are multiplied into ``u_scale`` and ``y_scale`` and written in the
    provenance; a model fitted on the result describes the normalized signals until it is
    scaled back (``PolynomialModel.rescaled(u_scale, y_scale)``,
    ``SubspaceModel.rescaled``), after which it is the model of the physical signals. The
    least-squares, prediction-error and subspace fits are equivariant under this scaling
    for one input and one output, so normalizing changes the model only by round-off and
    the optimizer's tolerance; it conditions the numbers of signals far from unit size.

    Parameters
    ----------
    rec : Prepared
        Record.

    """
    d = rec.data
    su, sy = float(np.std(d.u)), float(np.std(d.y))
    for name, value in (('input', su), ('output', sy)):
        if not value > 0 or not np.isfinite(value):
            raise IdentificationError(f'the {name} is constant (standard deviation '
                                      f'{value:g}), so it cannot be normalized')
    return rec._with(_new(d, d.u / su, d.y / sy),
                     f'normalize: u / {su:.6g}, y / {sy:.6g} (the '
                     'model is scaled back to physical units)',
                     u_scale=rec.u_scale * su, y_scale=rec.y_scale * sy)


def _butter(rec: Prepared, band: float | list[float], btype: str, order: int,
            label: str) -> Prepared:
    d = rec.data
    nyquist = 0.5 / d.dt
    edges = np.atleast_1d(np.asarray(band, dtype=float))
    wn: float | Array = float(edges[0]) if edges.size == 1 else edges
    if np.any(edges <= 0) or np.any(edges >= nyquist):
        raise ConfigError(f'{label} frequencies must lie in (0, {nyquist:g}) Hz (below the '
                          f'Nyquist frequency); got {edges.tolist()}')
    sos = sps.butter(order, wn, btype=btype, fs=1.0 / d.dt, output='sos')
    if d.N <= 3 * (2 * order + 1):
        raise IdentificationError(f'{d.N} samples are too few for an order-{order} '
                                  'zero-phase filter')
    u = sps.sosfiltfilt(sos, d.u - np.mean(d.u)) + np.mean(d.u)
    y = sps.sosfiltfilt(sos, d.y - np.mean(d.y)) + np.mean(d.y)
    return rec._with(_new(d, u, y), f'{label} {edges.tolist()} Hz, Butterworth order '
                     f'{order}, zero phase (u and y)')


def lowpass(rec: Prepared, cutoff: float, order: int = 4) -> Prepared:
    """
    Zero-phase Butterworth low-pass of u and y (the same filter on both keeps G).

    Parameters
    ----------
    rec : Prepared
        Record.
    cutoff : float
        Cut-off frequency [Hz], below Nyquist.
    order : int
        Butterworth order (applied forward and backward).

    """
    return _butter(rec, cutoff, 'lowpass', order, 'low-pass')


def bandpass(rec: Prepared, low: float, high: float, order: int = 2) -> Prepared:
    """
    Zero-phase Butterworth band-pass of u and y (the mean is kept, so u0/y0 are not lost).

    Parameters
    ----------
    rec : Prepared
        Record.
    low, high : float
        Band edges [Hz], 0 < low < high < Nyquist.
    order : int
        Butterworth order.

    """
    if not low < high:
        raise ConfigError(f'band-pass needs low < high; got {low!r}, {high!r}')
    return _butter(rec, [low, high], 'bandpass', order, 'band-pass')


def downsample(rec: Prepared, factor: int) -> Prepared:
    """
    Keep every factor-th sample after an anti-alias filter (``scipy.signal.decimate``).

    Parameters
    ----------
    rec : Prepared
        Record.
    factor : int
        Decimation factor >= 1; dt becomes factor dt.

    """
    if factor < 1:
        raise ConfigError(f'the downsampling factor must be >= 1; got {factor}')
    if factor == 1:
        return rec
    d = rec.data
    u = sps.decimate(d.u, factor, ftype='iir', zero_phase=True)
    y = sps.decimate(d.y, factor, ftype='iir', zero_phase=True)
    t = d.t[::factor][:u.size]
    return rec._with(_new(d, u, y, t, d.dt * factor),
                     f'downsample by {factor} (Chebyshev anti-alias, zero phase): dt = '
                     f'{d.dt * factor:g} s')


def resample(rec: Prepared, dt: float) -> Prepared:
    """
    Put the record on a uniform grid of period dt by its stamps.

    y is interpolated linearly; u is held (the last input at or before each new time), as
    a zero-order-hold plant sees it.

    Parameters
    ----------
    rec : Prepared
        Record.
    dt : float
        New sample period [s].

    """
    if not dt > 0:
        raise ConfigError(f'the new sample period must be > 0 s; got {dt!r}')
    d = rec.data
    t = d.t[0] + np.arange(int(np.floor((d.t[-1] - d.t[0]) / dt + 1e-9)) + 1) * dt
    idx = np.clip(np.searchsorted(d.t, t + 1e-9 * dt, side='right') - 1, 0, d.N - 1)
    y = np.interp(t, d.t, d.y)
    return rec._with(_new(d, d.u[idx], y, t, dt),
                     f'resample by stamps to dt = {dt:g} s ({t.size} samples; y linear, '
                     'u held)')


def split(rec: Prepared, fraction: float) -> tuple[Prepared, Prepared]:
    """
    Split into estimation (first ``1 - fraction``) and validation parts.

    Parameters
    ----------
    rec : Prepared
        Record.
    fraction : float
        Share for validation, in (0, 1).

    """
    if not 0.0 < fraction < 1.0:
        raise ConfigError(f'the validation fraction must be in (0, 1); got {fraction!r}')
    d = rec.data
    cut = int(round(d.N * (1.0 - fraction)))
    if cut < 2 or d.N - cut < 2:
        raise IdentificationError(f'{d.N} samples cannot be split at {fraction:g}')
    first = _new(d, d.u[:cut], d.y[:cut], d.t[:cut])
    second = _new(d, d.u[cut:], d.y[cut:], d.t[cut:])
    return (rec._with(first, f'split: estimation samples 0..{cut - 1}'),
            rec._with(second, f'split: validation samples {cut}..{d.N - 1}'))


def remove_delay(rec: Prepared, samples: int) -> Prepared:
    """
    Take a known input delay out: pair u[k] with y[k + samples].

    Parameters
    ----------
    rec : Prepared
        Record.
    samples : int
        Delay [samples] >= 0; added to ``delay`` so a fitted model can put it back.

    """
    if samples < 0:
        raise ConfigError(f'the delay must be >= 0 samples; got {samples}')
    if samples == 0:
        return rec
    d = rec.data
    if samples >= d.N - 2:
        raise IdentificationError(f'a delay of {samples} samples leaves too few of {d.N}')
    new = _new(d, d.u[:-samples], d.y[samples:], d.t[samples:])
    return replace(rec, data=new, delay=rec.delay + samples,
                   steps=rec.steps + (f'remove delay: {samples} samples '
                                      f'({samples * d.dt:g} s)',))


def clip_outliers(rec: Prepared, threshold: float = 5.0, window: int = 7) -> Prepared:
    """
    Replace output samples far from a running median by the median; report them.

    A sample is an outlier when |y - median| > threshold * sigma, where the median is over
    ``window`` samples (``scipy.signal.medfilt``) and sigma = 1.4826 MAD(diff y) / sqrt(2)
    is a robust noise level from the sample-to-sample differences (1.4826 MAD estimates a
    Gaussian standard deviation; differencing removes the slow signal; deviations from
    the running median itself are zero at most samples, so they cannot give the scale).

    Parameters
    ----------
    rec : Prepared
        Record.
    threshold : float
        Outlier threshold in robust standard deviations.
    window : int
        Odd median window [samples].

    """
    if window < 3 or window % 2 == 0:
        raise ConfigError(f'the median window must be odd and >= 3; got {window}')
    d = rec.data
    med = sps.medfilt(d.y, window)
    dev = d.y - med
    diff = np.diff(d.y)
    scale = 1.4826 * float(np.median(np.abs(diff - np.median(diff)))) / np.sqrt(2.0)
    if scale == 0:
        return rec._with(d, 'clip outliers: none (the output has no spread)')
    bad = np.flatnonzero(np.abs(dev) > threshold * scale)
    y = d.y.copy()
    y[bad] = med[bad]
    where = ', '.join(f'{d.t[i]:.6g} s' for i in bad[:5]) + (' ...' if bad.size > 5 else '')
    return rec._with(_new(d, d.u, y), f'clip outliers: {bad.size} sample(s) beyond '
                     f'{threshold:g} robust std replaced by the running median'
                     + (f' (at {where})' if bad.size else ''))
