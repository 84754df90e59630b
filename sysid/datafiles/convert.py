"""
Convert data files into rosbag2 bags for ``replay``, and bags into CSV or MATLAB files.

File -> bag: one ``sensor_msgs/msg/JointState`` topic per chosen group of channels
(``name`` = the channel names, or names given), one message per sample, ``header.stamp``
and log time = the file's start time (when it has one) plus the sample time, in whole
nanoseconds, written with :class:`sysid.bag.BagWriter` (MCAP by default).

Bag -> file: every topic with numbers (or the chosen ones) as :func:`sysid.bag.read_signal`
reads it. CSV: one ``time [s]`` column (the union of the topics' stamps, written as the
shortest text that reads back to the same float) and one ``TOPIC:NAME`` column per signal,
empty where a topic has no sample at that stamp, which is what :mod:`~sysid.datafiles.csvfile`
reads back into the same topics. MAT: one struct per topic with fields ``topic``,
``names``, ``t`` (N, 1) [s] and ``values`` (N, k).

The exported times are the float seconds that ``read_signal`` gives: exact to the
nanosecond for stamps counted from zero (sim time, the sample bags), but for stamps since
the epoch (~1.7e9 s) a float resolves only ~0.2 us, so a bag -> CSV -> bag round trip
moves such stamps by up to ~0.1 us.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
import math
from pathlib import Path
import re
from typing import Sequence

import numpy as np
from numpy.typing import NDArray
import scipy.io

from sysid.bag.datatypes import Signal, USABLE_TYPES
from sysid.bag.reading import bag_info
from sysid.bag.signals import read_signal
from sysid.bag.writing import BagWriter
from sysid.datafiles.channels import Channel, DataFile
from sysid.errors import ConfigError, DataFileError
from sysid.timebase import to_ns, to_stamp

__all__ = ['TopicChoice', 'bag_to_file', 'check_topic_name', 'file_to_bag', 'parse_topic_choice',
           'ros_topic_problem', 'topic_name']

Array = NDArray[np.float64]
JOINT_STATE = 'sensor_msgs/msg/JointState'
#: Longest fully qualified topic name ROS accepts (rmw: 255 less the 8 of a DDS prefix).
MAX_TOPIC_LENGTH = 255 - 8
_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


def ros_topic_problem(topic: str) -> str | None:
    """
    Why ``topic`` (made absolute, as a bag stores it) is not a valid ROS topic name, or None.

    The rule of ``rmw_validate_full_topic_name``, which the replay node's publishers apply:
    tokens of ASCII letters, digits and underscores, none starting with a digit, separated
    by single slashes, no trailing slash, at most :data:`MAX_TOPIC_LENGTH` characters.
    """
    full = '/' + topic.lstrip('/')
    if len(full) > MAX_TOPIC_LENGTH:
        return f'it is longer than {MAX_TOPIC_LENGTH} characters'
    tokens = full[1:].split('/')
    if not all(tokens):
        return 'it has an empty part (a repeated or trailing /)'
    bad = next((token for token in tokens if not _TOKEN.fullmatch(token)), None)
    if bad is not None:
        return (f'its part {bad!r} must be ASCII letters, digits and _ and must not start '
                'with a digit')
    return None


def check_topic_name(topic: str, option: str) -> str:
    """Return ``topic`` if ROS accepts it as a topic name; ConfigError naming ``option``."""
    problem = ros_topic_problem(topic)
    if problem is not None:
        raise ConfigError(f'{option} {topic!r} is not a valid ROS topic name: {problem} '
                          f'(e.g. {topic_name(topic)})')
    return topic


@dataclass(frozen=True)
class TopicChoice:
    """
    One topic of the bag to write.

    Attributes
    ----------
    topic : str
        Topic name, e.g. ``plant/input``.
    channels : tuple of (str, str)
        ``(joint_name, channel)`` pairs: the JointState name and the file's channel
        (``NAME`` or ``GROUP:NAME``).

    """

    topic: str
    channels: tuple[tuple[str, str], ...]


def parse_topic_choice(spec: str) -> TopicChoice:
    """
    Parse ``TOPIC:NAME=CHANNEL,...`` (or ``TOPIC:CHANNEL,...``, names kept).

    Parameters
    ----------
    spec : str
        E.g. ``'plant/input:pump=Excitation (Trigger)'`` or ``'vibration:m_1,m_2'``.

    Returns
    -------
    TopicChoice
        The topic and its channels.

    Raises
    ------
    ConfigError
        The spec has no topic or no channel.

    """
    topic, sep, rest = spec.partition(':')
    items = [item.strip() for item in rest.split(',')] if sep else []
    if not topic.strip('/ ') or not items or not all(items):
        raise ConfigError(f'--topic {spec!r} is malformed; write TOPIC:CHANNEL[,CHANNEL...] or '
                          'TOPIC:NAME=CHANNEL[,...], e.g. plant/input:pump=Excitation')
    pairs = []
    for item in items:
        name, eq, channel = item.partition('=')
        pairs.append((name.strip(), channel.strip()) if eq else (item, item))
    return TopicChoice(check_topic_name(topic.strip(), '--topic'), tuple(pairs))


def topic_name(group: str) -> str:
    """Make a valid ROS topic name of a group name: ``short.lvm`` -> ``/short_lvm``."""
    parts = [re.sub(r'\W', '_', part, flags=re.ASCII) for part in group.split('/') if part]
    parts = [f'_{p}' if p[0].isdigit() else p for p in parts if p.strip('_')] or ['data']
    return '/' + '/'.join(parts)


def _find(data: DataFile, spec: str) -> Channel:
    """Return the channel named NAME or GROUP:NAME, or raise listing the channels."""
    group, sep, name = spec.rpartition(':')
    found = [ch for ch in data.channels
             if (ch.name == name and (not sep or ch.group.lstrip('/') == group.lstrip('/')))
             or ch.name == spec]
    if len(found) != 1:
        what = 'no channel' if not found else f'{len(found)} channels named'
        raise DataFileError(f'{data.path} has {what} {spec!r}; its channels: {data.listing()}')
    return found[0]


def _choices(data: DataFile, topics: Sequence[TopicChoice]) -> list[tuple[str, list[str],
                                                                         list[Channel]]]:
    """Resolve the chosen topics, default one per group, to (topic, names, channels)."""
    if topics:
        _check_distinct([choice.topic for choice in topics])
        return [(choice.topic, [name for name, _ in choice.channels],
                 [_find(data, channel) for _, channel in choice.channels])
                for choice in topics]
    return [(topic_name(data.path.stem if group == data.path.name else group),
             [ch.name for ch in data.in_group(group)], list(data.in_group(group)))
            for group in data.groups]


def _check_distinct(topics: Sequence[str]) -> None:
    """Refuse a topic named by two --topic specs (their values would share the stamps)."""
    seen: set[str] = set()
    for topic in topics:
        full = '/' + topic.lstrip('/')
        if full in seen:
            raise ConfigError(f'topic {full} is given twice with --topic; give it once, with '
                              'all its channels: --topic TOPIC:NAME=CHANNEL,NAME=CHANNEL')
        seen.add(full)


def _real_values(data: DataFile, topic: str, channels: Sequence[Channel]) -> Array:
    """Return the channels' values as (N, k) floats; refuse a complex channel (not cut it)."""
    for ch in channels:
        if np.iscomplexobj(ch.values):
            raise DataFileError(f'{data.path}: channel {ch.name!r} (topic {topic}) holds '
                                'complex numbers, and JointState positions are real; save '
                                'its real and imaginary parts as two channels')
    return np.column_stack([np.asarray(ch.values, dtype=np.float64) for ch in channels])


def file_to_bag(data: DataFile, out: str | Path, topics: Sequence[TopicChoice] = (),
                storage: str = 'mcap') -> dict[str, int]:
    """
    Write the channels of a file to a new bag, one JointState topic per group.

    Parameters
    ----------
    data : DataFile
        A read file.
    out : str or pathlib.Path
        Bag folder to create; it must not exist.
    topics : sequence of TopicChoice, optional
        Topics to write and their channels; default one topic per group of the file, named
        after it (:func:`topic_name`), with the channel names.
    storage : {'mcap', 'sqlite3'}
        Storage plugin.

    Returns
    -------
    dict of str to int
        Messages written per topic. Samples where every chosen channel is empty are left
        out; a NaN of one channel is written as NaN.

    Raises
    ------
    DataFileError
        A channel is missing, channels of one topic have different times, or a time would
        be before the epoch (negative times in a file without a start time).
    BagError
        The bag folder exists or cannot be written.

    """
    plan = _choices(data, topics)
    rows: list[tuple[int, str, list[str], Array]] = []
    counts: dict[str, int] = {}
    offset = data.start_ns or 0
    for topic, names, channels in plan:
        if len(set(names)) != len(names):
            raise DataFileError(f'topic {topic}: names {names!r} repeat; give each channel its '
                                'own NAME=CHANNEL')
        t = channels[0].t
        for ch in channels[1:]:
            if not np.array_equal(ch.t, t):
                raise DataFileError(f'channels {channels[0].name!r} and {ch.name!r} of '
                                    f'{data.path} have different sample times; put them on '
                                    'separate topics with --topic')
        values = _real_values(data, topic, channels)
        stamps = [offset + to_ns(x) for x in t.tolist()]
        if stamps and min(stamps) < 0:
            raise DataFileError(f'{data.path}: times before 0 s in a file without a start '
                                f'time (first {t[0]!r} s) cannot be bag stamps')
        keep = np.any(np.isfinite(values), axis=1)
        rows += [(stamps[i], topic, names, values[i]) for i in np.flatnonzero(keep).tolist()]
        counts[topic] = int(keep.sum())
    rows.sort(key=lambda row: row[0])
    writer = BagWriter(out, storage)
    store = writer.typestore
    joint_state, header, stamp = (store.types[JOINT_STATE], store.types['std_msgs/msg/Header'],
                                  store.types['builtin_interfaces/msg/Time'])
    for topic in counts:
        writer.add_topic(topic, JOINT_STATE)
    empty = np.zeros(0)
    for ns, topic, names, row in rows:
        sec, nanosec = to_stamp(ns)
        msg = joint_state(header=header(stamp=stamp(sec=sec, nanosec=nanosec), frame_id=''),
                          name=list(names), position=np.asarray(row, dtype=np.float64),
                          velocity=empty, effort=empty)
        writer.write(topic, ns, bytes(store.serialize_cdr(msg, JOINT_STATE)))
    writer.close()
    return {('/' + t.lstrip('/')): n for t, n in counts.items()}


def _bag_signals(bag: str | Path, topics: Sequence[str]) -> list[Signal]:
    """Read the chosen topics (default: all with numbers) of a bag."""
    if not topics:
        topics = [t.name for t in bag_info(bag).topics
                  if t.msgtype in USABLE_TYPES and t.count]
        if not topics:
            raise DataFileError(f'bag {bag} has no topic with numbers to export')
    signals = [read_signal(bag, topic) for topic in topics]
    for sig in signals:
        if not sig.names:
            raise DataFileError(f'topic {sig.topic} of bag {bag} holds messages without names '
                                '(JointState.name is empty), and sysid reads values by name; '
                                'record it with names, or leave it out: --topic TOPIC for '
                                'each topic to export')
    return signals


def _cell(x: float) -> str:
    """Write a float as the shortest text that reads back to it; empty for NaN."""
    return '' if math.isnan(x) else repr(x)


#: Largest CSV table written [cells]: 2^28 cells are 2 GiB of floats and ~5 GiB of text.
MAX_CSV_CELLS = 2**28


def _check_table_size(out: Path, rows: int, columns: int) -> None:
    """Refuse a CSV table (one row per stamp of any topic) too large to hold or write."""
    if rows * (columns + 1) > MAX_CSV_CELLS:
        raise DataFileError(f'{out}: a CSV of {rows} stamps x {columns} signals would have '
                            f'{rows * (columns + 1):.3g} cells, more than {MAX_CSV_CELLS:.3g}; '
                            'export to .mat, or fewer topics with --topic')


def bag_to_file(bag: str | Path, out: str | Path, topics: Sequence[str] = ()) -> dict[str, int]:
    """
    Write topics of a bag to a CSV or MATLAB file.

    Parameters
    ----------
    bag : str or pathlib.Path
        A rosbag2 folder, ``.mcap`` or ``.db3`` file.
    out : str or pathlib.Path
        ``*.csv`` or ``*.mat``; it must not exist.
    topics : sequence of str, optional
        Topics to write; default every topic with numbers.

    Returns
    -------
    dict of str to int
        Samples written per topic.

    Raises
    ------
    DataFileError
        The output exists or has another extension, or a topic repeats a stamp (a CSV row
        per stamp could not hold it).
    BagError
        The bag cannot be read or lacks a topic.

    """
    out = Path(out)
    if out.suffix.lower() not in ('.csv', '.mat'):
        raise DataFileError(f'{out}: the output of a bag must end in .csv or .mat')
    if out.exists():
        raise DataFileError(f'{out} exists already; choose another output file')
    signals = _bag_signals(bag, topics)
    if out.suffix.lower() == '.mat':
        structs = {}
        for sig in signals:
            key = topic_name(sig.topic).strip('/').replace('/', '_')
            structs[key] = {'topic': sig.topic, 'names': np.array(sig.names, dtype=object),
                            't': sig.t.reshape(-1, 1), 'values': sig.values}
        scipy.io.savemat(out, structs, do_compression=True, oned_as='column')
        return {sig.topic: sig.t.size for sig in signals}
    for sig in signals:
        if np.unique(sig.t).size != sig.t.size:
            raise DataFileError(f'topic {sig.topic} of {bag} repeats stamps, so one CSV row per '
                                'stamp cannot hold it; export it to .mat')
    stamps = np.unique(np.concatenate([sig.t for sig in signals]))
    _check_table_size(out, stamps.size, sum(len(sig.names) for sig in signals))
    table = np.full((stamps.size, sum(len(sig.names) for sig in signals)), np.nan)
    header = ['time [s]']
    col = 0
    for sig in signals:
        rows = np.searchsorted(stamps, sig.t)
        table[rows, col:col + len(sig.names)] = sig.values
        header += [f'{sig.topic}:{name}' for name in sig.names]
        col += len(sig.names)
    with out.open('w', newline='') as file:
        writer = csv.writer(file)
        writer.writerow(header)
        for t, row in zip(stamps.tolist(), table.tolist()):
            writer.writerow([repr(t), *map(_cell, row)])
    return {sig.topic: sig.t.size for sig in signals}
