"""
LabVIEW TDMS files, read with ``nptdms``: groups of channels with waveform timing.

``nptdms`` does all the format work (segments, raw data, DAQmx scaling, properties); this
module only maps its groups and channels onto :class:`~sysid.datafiles.records.Channel`:

- times: ``wf_start_offset + k * wf_increment`` (``TdmsChannel.time_track``) for a
  waveform channel; else a channel of the same group named ``time``/``t`` (numbers in
  seconds, or TDMS timestamps); else ``--dt``; else the channel is refused;
- the start time: the channel's ``wf_start_time`` (UTC, as TDMS stores it);
- units: the ``unit_string`` property (NI_UnitDescription as a fallback);
- non-numeric channels (strings) are skipped, and a problem says so.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

# nptdms and lvm_read ship no type information (no py.typed).
from nptdms import TdmsFile  # type: ignore[import-untyped]
from nptdms.tdms import TdmsChannel, TdmsGroup  # type: ignore[import-untyped]
import numpy as np
from numpy.typing import NDArray

from sysid.datafiles.records import Channel, DataFile, ReadOptions, times_checked
from sysid.errors import DataFileError
from sysid.timebase import NS_PER_S, to_seconds

__all__ = ['MAGIC', 'read_tdms']

#: A TDMS file starts with this segment tag.
MAGIC = b'TDSm'
Array = NDArray[np.float64]
TIME_NAMES = ('time', 't', 'timestamp', 'time [s]', 'time_s')


def _ns(stamp: Any) -> int:
    """Convert a numpy datetime64 to integer ns since the epoch."""
    return int(np.datetime64(stamp, 'ns').astype(np.int64))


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
        The file is not TDMS, or a channel has no times and no ``dt`` was given, or the
        times of a channel do not increase.

    """
    try:
        tdms = TdmsFile.read(path)
    except (ValueError, KeyError, OSError, EOFError) as err:
        raise DataFileError(f'{path} is not a readable TDMS file ({err})') from err
    channels: list[Channel] = []
    problems: list[str] = []
    start: int | None = None
    for group in tdms.groups():
        time_channel = _time_channel(group)
        t_base: Array | None = None
        if time_channel is not None:
            raw = time_channel[:]
            if np.issubdtype(raw.dtype, np.datetime64):
                ns = raw.astype('datetime64[ns]').astype(np.int64)
                start = int(ns[0]) if start is None and ns.size else start
                t_base = ((ns - ns[0]) / NS_PER_S).astype(np.float64)
            else:
                t_base = np.asarray(raw, dtype=np.float64)
        for channel in group.channels():
            if channel is time_channel:
                continue
            raw = channel[:]
            if not (np.issubdtype(raw.dtype, np.number) or raw.dtype == bool):
                problems.append(f'channel {group.name}/{channel.name} holds {raw.dtype} '
                                'data, not numbers; skipped')
                continue
            values = np.asarray(raw, dtype=np.float64)
            what = f'{path}, channel {group.name}/{channel.name}'
            if 'wf_increment' in channel.properties:
                t = np.asarray(channel.time_track(), dtype=np.float64)
                if 'wf_start_time' in channel.properties:
                    own = _ns(channel.properties['wf_start_time'])
                    start = own if start is None else start
                    # Channels that started later keep their place on the file's time axis.
                    t = t + to_seconds(own - start)
            elif t_base is not None:
                if t_base.size != values.size:
                    raise DataFileError(f'{what} has {values.size} values but the time '
                                        f'channel {time_channel.name!r} '  # type: ignore[union-attr]
                                        f'{t_base.size}; ragged channels')
                t = t_base
            elif options.dt is not None:
                t = (np.arange(values.size) * options.dt).astype(np.float64)
            else:
                raise DataFileError(f'{what} has no waveform timing (wf_increment) and its '
                                    'group no time channel; give --dt')
            channels.append(Channel(channel.name, group.name, _unit(channel),
                                    times_checked(t, what), values))
    if not channels:
        raise DataFileError(f'{path} holds no numeric channel')
    return DataFile(path, 'tdms', tuple(channels), start_ns=start,
                    start_note='wf_start_time (UTC)' if start is not None else '',
                    problems=tuple(problems))
