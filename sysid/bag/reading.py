"""Bag summaries (:func:`bag_info`) and serialized messages for replay."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from sysid.bag.datatypes import (
    absolute_topic,
    BagInfo,
    RawMessage,
    Scan,
    topic_list,
    TopicInfo,
    TopicStats,
)
from sysid.bag.scan import scan_bag
from sysid.errors import BagError
from sysid.timebase import to_seconds

__all__ = ['bag_info', 'read_raw_messages']


def bag_info(path: str | Path) -> BagInfo:
    """
    Summarize a bag: storage, topics with counts, times and rates, and problems.

    Parameters
    ----------
    path : str or pathlib.Path
        A rosbag2 folder, a single ``.mcap`` file or a ``.db3`` file.

    Returns
    -------
    BagInfo
        Times in float seconds since the epoch (log times), rates in Hz.

    Raises
    ------
    BagError
        The path is missing, is not a bag, its metadata is corrupt, or nothing is readable.

    """
    path = Path(path)
    return _info_from_scan(path, scan_bag(path, lambda _topic: False))


def _info_from_scan(path: Path, scan: Scan) -> BagInfo:
    """Build the public BagInfo from one scan."""
    topics = tuple(_topic_info(name, stats) for name, stats in sorted(scan.topics.items()))
    counted = [stats for stats in scan.topics.values() if stats.count]
    start = to_seconds(min(s.first_ns for s in counted)) if counted else None
    end = to_seconds(max(s.last_ns for s in counted)) if counted else None
    return BagInfo(
        path=path, storage=scan.storage, topics=topics, start=start, end=end,
        duration=None if start is None or end is None else end - start,
        message_count=sum(s.count for s in counted), complete=scan.complete,
        problems=tuple(scan.problems), damaged=tuple(scan.damaged))


def _topic_info(name: str, stats: TopicStats) -> TopicInfo:
    """Build the public TopicInfo from scan statistics."""
    if not stats.count:
        return TopicInfo(name, stats.msgtype, 0, None, None, None, None)
    start, end = to_seconds(stats.first_ns), to_seconds(stats.last_ns)
    duration = end - start
    rate = (stats.count - 1) / duration if stats.count > 1 and duration > 0 else None
    return TopicInfo(name, stats.msgtype, stats.count, start, end, duration, rate)


def read_raw_messages(path: str | Path,
                      topics: Sequence[str] | None = None) -> tuple[list[RawMessage], BagInfo]:
    """
    Read serialized messages in log-time order, for replaying them unchanged.

    Parameters
    ----------
    path : str or pathlib.Path
        A rosbag2 folder, a single ``.mcap`` file or a ``.db3`` file.
    topics : sequence of str, optional
        Topics to read (with or without leading ``/``); default all.

    Returns
    -------
    tuple
        ``(messages, info)``: the messages sorted by log time (stable, so equal times keep
        the bag's order) and the bag's :class:`BagInfo`.  All are held in memory.

    Raises
    ------
    BagError
        The bag cannot be read or a requested topic is not in it.

    """
    path = Path(path)
    chosen = None if topics is None else {absolute_topic(t) for t in topics}
    scan = scan_bag(path, lambda name: chosen is None or absolute_topic(name) in chosen)
    missing = sorted((chosen or set()) - {absolute_topic(name) for name in scan.topics})
    if missing:
        raise BagError(f'bag {path} has no topic {", ".join(missing)}; its topics: '
                       f'{topic_list(scan)}')
    messages = sorted(scan.messages, key=lambda m: m.log_time_ns)
    return messages, _info_from_scan(path, scan)
