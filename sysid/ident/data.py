"""
Input/output data on one sample grid: :class:`IOData` and :func:`align_io`.

Signals (from bags or files) are paired by stamp on the output's grid, the input held
between its samples (zero-order hold), as the plant held it. Stamp steps longer than
``GAP_FACTOR`` sample periods are gaps.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sysid.checks import as_positive
from sysid.errors import IdentificationError
from sysid.timebase import to_ns, to_seconds

__all__ = ['GAP_FACTOR', 'IOData', 'SignalLike', 'align_io']

Array = NDArray[np.float64]

# A stamp step above this many sample periods is a gap (1.5: one lost sample gives 2).
GAP_FACTOR = 1.5


class SignalLike(Protocol):
    """What :func:`align_io` needs of a :class:`sysid.bag.records.Signal` (read-only)."""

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
    u, y : sysid.bag.records.Signal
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
        to_seconds(to_ns(float(np.median(np.diff(np.sort(t_y))))))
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
