"""Numbers of one topic as time-major arrays: :func:`read_signal`."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence, TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from sysid.bag.records import (
    absolute_topic,
    JOINT_STATE,
    SCALAR_TYPES,
    Scan,
    Signal,
    topic_list,
    USABLE_TYPES,
)
from sysid.bag.scan import scan_bag
from sysid.errors import BagError, ConfigError
from sysid.timebase import from_stamp, to_seconds

if TYPE_CHECKING:
    from sysid.datafiles.records import ReadOptions

__all__ = ['parse_topic_spec', 'read_signal']


def parse_topic_spec(spec: str) -> tuple[str, tuple[str, ...] | None]:
    """
    Split ``'topic:name1,name2'`` into the topic and the chosen column names.

    Parameters
    ----------
    spec : str
        ``'plant/input'`` (all columns) or ``'plant/input:pump'`` (named columns,
        comma-separated).

    Returns
    -------
    tuple
        ``(topic, names)``; names is None when the spec names no column.

    Raises
    ------
    ConfigError
        The topic or a column name is empty.

    """
    topic, sep, rest = spec.partition(':')
    names = tuple(name.strip() for name in rest.split(',')) if sep else None
    if not topic.strip('/ ') or (names is not None and not all(names)):
        raise ConfigError(f'topic spec {spec!r} is malformed; write TOPIC or '
                          'TOPIC:NAME[,NAME...], e.g. plant/input:pump')
    return topic.strip(), names


def read_signal(path: str | Path, topic: str, names: Sequence[str] | None = None,
                options: ReadOptions | None = None) -> Signal:
    """
    Read the numbers of one topic as time-major arrays.

    Parameters
    ----------
    path : str or pathlib.Path
        A rosbag2 folder, a single ``.mcap`` file or a ``.db3`` file; or a data file
        (``.lvm``, ``.tdms``, ``.csv``, ``.mat``), read by :mod:`sysid.datafiles`.
    topic : str
        Topic name, with or without the leading ``/``; for a data file the file, a group
        or (names None) a channel: see :func:`sysid.datafiles.to_signal`.
    names : sequence of str, optional
        Columns to return (JointState names, ``data`` or ``data0``...); default all columns
        of the first message.
    options : sysid.datafiles.ReadOptions, optional
        Read path as a data file with these options (forced format, CSV separator...);
        default: a data file by its extension, anything else as a bag.

    Returns
    -------
    Signal
        ``t`` (N,) [s] and ``values`` (N, k); NaN values are kept for the caller to decide.

    Raises
    ------
    BagError
        The bag cannot be read, the topic is missing, has no usable numbers or no messages,
        or a name is not in the messages.
    DataFileError
        A data file cannot be read or lacks the channel.

    """
    # Imported here: sysid.datafiles builds on sysid.bag's Signal.
    from sysid.datafiles import is_data_file, read_file_signal
    if options is not None or is_data_file(path):
        return read_file_signal(path, topic, names, options)
    path = Path(path)
    wanted_topic = absolute_topic(topic)
    scan = scan_bag(path, lambda name: absolute_topic(name) == wanted_topic)
    recorded = next((name for name in scan.topics if absolute_topic(name) == wanted_topic), None)
    if recorded is None:
        raise BagError(_missing_topic_message(path, topic, scan))
    msgtype = scan.topics[recorded].msgtype
    if msgtype not in USABLE_TYPES:
        raise BagError(f'topic {recorded} of bag {path} has type {msgtype}, which holds no '
                       f'numbers sysid can use; usable types: {", ".join(USABLE_TYPES)}')
    if not scan.messages:
        raise BagError(f'topic {recorded} of bag {path} has no messages')
    samples = [_sample(scan.deserialize(msg), msgtype, msg.log_time_ns) for msg in scan.messages]
    return _build_signal(recorded, msgtype, samples, names, scan.problems)


def _missing_topic_message(path: Path, topic: str, scan: Scan) -> str:
    """Explain a missing topic; say so differently when no topic has usable numbers."""
    topics = topic_list(scan) or 'none'
    if not any(stats.msgtype in USABLE_TYPES for stats in scan.topics.values()):
        return (f'bag {path} has no topic with usable numbers (asked for {topic}); its '
                f'topics: {topics}; usable types: {", ".join(USABLE_TYPES)}')
    return f'bag {path} has no topic {topic}; its topics: {topics}'


@dataclass(frozen=True)
class _Sample:
    """Numbers of one message: names, values, header stamp (ns or None) and log time (ns)."""

    names: tuple[str, ...]
    values: NDArray[np.float64]
    stamp_ns: int | None
    log_ns: int


def _sample(msg: Any, msgtype: str, log_ns: int) -> _Sample:
    """Extract the numbers of one decoded message of a usable type."""
    if msgtype == JOINT_STATE:
        stamp = msg.header.stamp
        position = np.asarray(msg.position, dtype=np.float64)
        return _Sample(tuple(msg.name), position, from_stamp(stamp.sec, stamp.nanosec), log_ns)
    if msgtype in SCALAR_TYPES:
        return _Sample(('data',), np.array([float(msg.data)]), None, log_ns)
    data = np.asarray(msg.data, dtype=np.float64)
    return _Sample(tuple(f'data{i}' for i in range(data.size)), data, None, log_ns)


def _build_signal(topic: str, msgtype: str, samples: list[_Sample],
                  names: Sequence[str] | None, bag_problems: list[str]) -> Signal:
    """Align the samples' values by name into (N, k) and pick the time source."""
    problems = list(bag_problems)
    available = list(dict.fromkeys(name for s in samples for name in s.names))
    columns = tuple(names) if names is not None else samples[0].names
    if unknown := [name for name in columns if name not in available]:
        raise BagError(f'topic {topic} has no name(s) {", ".join(unknown)}; available names: '
                       f'{", ".join(available) or "none"}')
    values = np.full((len(samples), len(columns)), np.nan)
    lookup: dict[tuple[str, ...], list[int]] = {}
    short = 0
    for row, sample in enumerate(samples):
        index = lookup.setdefault(sample.names, [_index(sample.names, c) for c in columns])
        for col, i in enumerate(index):
            if 0 <= i < sample.values.size:
                values[row, col] = sample.values[i]
            else:
                short += 1
    if short:
        problems.append(f'topic {topic}: {short} value(s) missing in the messages are NaN')
    t, source = _times(samples, topic, problems)
    return Signal(topic, msgtype, columns, t, values, source, tuple(problems))


def _index(names: tuple[str, ...], name: str) -> int:
    """Return the position of name in names, or -1."""
    return names.index(name) if name in names else -1


def _times(samples: list[_Sample], topic: str,
           problems: list[str]) -> tuple[NDArray[np.float64], str]:
    """Return sample times [s] from header stamps if there are any, else log times."""
    stamps = [s.stamp_ns for s in samples]
    source = 'header'
    if any(stamp is None for stamp in stamps):
        source = 'log'
    elif not any(stamps):
        source = 'log'
        problems.append(f'topic {topic}: all header stamps are zero; using the log time')
    ns = [s.log_ns for s in samples] if source == 'log' else stamps
    t = np.array([to_seconds(int(x)) for x in ns], dtype=np.float64)  # type: ignore[arg-type]
    if (backwards := int(np.count_nonzero(np.diff(t) < 0))):
        problems.append(f'topic {topic}: time goes backwards {backwards} time(s)')
    return t, source
