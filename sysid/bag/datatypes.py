"""
The records of the bag layer: summaries, signals, raw messages and the state of a scan.

Times in the public records are float seconds; only :class:`RawMessage` keeps integer
nanoseconds, for replaying (:mod:`sysid.timebase` converts).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
import struct
from typing import Any, Callable, TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from rosbags.serde import SerdeError
from rosbags.typesys.base import TypesysError

from sysid.errors import BagError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ['ARRAY_TYPES', 'BagInfo', 'JOINT_STATE', 'RawMessage', 'SCALAR_TYPES', 'Scan',
           'Signal', 'TopicInfo', 'TopicStats', 'USABLE_TYPES', 'Wanted', 'absolute_topic',
           'topic_list']

JOINT_STATE = 'sensor_msgs/msg/JointState'
SCALAR_TYPES = tuple(f'std_msgs/msg/{name}' for name in (
    'Float64', 'Float32', 'Int8', 'Int16', 'Int32', 'Int64',
    'UInt8', 'UInt16', 'UInt32', 'UInt64'))
ARRAY_TYPES = ('std_msgs/msg/Float64MultiArray', 'std_msgs/msg/Float32MultiArray')
#: Message types whose numbers :func:`read_signal` can extract.
USABLE_TYPES: tuple[str, ...] = (JOINT_STATE, *SCALAR_TYPES, *ARRAY_TYPES)


def absolute_topic(topic: str) -> str:
    """Return a topic name with exactly one leading slash, as rosbag2 stores it."""
    return '/' + topic.lstrip('/')



@dataclass(frozen=True)
class TopicInfo:
    """
    One topic of a bag.

    Attributes
    ----------
    name : str
        Topic name as recorded (absolute, e.g. ``/plant/input``).
    msgtype : str
        Message type, e.g. ``sensor_msgs/msg/JointState``.
    count : int
        Number of messages that could be read.
    start, end : float or None
        Log time of the first and last message [s since the epoch]; None when count is 0.
    duration : float or None
        ``end - start`` [s]; None when count is 0.
    rate_hz : float or None
        Mean rate ``(count - 1) / duration`` [Hz]; None with fewer than 2 messages or a
        zero duration.

    """

    name: str
    msgtype: str
    count: int
    start: float | None
    end: float | None
    duration: float | None
    rate_hz: float | None


@dataclass(frozen=True)
class BagInfo:
    """
    Summary of a bag, from reading every message's log time.

    Attributes
    ----------
    path : pathlib.Path
        The bag as given (folder or ``.mcap`` / ``.db3`` file).
    storage : str
        ``'mcap'`` or ``'sqlite3'``.
    topics : tuple of TopicInfo
        Topics sorted by name.
    start, end, duration : float or None
        Log time of the first and last message [s since the epoch] and their difference
        [s]; None when the bag holds no message.
    message_count : int
        Messages that could be read.
    complete : bool
        False when the bag was not closed cleanly (no MCAP summary/footer) and only the
        complete chunks were recovered.
    problems : tuple of str
        One sentence per problem found (not closed cleanly, missing metadata.yaml, ...).
    damaged : tuple of str
        The problems that mean data were skipped or the bag's files disagree (a chunk that
        fails its CRC, a damaged summary, messages lost from the end, a file named twice);
        also in ``problems``. Empty for an intact bag.

    """

    path: Path
    storage: str
    topics: tuple[TopicInfo, ...]
    start: float | None
    end: float | None
    duration: float | None
    message_count: int
    complete: bool
    problems: tuple[str, ...]
    damaged: tuple[str, ...] = ()


@dataclass(frozen=True)
class Signal:
    """
    Numbers of one topic as time-major arrays.

    Attributes
    ----------
    topic : str
        Topic name as recorded.
    msgtype : str
        Message type.
    names : tuple of str
        Column names: JointState ``name`` entries, ``data`` for scalar messages,
        ``data0``, ``data1``, ... for multi-arrays.
    t : (N,) ndarray of float
        Sample times [s]: the header stamp when the message has one, else the log time.
    values : (N, k) ndarray of float
        One row per message, one column per name; NaN where a message lacks a value.
    stamp_source : {'header', 'log', 'file'}
        Where ``t`` comes from (``'file'``: a data file's times, :mod:`sysid.datafiles`).
    problems : tuple of str
        Problems of the bag and of this topic (missing values, stamps going backwards).

    """

    topic: str
    msgtype: str
    names: tuple[str, ...]
    t: NDArray[np.float64]
    values: NDArray[np.float64]
    stamp_source: str
    problems: tuple[str, ...]


@dataclass(frozen=True)
class RawMessage:
    """
    One serialized message, for replaying it unchanged.

    Attributes
    ----------
    topic : str
        Topic name as recorded.
    msgtype : str
        Message type.
    log_time_ns : int
        Log (receive) time [ns since the epoch], kept as an integer for exact replay.
    data : bytes
        CDR-serialized message.

    """

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


# ---------------------------------------------------------------- reading: one scan


@dataclass
class TopicStats:
    """Count and first/last log time [ns] of one topic while scanning."""

    msgtype: str
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0

    def add(self, log_ns: int) -> None:
        """Account for one message logged at log_ns."""
        if self.count == 0:
            self.first_ns = log_ns
        self.first_ns = min(self.first_ns, log_ns)
        self.last_ns = max(self.last_ns, log_ns)
        self.count += 1


@dataclass
class Scan:
    """What one pass over a bag found; ``messages`` holds only the wanted topics."""

    storage: str
    typestore: Typestore
    topics: dict[str, TopicStats] = field(default_factory=dict)
    messages: list[RawMessage] = field(default_factory=list)
    complete: bool = True
    problems: list[str] = field(default_factory=list)
    damaged: list[str] = field(default_factory=list)

    def damage(self, problem: str) -> None:
        """Note a problem that lost data or makes the bag's files disagree (also a problem)."""
        self.damaged.append(problem)
        self.problems.append(problem)

    def add(self, topic: str, msgtype: str, log_ns: int, data: bytes | None) -> None:
        """Count one message and keep it when data is given."""
        self.topics.setdefault(topic, TopicStats(msgtype)).add(log_ns)
        if data is not None:
            self.messages.append(RawMessage(topic, msgtype, log_ns, bytes(data)))

    def deserialize(self, message: RawMessage) -> Any:
        """Decode one message with the bag's typestore."""
        try:
            return self.typestore.deserialize_cdr(message.data, message.msgtype)
        except (SerdeError, KeyError, TypesysError, ValueError, struct.error) as err:
            raise BagError(f'cannot decode a {message.msgtype} message of topic '
                           f'{message.topic}: {err}') from err


Wanted = Callable[[str], bool]


def topic_list(scan: Scan) -> str:
    """List topics with their types, for error messages."""
    return ', '.join(f'{name} ({stats.msgtype})' for name, stats in sorted(scan.topics.items()))
