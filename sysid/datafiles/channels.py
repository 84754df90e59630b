"""
What every data-file reader returns: named channels with times in seconds, and a summary.

A reader turns one file into a :class:`DataFile`: its channels (one value per sample, each
with its own times), grouped as the file groups them (a TDMS group, a MATLAB struct, a
CSV ``GROUP:NAME`` column prefix, or the whole file), plus the file's start time when it
states one. :func:`to_signal` picks channels out of it as the :class:`sysid.bag.Signal`
that :func:`sysid.ident.align_io` and the fits take, so files and bags are used alike.

Times: ``Channel.t`` is in float seconds from the file's own time origin (``X0`` of an
LVM, ``wf_start_offset`` of a TDMS channel, the CSV time column); the absolute start is
kept apart as integer nanoseconds since the epoch (``DataFile.start_ns``), because adding
it to the float times would round them to ~0.2 us (a float's resolution at 1.7e9 s).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from sysid.bag.datatypes import Signal
from sysid.errors import DataFileError
from sysid.timebase import MAX_TIME_S

__all__ = ['MAX_TEXT_DATA_BYTES', 'MIN_TIME_STEP_S', 'Channel', 'ChannelInfo', 'DataFile',
           'FileInfo', 'ReadOptions', 'file_summary', 'times_checked', 'to_signal']

Array = NDArray[np.float64]
#: Largest CSV or LVM file parsed [bytes]: parsed into Python strings it takes about 15
#: times its size in memory (a 32 MB CSV of 10^6 rows: 0.55 GB), so this bounds a read
#: to about 4 GB.
MAX_TEXT_DATA_BYTES = 256 * 2**20
#: Smallest step between sample times [s]: 1 ns, the resolution of ROS stamps and bags.
MIN_TIME_STEP_S = 1e-9


@dataclass(frozen=True)
class ReadOptions:
    """
    How to read a data file; every field None means: detect it from the file.

    Attributes
    ----------
    format : str or None
        Force a reader (a key of :data:`sysid.datafiles.FORMATS`), e.g. ``'csv'``.
    dt : float or None
        Sample period [s] for files without times (a CSV without a time column, MATLAB
        arrays without ``t``, TDMS channels without waveform timing).
    time_column : str or None
        Name of the CSV column (or MATLAB variable) that holds the times.
    separator : str or None
        CSV field separator, e.g. ``';'``.
    decimal : str or None
        CSV decimal mark, ``'.'`` or ``','``.

    """

    format: str | None = None
    dt: float | None = None
    time_column: str | None = None
    separator: str | None = None
    decimal: str | None = None


@dataclass(frozen=True)
class Channel:
    """
    One named signal of a file.

    Attributes
    ----------
    name : str
        Channel name as the file writes it (LVM heading, TDMS channel, CSV column, MATLAB
        variable or struct field).
    group : str
        The group it belongs to (TDMS group, MATLAB struct, CSV ``GROUP:`` prefix; the file
        name when the file has no groups).
    unit : str
        Unit as the file states it, '' when it states none.
    t : (N,) ndarray of float
        Sample times [s] from the file's time origin (add ``DataFile.start_ns`` for
        absolute times).
    values : (N,) ndarray of float
        Values; NaN where the file has an empty cell.

    """

    name: str
    group: str
    unit: str
    t: Array
    values: Array


@dataclass(frozen=True)
class DataFile:
    """
    The channels of one file.

    Attributes
    ----------
    path : pathlib.Path
        The file as given.
    format : str
        Reader that read it (``'lvm'``, ``'tdms'``, ``'csv'``, ``'mat'``).
    channels : tuple of Channel
        In the file's order.
    start_ns : int or None
        Absolute time of ``t = 0`` [ns since the epoch, UTC], None when the file has none.
    start_note : str
        How the start time was read (e.g. an LVM's local time taken as UTC); '' if none.
    segments : int or None
        Number of data segments (LVM), None for formats without segments.
    problems : tuple of str
        One sentence per odd thing found that did not stop the reading.

    """

    path: Path
    format: str
    channels: tuple[Channel, ...]
    start_ns: int | None = None
    start_note: str = ''
    segments: int | None = None
    problems: tuple[str, ...] = field(default=())

    @property
    def groups(self) -> tuple[str, ...]:
        """The groups of the channels, in the file's order."""
        return tuple(dict.fromkeys(ch.group for ch in self.channels))

    def in_group(self, group: str) -> tuple[Channel, ...]:
        """Return the channels of one group."""
        return tuple(ch for ch in self.channels if ch.group == group)

    def listing(self) -> str:
        """List the channels for error messages: ``name`` or ``group:name`` when grouped."""
        several = len(self.groups) > 1
        return ', '.join(repr(f'{ch.group}:{ch.name}' if several else ch.name)
                         for ch in self.channels) or 'none'


@dataclass(frozen=True)
class ChannelInfo:
    """
    Summary of one channel.

    Attributes
    ----------
    name, group, unit : str
        As in :class:`Channel`.
    count : int
        Samples that hold a number (empty cells not counted).
    rows : int
        Samples including empty ones.
    t_start, t_end : float or None
        First and last sample time [s from the file's origin]; None without samples.
    rate_hz : float or None
        ``(rows - 1) / (t_end - t_start)`` [Hz]; None with fewer than 2 samples.

    """

    name: str
    group: str
    unit: str
    count: int
    rows: int
    t_start: float | None
    t_end: float | None
    rate_hz: float | None


@dataclass(frozen=True)
class FileInfo:
    """
    Summary of a data file, for ``sysid info FILE``.

    Attributes
    ----------
    path : pathlib.Path
        The file as given.
    format : str
        Reader that read it.
    start_ns : int or None
        Absolute time of ``t = 0`` [ns since the epoch, UTC]; None when the file has none.
    start_note : str
        How the start time was read; '' if there is none.
    segments : int or None
        Number of data segments (LVM); None for other formats.
    channels : tuple of ChannelInfo
        One per channel, in the file's order.
    problems : tuple of str
        Problems found while reading.

    """

    path: Path
    format: str
    start_ns: int | None
    start_note: str
    segments: int | None
    channels: tuple[ChannelInfo, ...]
    problems: tuple[str, ...]


def file_summary(data: DataFile) -> FileInfo:
    """
    Summarize a read file.

    Parameters
    ----------
    data : DataFile
        What a reader returned.

    Returns
    -------
    FileInfo
        Counts, time spans and rates per channel.

    """
    infos = []
    for ch in data.channels:
        rows = ch.t.size
        t0 = float(ch.t[0]) if rows else None
        t1 = float(ch.t[-1]) if rows else None
        span = None if t0 is None or t1 is None else t1 - t0
        rate = (rows - 1) / span if span is not None and span > 0 else None
        infos.append(ChannelInfo(ch.name, ch.group, ch.unit,
                                 int(np.count_nonzero(np.isfinite(ch.values))), rows,
                                 t0, t1, rate))
    return FileInfo(data.path, data.format, data.start_ns, data.start_note, data.segments,
                    tuple(infos), data.problems)


def _matches_file(data: DataFile, name: str) -> bool:
    """Tell whether a spec's first part names the file itself (as given, by name or stem)."""
    return name in (str(data.path), data.path.name, data.path.stem)


def _strip(name: str) -> str:
    """Compare group names without a leading slash (bag topics carry one, users may not)."""
    return name.lstrip('/')


def _select(data: DataFile, topic: str, names: Sequence[str] | None) -> list[Channel]:
    """Find the channels that a FILE:CHANNEL, GROUP:CHANNEL, GROUP or CHANNEL spec names."""
    groups = {_strip(g): g for g in data.groups}
    if names is None:
        if _strip(topic) in groups:
            return list(data.in_group(groups[_strip(topic)]))
        return [_by_name(data, topic, None)]
    if _strip(topic) in groups:
        return [_by_name(data, name, groups[_strip(topic)]) for name in names]
    if _matches_file(data, topic):
        return [_by_name(data, name, None) for name in names]
    raise DataFileError(f'{data.path} has no group {topic!r}; give FILE:CHANNEL, '
                        f'GROUP:CHANNEL or CHANNEL; its groups: '
                        f'{", ".join(repr(g) for g in data.groups)}; its channels: '
                        f'{data.listing()}')


def _by_name(data: DataFile, name: str, group: str | None) -> Channel:
    """Return the one channel called name (in group, if given), or raise listing the channels."""
    found = [ch for ch in data.channels
             if ch.name == name and (group is None or ch.group == group)]
    if len(found) == 1:
        return found[0]
    if found:
        raise DataFileError(f'{data.path} has {len(found)} channels named {name!r} (in groups '
                            f'{", ".join(repr(ch.group) for ch in found)}); write '
                            'GROUP:CHANNEL')
    where = f' in group {group!r}' if group is not None else ''
    raise DataFileError(f'{data.path} has no channel {name!r}{where}; its channels: '
                        f'{data.listing()}')


def to_signal(data: DataFile, topic: str, names: Sequence[str] | None = None) -> Signal:
    """
    Pick channels of a file as a :class:`sysid.bag.Signal`, like a bag topic.

    Parameters
    ----------
    data : DataFile
        A read file.
    topic : str
        What a bag would take as the topic: the file itself (``run.lvm`` in
        ``run.lvm:pump``), a group (``Measurements`` in ``Measurements:level``; alone, all
        its channels) or, with names None, a channel name (``pump``).
    names : sequence of str, optional
        Channel names, as a bag takes ``TOPIC:NAME``.

    Returns
    -------
    Signal
        ``topic`` is the channels' group, ``msgtype`` ``file/<format>``, ``t`` [s from the
        file's origin], ``values`` (N, k), ``stamp_source`` ``'file'``.

    Raises
    ------
    DataFileError
        A channel or group is missing (the message lists the channels), or the channels
        chosen together have different times.

    """
    chosen = _select(data, topic, names)
    first = chosen[0]
    for ch in chosen[1:]:
        if not np.array_equal(ch.t, first.t):
            raise DataFileError(f'channels {first.name!r} and {ch.name!r} of {data.path} have '
                                'different sample times; choose them one at a time')
    values = np.column_stack([ch.values for ch in chosen]).astype(np.float64)
    return Signal(first.group, f'file/{data.format}', tuple(ch.name for ch in chosen),
                  first.t.astype(np.float64), values, 'file', data.problems)


def times_checked(t: Array, what: str) -> Array:
    """
    Return t if its times are finite, in range and not decreasing; DataFileError otherwise.

    Parameters
    ----------
    t : (N,) ndarray
        Sample times [s].
    what : str
        The file and channel, for the message.

    Returns
    -------
    (N,) ndarray
        The same times.

    Raises
    ------
    DataFileError
        A time is not finite or beyond :data:`sysid.timebase.MAX_TIME_S` (what int64
        nanoseconds hold), or times go back, or two different ones are closer than
        :data:`MIN_TIME_STEP_S` (the time base's resolution). Equal times (a sample given
        twice) pass: the signal readers drop and count the duplicates.

    """
    if not np.all(np.isfinite(t)):
        bad = int(np.flatnonzero(~np.isfinite(t))[0])
        raise DataFileError(f'{what}: the time of sample {bad} is empty or not a number')
    if np.any(np.abs(t) > MAX_TIME_S):
        bad = int(np.flatnonzero(np.abs(t) > MAX_TIME_S)[0])
        raise DataFileError(f'{what}: the time of sample {bad}, {float(t[bad]):g} s, is beyond '
                            f'{MAX_TIME_S:.4g} s (year 2262), the most the time base holds; '
                            'fix the time column or its unit')
    steps = np.diff(t)
    # A time given twice is one sample sent twice: the signal readers keep the first and
    # count the rest (sysid.bag.stamps), as for a bag. A time going back is refused.
    if np.any(steps < 0):
        bad = int(np.flatnonzero(steps < 0)[0])
        raise DataFileError(f'{what}: times are not increasing (sample {bad + 1} at '
                            f'{float(t[bad + 1])!r} s follows {float(t[bad])!r} s); sort the '
                            'rows or fix the time column')
    # Half of it: a step of exactly 1 ns computed in floats may come out a little below.
    too_close = (steps > 0) & (steps < 0.5 * MIN_TIME_STEP_S)
    if np.any(too_close):
        bad = int(np.flatnonzero(too_close)[0])
        raise DataFileError(f'{what}: samples {bad} and {bad + 1} are {float(steps[bad]):g} s '
                            'apart, closer than 1 ns (the resolution of ROS stamps); fix the '
                            'time column or its unit')
    return t
