"""
Input/output data on one sample grid: :class:`IOData` and :func:`align_io`.

Signals (from bags or files) are paired by stamp on the output's grid, the input held
between its samples (zero-order hold), as the plant held it.

Gaps follow one rule, :func:`grid_breaks`: each stamp is put on the grid phase + k dt
(the phase is the circular mean of the stamps' offsets from whole multiples of dt) by
rounding, and a gap is a grid point without a sample. So stamps may jitter by up to half
a sample period around the grid (the +-30 % of a real sensor included) without making
gaps, while one lost sample is one gap.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sysid.bag.stamps import duplicate_stamps_problem, first_of_each_stamp
from sysid.checks import as_positive
from sysid.errors import ConfigError, IdentificationError
from sysid.timebase import to_ns, to_seconds

__all__ = ['DT_TOLERANCE', 'GAP_FACTOR', 'IOData', 'MAX_MAGNITUDE', 'SignalLike', 'align_io',
           'grid_breaks', 'stamp_period']

Array = NDArray[np.float64]

# An input older than this many sample periods at a sample is reported as stale.
GAP_FACTOR = 1.5
#: Samples beyond this magnitude are dropped like NaN: squares and sums of squares of
#: such values (the fit's residuals, scales and Jacobians) would overflow float64.
MAX_MAGNITUDE = 1e100
#: A given dt may differ from the median stamp step by this fraction at most.
DT_TOLERANCE = 0.1


def stamp_period(t: Array) -> float:
    """
    Sample period [s] of sorted stamps, rounded to 1 ns; robust to jitter and to rare gaps.

    The median of single steps is robust to gaps but, with jittered stamps, only accurate
    to a fraction of the jitter; the median of steps over m = 50 samples, divided by m, is
    50 times more accurate. The second is used when both agree within 10 % (when gaps are
    rare enough not to move it), else the first. Rounded to whole nanoseconds, as stamps
    are: 0.1, not the 0.09999999999999432 that float subtraction of large times gives.

    Parameters
    ----------
    t : (N,) ndarray
        Sorted sample times [s], N >= 2.

    """
    step = float(np.median(np.diff(t)))
    span = min(50, t.size // 4)
    if span >= 2:
        wide = float(np.median(t[span:] - t[:-span])) / span
        if step > 0 and abs(wide / step - 1.0) < 0.1:
            step = wide
    return to_seconds(to_ns(step))


def grid_breaks(t: Array, dt: float) -> NDArray[np.intp]:
    """
    Return the indices i where a gap lies between samples i-1 and i (module docstring rule).

    Parameters
    ----------
    t : (N,) ndarray
        Sample times [s], increasing.
    dt : float
        Sample period [s].

    Returns
    -------
    ndarray of int
        Indices of the first sample after each gap.

    """
    if t.size < 2:
        return np.zeros(0, dtype=int)
    rel = (t - t[0]) / dt
    phase = float(np.angle(np.mean(np.exp(2j * np.pi * rel))) / (2 * np.pi))
    index = np.round(rel - phase)
    return np.flatnonzero(np.diff(index) >= 2) + 1


class SignalLike(Protocol):
    """What :func:`align_io` needs of a :class:`sysid.bag.datatypes.Signal` (read-only)."""

    @property
    def topic(self) -> str:
        """Where the signal comes from (topic name), for messages."""

    @property
    def names(self) -> Sequence[str]:
        """Column names."""

    @property
    def t(self) -> Array:
        """Sample times [s], (N,)."""

    @property
    def values(self) -> Array:
        """Values, (N, k)."""

    @property
    def problems(self) -> Sequence[str]:
        """Problems met while reading the signal."""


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
        Missing sample-grid points (see :func:`grid_breaks`): the last sample before and the
        first after [s].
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
        keep = _usable(uu) & _usable(yy) & np.isfinite(tt)
        problems = _dropped('sample(s) with NaN, inf or a magnitude beyond 1e100 in u, y or t',
                            int(np.sum(~keep)))
        return _grid(tt[keep], uu[keep], yy[keep], dt, problems, input_name, output_name)

    @property
    def N(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    def stretches(self) -> list[slice]:
        """Return the gap-free stretches as index slices, in time order."""
        breaks = grid_breaks(self.t, self.dt)
        edges = [0, *breaks.tolist(), self.N]
        return [slice(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]

    def longest_stretch(self) -> IOData:
        """Return the longest gap-free stretch (the first one if two are equally long)."""
        part = max(self.stretches(), key=lambda s: s.stop - s.start)
        return IOData(self.t[part], self.u[part], self.y[part], self.dt, (), self.problems,
                      self.input_name, self.output_name)


def _usable(values: Array) -> NDArray[np.bool_]:
    with np.errstate(invalid='ignore'):
        return np.isfinite(values) & (np.abs(values) <= MAX_MAGNITUDE)


def _duplicates(topic: str, count: int) -> tuple[str, ...]:
    return (duplicate_stamps_problem(topic, count),) if count else ()


def _dropped(what: str, count: int) -> tuple[str, ...]:
    return (f'dropped {count} {what}',) if count else ()


def _grid(t: Array, u: Array, y: Array, dt: float, problems: tuple[str, ...],
          input_name: str, output_name: str) -> IOData:
    if t.size < 2:
        raise IdentificationError(f'only {t.size} usable sample(s) of {output_name!r} with a '
                                  'matching input; record a longer experiment')
    # Sorted stamps, the usual case, need no argsort (two index arrays of N at 10^6 samples).
    if np.any(t[1:] < t[:-1]):
        order = np.argsort(t, kind='stable')
        problems += ('stamps were out of order; sorted them',)
        t, u, y = t[order], u[order], y[order]
    gaps = tuple((float(t[i - 1]), float(t[i])) for i in grid_breaks(t, dt))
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
    older than the first u. Missing grid points are gaps (:func:`grid_breaks`); they are reported
    (``gaps``), and :func:`fit_fopdt` fits the longest gap-free stretch.

    Parameters
    ----------
    u, y : sysid.bag.datatypes.Signal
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
    keep_u, keep_y = _usable(u_val) & np.isfinite(t_u), _usable(y_val) & np.isfinite(t_y)
    # A stamp given twice is one sample sent twice: the first is kept (read_signal's rule).
    for topic, t, keep in ((u.topic, t_u, keep_u), (y.topic, t_y, keep_y)):
        first = first_of_each_stamp(t)
        problems += _duplicates(topic, int(np.count_nonzero(~first & keep)))
        keep &= first
    problems += _dropped(f'{u.topic} sample(s) with NaN or beyond 1e100', int(np.sum(~keep_u)))
    problems += _dropped(f'{y.topic} sample(s) with NaN or beyond 1e100', int(np.sum(~keep_y)))
    t_u, u_val, t_y, y_val = t_u[keep_u], u_val[keep_u], t_y[keep_y], y_val[keep_y]
    if t_u.size == 0 or t_y.size < 2:
        raise IdentificationError(f'{u.topic} has {t_u.size} and {y.topic} {t_y.size} usable '
                                  'samples; record an experiment with both topics')
    order = np.argsort(t_u, kind='stable')
    t_u, u_val = t_u[order], u_val[order]
    median = stamp_period(np.sort(t_y))
    step = as_positive('dt', dt, 's') if dt is not None else median
    if not step > 0:
        raise IdentificationError(f'the stamps of {y.topic} do not advance (median step '
                                  f'{step!r} s); the sample grid needs increasing stamps')
    if dt is not None and median > 0 and abs(step / median - 1.0) > DT_TOLERANCE:
        raise ConfigError(f'dt = {step:g} s disagrees with the stamps of {y.topic}, whose '
                          f'median step is {median:g} s (more than {100 * DT_TOLERANCE:g} % '
                          'apart); leave dt out to use the stamps, or fix the stamps')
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
