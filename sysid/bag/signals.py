"""Numbers of one topic as time-major arrays: :func:`read_signal`."""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Sequence, TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from sysid.bag.cdr import (
    decode_joint_state,
    decode_joint_states,
    decode_numbers,
    JointStateColumns,
)
from sysid.bag.datatypes import (
    absolute_topic,
    JOINT_STATE,
    RawMessage,
    SCALAR_TYPES,
    Scan,
    Signal,
    topic_list,
    USABLE_TYPES,
)
from sysid.bag.scan import scan_bag
from sysid.bag.stamps import duplicate_stamps_problem, first_of_each_stamp
from sysid.errors import BagError, ConfigError
from sysid.timebase import from_stamp, to_seconds

if TYPE_CHECKING:
    from sysid.datafiles.channels import ReadOptions

__all__ = ['parse_topic_spec', 'read_signal', 'without_duplicate_stamps']

_BAG_SUFFIXES = ('.mcap', '.db3')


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
        A sample whose time an earlier sample had is dropped (the first kept) and counted
        in ``problems``.

    Raises
    ------
    BagError
        The bag cannot be read, the topic is missing, has no usable numbers or no messages,
        or a name is not in the messages.
    DataFileError
        A data file cannot be read or lacks the channel.

    """
    path = Path(path)
    # A bag folder or bag file needs none of sysid.datafiles' readers (npTDMS, scipy.io:
    # 0.1 s of imports per process); imported here, as it builds on sysid.bag's Signal.
    if options is not None or not (path.is_dir() or path.suffix.lower() in _BAG_SUFFIXES):
        from sysid.datafiles import is_data_file, read_file_signal
        if options is not None or is_data_file(path):
            return without_duplicate_stamps(read_file_signal(path, topic, names, options))
    return without_duplicate_stamps(_read_bag_signal(path, topic, names))


def without_duplicate_stamps(signal: Signal) -> Signal:
    """Drop the samples whose time an earlier one had (:mod:`sysid.bag.stamps`), counted."""
    keep = first_of_each_stamp(signal.t)
    dropped = int(keep.size - np.count_nonzero(keep))
    if not dropped:
        return signal
    return replace(signal, t=signal.t[keep], values=signal.values[keep],
                   problems=(*signal.problems, duplicate_stamps_problem(signal.topic, dropped)))


def _read_bag_signal(path: Path, topic: str, names: Sequence[str] | None) -> Signal:
    """:func:`read_signal` of a bag."""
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
        lost = f' that could be read ({"; ".join(scan.damaged)})' if scan.damaged else ''
        raise BagError(f'topic {recorded} of bag {path} has no messages{lost}')
    if msgtype == JOINT_STATE:
        # One byte layout for the whole topic: decoded as columns (sysid.bag.cdr).
        columns = decode_joint_states([msg.data for msg in scan.messages])
        if columns is not None:
            return _signal_from_columns(recorded, msgtype, columns,
                                        [msg.log_time_ns for msg in scan.messages], names,
                                        scan.problems)
    samples, failed, first = [], 0, ''
    for msg in scan.messages:
        try:
            samples.append(_raw_sample(msg, msgtype)
                           or _sample(scan.deserialize(msg), msgtype, msg.log_time_ns))
        except BagError as err:  # a corrupt message: skip and count it, as NaN is
            failed, first = failed + 1, first or str(err)
    problems = list(scan.problems)
    if failed:
        problems.append(f'{failed} message(s) of {recorded} could not be decoded and were '
                        f'skipped (first: {first})')
    if not samples:
        raise BagError(f'no message of topic {recorded} of bag {path} decodes ({first})')
    return _build_signal(recorded, msgtype, samples, names, problems)


def _raw_sample(msg: RawMessage, msgtype: str) -> _Sample | None:
    """Decode one message from its CDR bytes (sysid.bag.cdr); None: use rosbags."""
    if msgtype == JOINT_STATE:
        decoded = decode_joint_state(msg.data)
        if decoded is None:
            return None
        return _Sample(decoded[0], decoded[1], decoded[2], msg.log_time_ns)
    values = decode_numbers(msg.data, msgtype)
    if values is None:
        return None
    label = ('data',) if msgtype in SCALAR_TYPES else \
        tuple(f'data{i}' for i in range(values.size))
    return _Sample(label, values, None, msg.log_time_ns)


def _signal_from_columns(topic: str, msgtype: str, columns: JointStateColumns,
                         log_ns: list[int], names: Sequence[str] | None,
                         bag_problems: list[str]) -> Signal:
    """:func:`_build_signal` for messages that all carry the same names and lengths."""
    problems = list(bag_problems)
    available = list(dict.fromkeys(columns.names))
    chosen = tuple(names) if names is not None else columns.names
    if unknown := [name for name in chosen if name not in available]:
        raise BagError(f'topic {topic} has no name(s) {", ".join(unknown)}; available names: '
                       f'{", ".join(available) or "none"}')
    rows = columns.position.shape[0]
    values = np.full((rows, len(chosen)), np.nan)
    short = 0
    for col, name in enumerate(chosen):
        i = _index(columns.names, name)
        if 0 <= i < columns.position.shape[1]:
            values[:, col] = columns.position[:, i]
        else:
            short += rows
    if short:
        problems.append(f'topic {topic}: {short} value(s) missing in the messages are NaN')
    t, source = _times_from(list(columns.stamp_ns), log_ns, topic, problems)
    return Signal(topic, msgtype, chosen, t, values, source, tuple(problems))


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
    return _times_from([s.stamp_ns for s in samples], [s.log_ns for s in samples], topic,
                       problems)


def _times_from(stamps: Sequence[int | None], logs: Sequence[int], topic: str,
                problems: list[str]) -> tuple[NDArray[np.float64], str]:
    source = 'header'
    if any(stamp is None for stamp in stamps):
        source = 'log'
    elif not any(stamps):
        source = 'log'
        problems.append(f'topic {topic}: all header stamps are zero; using the log time')
    ns = logs if source == 'log' else stamps
    t = np.array([to_seconds(int(x)) for x in ns], dtype=np.float64)  # type: ignore[arg-type]
    if (backwards := int(np.count_nonzero(np.diff(t) < 0))):
        problems.append(f'topic {topic}: time goes backwards {backwards} time(s)')
    return t, source
