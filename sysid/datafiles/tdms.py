"""
LabVIEW TDMS files, read with ``nptdms``: groups of channels with waveform timing.

``nptdms`` does all the format work (segments, raw data, DAQmx scaling, properties); this
module only maps its groups and channels onto :class:`~sysid.datafiles.channels.Channel`:

- times: ``wf_start_offset + k * wf_increment`` (``TdmsChannel.time_track``) for a
  waveform channel; else a channel of the same group named ``time``/``t`` (numbers in
  seconds, or TDMS timestamps); else ``--dt``; else the channel is refused;
- the start time: the channel's ``wf_start_time`` (UTC, as TDMS stores it);
- waveform properties are checked fields: ``wf_increment`` a number of 1 ns or more,
  ``wf_start_offset`` a number (0 when absent), ``wf_start_time`` a TDMS timestamp within
  the time base (1677 to 2262); a time channel holds numbers or timestamps, not text;
- what nptdms warns about (a truncated last segment read as far as it goes) becomes a
  problem of the file, printed by ``sysid info``, not a log line;
- units: the ``unit_string`` property (NI_UnitDescription as a fallback);
- non-numeric channels (strings) are skipped, and a problem says so.
"""
from __future__ import annotations

from collections.abc import Iterator
import contextlib
import io
import logging
from pathlib import Path
from typing import Any

# nptdms and lvm_read ship no type information (no py.typed).
from nptdms import TdmsFile  # type: ignore[import-untyped]
from nptdms.log import log_manager  # type: ignore[import-untyped]
from nptdms.tdms import TdmsChannel, TdmsGroup  # type: ignore[import-untyped]
import numpy as np
from numpy.typing import NDArray

from sysid.datafiles.channels import (
    Channel,
    DataFile,
    MIN_TIME_STEP_S,
    ReadOptions,
    times_checked,
)
from sysid.errors import DataFileError
from sysid.timebase import MAX_TIME_S, NS_PER_S
from sysid.userfiles import field_number, field_vector, library_errors, read_bytes

__all__ = ['MAGIC', 'read_tdms']

#: A TDMS file starts with this segment tag.
MAGIC = b'TDSm'
Array = NDArray[np.float64]
TIME_NAMES = ('time', 't', 'timestamp', 'time [s]', 'time_s')
_NS_PER_UNIT = {'ns': 1, 'us': 10**3, 'ms': 10**6, 's': NS_PER_S, 'm': 60 * NS_PER_S,
                'h': 3600 * NS_PER_S, 'D': 86400 * NS_PER_S}
_MAX_NS = 2**63 - 1


def _stamps_ns(stamps: NDArray[Any], what: str) -> NDArray[np.int64]:
    """Return datetime64 stamps as int64 ns since the epoch, checked against the time base."""
    unit, count = np.datetime_data(stamps.dtype)
    if unit not in _NS_PER_UNIT:
        raise DataFileError(f'{what}: timestamps in unit {unit!r} are not read; write them '
                            'as TDMS timestamps')
    scale = _NS_PER_UNIT[unit] * count
    if np.any(np.isnat(stamps)):
        raise DataFileError(f'{what}: a timestamp is NaT (not a time)')
    ticks = stamps.astype(np.int64)
    if np.any(np.abs(ticks) > _MAX_NS // scale):
        raise DataFileError(f'{what}: a timestamp is beyond the years 1677 to 2262 that the '
                            'time base (int64 ns) holds')
    return ticks * scale


def _start_ns(channel: TdmsChannel, what: str) -> int:
    """Return a channel's wf_start_time [ns since the epoch]."""
    value = np.asarray(channel.properties['wf_start_time'])
    if value.dtype.kind != 'M' or value.size != 1:
        raise DataFileError(f'{what}: wf_start_time must be a TDMS timestamp; got '
                            f'{channel.properties["wf_start_time"]!r:.60}')
    return int(_stamps_ns(value.reshape(1), f'{what}: wf_start_time')[0])


def _time_channel(group: TdmsGroup) -> TdmsChannel | None:
    """Return the group's channel named like a time, if any."""
    for channel in group.channels():
        if channel.name.strip().lower() in TIME_NAMES:
            return channel
    return None


def _unit(channel: TdmsChannel) -> str:
    """Return the unit stated in the channel's properties."""
    props = channel.properties
    return str(props.get('unit_string', props.get('NI_UnitDescription', ''))).strip()


@contextlib.contextmanager
def _warnings_as_problems(problems: list[str]) -> Iterator[None]:
    """Collect what nptdms logs (a truncated segment, a short chunk) into ``problems``."""
    def keep(record: logging.LogRecord) -> bool:
        problems.append(f'nptdms: {record.getMessage()}')
        return False  # said once, in the summary, not also as a log line
    loggers = [logging.getLogger('nptdms'), *log_manager.loggers.values()]
    for logger in loggers:
        logger.addFilter(keep)
    try:
        yield
    finally:
        for logger in loggers:
            logger.removeFilter(keep)


def _load(path: Path, problems: list[str]) -> Any:
    """Read the whole file with nptdms; one DataFileError line for whatever it raises."""
    raw = read_bytes(path, 'data file')
    with _warnings_as_problems(problems), \
            library_errors(str(path), 'reading it as a TDMS file'):
        tdms = TdmsFile.read(io.BytesIO(raw))
        data = {(group.name, channel.name): channel[:] for group in tdms.groups()
                for channel in group.channels()}
    return tdms, data


class _Reading:
    """The state of one read: the file's start time and its problems."""

    def __init__(self, path: Path, options: ReadOptions, data: dict[Any, Any]) -> None:
        self.path = path
        self.options = options
        self.data = data
        self.start: int | None = None
        self.problems: list[str] = []

    def time_base(self, group: TdmsGroup, time_channel: TdmsChannel | None) -> Array | None:
        """Return the times [s] of a group's time channel, None when it has none."""
        if time_channel is None:
            return None
        raw = self.data[(group.name, time_channel.name)]
        what = f'{self.path}, group {group.name}'
        if raw.dtype.kind == 'M':
            ns = _stamps_ns(raw, f'{what}, time channel {time_channel.name!r}')
            if not ns.size:
                return np.zeros(0)
            self.start = int(ns[0]) if self.start is None else self.start
            seconds: Array = ((ns - ns[0]) / NS_PER_S).astype(np.float64)
            return seconds
        return field_vector(what, f'time channel {time_channel.name!r}', raw)

    def waveform_times(self, channel: TdmsChannel, size: int, what: str) -> Array:
        """Return ``wf_start_offset + k * wf_increment`` [s], shifted by wf_start_time."""
        props = channel.properties
        increment = field_number(what, 'wf_increment', props['wf_increment'],
                                 MIN_TIME_STEP_S, MAX_TIME_S)
        offset = field_number(what, 'wf_start_offset', props.get('wf_start_offset', 0.0),
                              -MAX_TIME_S, MAX_TIME_S)
        # As nptdms's time_track computes them (it raises KeyError without an offset).
        t = np.linspace(offset, offset + (size - 1) * increment, size)
        if 'wf_start_time' in props:
            own = _start_ns(channel, what)
            self.start = own if self.start is None else self.start
            # Channels that started later keep their place on the file's time axis.
            t = t + (own - self.start) / NS_PER_S
        return t.astype(np.float64)

    def channel_times(self, channel: TdmsChannel, size: int, t_base: Array | None,
                      time_name: str, what: str) -> Array:
        """Return a channel's times: waveform timing, else the group's times, else --dt."""
        if 'wf_increment' in channel.properties:
            return self.waveform_times(channel, size, what)
        if t_base is not None:
            if t_base.size != size:
                raise DataFileError(f'{what} has {size} values but the time channel '
                                    f'{time_name!r} {t_base.size}; ragged channels')
            return t_base
        if self.options.dt is not None:
            return (np.arange(size) * self.options.dt).astype(np.float64)
        raise DataFileError(f'{what} has no waveform timing (wf_increment) and its group no '
                            'time channel; give --dt')

    def group_channels(self, group: TdmsGroup) -> list[Channel]:
        """Return the numeric channels of one group with their times."""
        time_channel = _time_channel(group)
        t_base = self.time_base(group, time_channel)
        channels = []
        for channel in group.channels():
            if channel is time_channel:
                continue
            raw = self.data[(group.name, channel.name)]
            if raw.dtype.kind not in 'biuf':
                self.problems.append(f'channel {group.name}/{channel.name} holds {raw.dtype} '
                                     'data, not real numbers; skipped')
                continue
            what = f'{self.path}, channel {group.name}/{channel.name}'
            t = self.channel_times(channel, raw.size, t_base,
                                   time_channel.name if time_channel is not None else '', what)
            channels.append(Channel(channel.name, group.name, _unit(channel),
                                    times_checked(t, what), np.asarray(raw, dtype=np.float64)))
        return channels


def read_tdms(path: Path, options: ReadOptions) -> DataFile:
    """
    Read a LabVIEW ``.tdms`` file.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    options : ReadOptions
        ``dt`` [s] gives the times of channels without waveform timing or time channel.

    Returns
    -------
    DataFile
        One group per TDMS group, one channel per numeric TDMS channel; ``start_ns`` from
        the first channel's ``wf_start_time`` (or the time channel's first timestamp).

    Raises
    ------
    DataFileError
        The file is not a regular file or not TDMS (whatever nptdms raises, as one line),
        a waveform property or time channel is of the wrong type or out of range, a
        channel has no times and no ``dt`` was given, or the times of a channel do not
        increase.

    """
    load_problems: list[str] = []
    tdms, data = _load(path, load_problems)
    reading = _Reading(path, options, data)
    channels = [ch for group in tdms.groups() for ch in reading.group_channels(group)]
    if not channels:
        raise DataFileError(f'{path} holds no numeric channel')
    start = reading.start
    return DataFile(path, 'tdms', tuple(channels), start_ns=start,
                    start_note='wf_start_time (UTC)' if start is not None else '',
                    problems=tuple(dict.fromkeys(load_problems + reading.problems)))
