"""
Bag I/O: read numeric signals from rosbag2 bags and MCAP files, and write bags.

Readable inputs:

- a rosbag2 folder with sqlite3 ``.db3`` storage (or a ``.db3`` file), read with
  :class:`rosbags.highlevel.AnyReader`;
- a rosbag2 folder with MCAP storage, a folder of MCAP files without ``metadata.yaml``
  (a recorder killed before it wrote one) and a single ``.mcap`` file (Foxglove and other
  MCAP writers): read record by record with the ``mcap`` package's
  :class:`mcap.stream_reader.StreamReader`, which needs no summary, so a file without
  summary/footer is recovered up to its last complete chunk; messages are decoded with a
  rosbags typestore holding the schemas stored in the file (fallback: ROS 2 Jazzy's types).

Times: bags store integer nanoseconds; this module converts them to float seconds once,
here (``ns / 1e9``, correctly rounded by Python's int division), and every public result
is in seconds.  Only :class:`RawMessage` keeps the integer nanoseconds, for replaying.
Nothing here imports rclpy.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime, timezone
import math
from pathlib import Path
import struct
from typing import TYPE_CHECKING, Any, BinaryIO, Callable, Mapping, Sequence

from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Message, Schema
from mcap.stream_reader import StreamReader
import numpy as np
from numpy.typing import NDArray
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError, StoragePlugin, Writer, WriterError
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.serde import SerdeError
from rosbags.typesys import get_types_from_idl, get_types_from_msg, get_typestore, Stores
from rosbags.typesys.base import TypesysError
from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from sysid.errors import BagError, ConfigError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = [
    'BagInfo',
    'BagWriter',
    'RawMessage',
    'Signal',
    'TopicInfo',
    'USABLE_TYPES',
    'bag_info',
    'iso_utc',
    'parse_topic_spec',
    'read_raw_messages',
    'read_signal',
    'write_joint_state_bag',
]

JOINT_STATE = 'sensor_msgs/msg/JointState'
_SCALAR_TYPES = tuple(f'std_msgs/msg/{name}' for name in (
    'Float64', 'Float32', 'Int8', 'Int16', 'Int32', 'Int64',
    'UInt8', 'UInt16', 'UInt32', 'UInt64'))
_ARRAY_TYPES = ('std_msgs/msg/Float64MultiArray', 'std_msgs/msg/Float32MultiArray')
#: Message types whose numbers :func:`read_signal` can extract.
USABLE_TYPES: tuple[str, ...] = (JOINT_STATE, *_SCALAR_TYPES, *_ARRAY_TYPES)

_NS_PER_S = 1_000_000_000
_MCAP_MAGIC = b'\x89MCAP0\r\n'


def _seconds(ns: int) -> float:
    """Convert integer nanoseconds to float seconds: the one conversion of this module."""
    return ns / _NS_PER_S


def iso_utc(t: float) -> str:
    """Format a time [s since the epoch] as ISO 8601 UTC to the millisecond, e.g. ...Z."""
    # Rounded first, so that it agrees with the same time printed as seconds to 3 decimals.
    iso = datetime.fromtimestamp(round(t, 3), tz=timezone.utc).isoformat(
        timespec='milliseconds')
    return iso.replace('+00:00', 'Z')


def _absolute(topic: str) -> str:
    """Return a topic name with exactly one leading slash, as rosbag2 stores it."""
    return '/' + topic.lstrip('/')


# ---------------------------------------------------------------- public records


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
    stamp_source : {'header', 'log'}
        Where ``t`` comes from.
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
class _TopicStats:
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
class _Scan:
    """What one pass over a bag found; ``messages`` holds only the wanted topics."""

    storage: str
    typestore: Typestore
    topics: dict[str, _TopicStats] = field(default_factory=dict)
    messages: list[RawMessage] = field(default_factory=list)
    complete: bool = True
    problems: list[str] = field(default_factory=list)

    def add(self, topic: str, msgtype: str, log_ns: int, data: bytes | None) -> None:
        """Count one message and keep it when data is given."""
        self.topics.setdefault(topic, _TopicStats(msgtype)).add(log_ns)
        if data is not None:
            self.messages.append(RawMessage(topic, msgtype, log_ns, bytes(data)))

    def deserialize(self, message: RawMessage) -> Any:
        """Decode one message with the bag's typestore."""
        try:
            return self.typestore.deserialize_cdr(message.data, message.msgtype)
        except (SerdeError, KeyError, TypesysError, ValueError, struct.error) as err:
            raise BagError(f'cannot decode a {message.msgtype} message of topic '
                           f'{message.topic}: {err}') from err


_Wanted = Callable[[str], bool]


def _scan(path: Path, wanted: _Wanted) -> _Scan:
    """Read every message's log time, keeping the data of topics for which wanted is True."""
    if not path.exists():
        raise BagError(f'bag {path} does not exist; give a rosbag2 folder or an .mcap file')
    if path.is_file():
        if path.suffix == '.mcap':
            return _scan_mcap_files([path], wanted)
        if path.suffix == '.db3':
            return _scan_rosbags(path, wanted, 'sqlite3')
        raise BagError(_not_a_bag(path))
    if (path / 'metadata.yaml').exists():
        return _scan_rosbag2_folder(path, wanted)
    mcaps = sorted(path.glob('*.mcap'))
    if mcaps:
        scan = _scan_mcap_files(mcaps, wanted)
        scan.problems.insert(0, f'{path} has no metadata.yaml (ros2 bag needs one; '
                                f'`ros2 bag reindex {path}` rebuilds it); read the MCAP '
                                'file directly')
        return scan
    db3s = sorted(path.glob('*.db3'))
    if len(db3s) == 1:
        scan = _scan_rosbags(db3s[0], wanted, 'sqlite3')
        scan.problems.insert(0, f'{path} has no metadata.yaml; read {db3s[0].name} directly')
        return scan
    raise BagError(_not_a_bag(path))


def _not_a_bag(path: Path) -> str:
    """Say what a bag is, for a path that is not one."""
    return (f'{path} is not a bag: give a rosbag2 folder (metadata.yaml with .mcap or '
            '.db3 storage), a single .mcap file or a .db3 file')


def _scan_rosbag2_folder(path: Path, wanted: _Wanted) -> _Scan:
    """Read a folder with metadata.yaml: MCAP files record by record, sqlite3 with rosbags."""
    meta = _read_metadata(path)
    files = [path / Path(str(name)).name for name in meta.get('relative_file_paths') or []]
    if meta['storage_identifier'] == 'mcap' and files and all(f.suffix == '.mcap' for f in files):
        # rosbags' DirectoryReader matches the QoS of metadata.yaml against the QoS in the
        # MCAP channels and yields nothing when they differ (it does for rosbag2's own
        # talker bag), and it refuses files without a summary; the mcap stream reader
        # has neither problem.
        if missing := [f.name for f in files if not f.exists()]:
            raise BagError(f'bag {path} lacks its storage file(s) {", ".join(missing)}')
        scan = _scan_mcap_files(files, wanted)
    else:
        scan = _scan_rosbags(path, wanted, str(meta['storage_identifier']))
    counted = sum(stats.count for stats in scan.topics.values())
    expected = meta.get('message_count')
    if scan.complete and isinstance(expected, int) and expected != counted:
        scan.problems.append(f'metadata.yaml says {expected} messages but {counted} were read')
    return scan


def _read_metadata(path: Path) -> dict[str, Any]:
    """Return rosbag2_bagfile_information of a bag's metadata.yaml; BagError if unreadable."""
    meta = path / 'metadata.yaml'
    try:
        info = YAML(typ='safe').load(meta.read_text())['rosbag2_bagfile_information']
        storage = str(info['storage_identifier'])
    except (OSError, YAMLError, KeyError, TypeError, UnicodeDecodeError) as err:
        reason = str(err).strip().splitlines()[0] if str(err).strip() else ''
        raise BagError(f'the metadata of bag {path} is unreadable or corrupt ({meta}: '
                       f'{type(err).__name__} {reason}); restore it, or delete it to read '
                       'the MCAP file alone') from err
    if storage not in ('mcap', 'sqlite3'):
        raise BagError(f'bag {path} uses storage {storage!r}; sysid reads mcap and sqlite3')
    return dict(info)


def _scan_rosbags(path: Path, wanted: _Wanted, storage: str) -> _Scan:
    """Read a rosbag2 folder or .db3 file with rosbags' AnyReader."""
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            scan = _Scan(storage, reader.typestore)
            for conn, log_ns, data in reader.messages():
                scan.add(conn.topic, conn.msgtype, log_ns, data if wanted(conn.topic) else None)
            for conn in reader.connections:
                scan.topics.setdefault(conn.topic, _TopicStats(conn.msgtype))
            return scan
    except (ReaderError, AnyReaderError, OSError, SerdeError, TypesysError) as err:
        raise BagError(f'cannot read bag {path}: {err}') from err


class _Truncated(Exception):
    """The file ended inside a record."""


class _ExactFile:
    """
    File wrapper whose read(n) returns exactly n bytes or raises _Truncated.

    The mcap StreamReader accepts short reads, so a chunk cut off by a kill would be
    parsed from partial data; this keeps recovery to complete records only.
    """

    def __init__(self, file: BinaryIO) -> None:
        self._file = file

    def read(self, size: int = -1) -> bytes:
        data = self._file.read(size)
        if size > 0 and len(data) != size:
            raise _Truncated
        return data


def _scan_mcap_files(paths: Sequence[Path], wanted: _Wanted) -> _Scan:
    """Read MCAP files record by record, keeping everything up to the first bad record."""
    scan = _Scan('mcap', get_typestore(Stores.ROS2_JAZZY))
    for path in paths:
        _scan_mcap_file(path, wanted, scan)
    return scan


def _scan_mcap_file(path: Path, wanted: _Wanted, scan: _Scan) -> None:
    """Add the messages of one MCAP file to scan; mark it incomplete if it has no footer."""
    with path.open('rb') as file:
        head = file.read(len(_MCAP_MAGIC))
        if not head:
            raise BagError(f'{path} is empty: the recorder stopped before it wrote anything')
        if head != _MCAP_MAGIC:
            raise BagError(f'{path} is not an MCAP file (it does not start with the MCAP '
                           'magic bytes)')
        file.seek(0)
        schemas: dict[int, Schema] = {}
        channels: dict[int, tuple[str, str]] = {}
        before = sum(stats.count for stats in scan.topics.values())
        last_ns: int | None = None
        error: str | None = None
        try:
            for record in StreamReader(_ExactFile(file), validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                    _register_schema(scan.typestore, record)
                elif isinstance(record, Channel):
                    msgtype = schemas[record.schema_id].name if record.schema_id in schemas else ''
                    channels[record.id] = (record.topic, msgtype)
                    scan.topics.setdefault(record.topic, _TopicStats(msgtype))
                elif isinstance(record, Message) and record.channel_id in channels:
                    topic, msgtype = channels[record.channel_id]
                    scan.add(topic, msgtype, record.log_time,
                             record.data if wanted(topic) else None)
                    last_ns = record.log_time if last_ns is None else max(last_ns, record.log_time)
                elif isinstance(record, Footer):
                    return
        except _Truncated:
            error = 'the file ends inside a record'
        except (McapError, ValueError, struct.error, KeyError) as err:
            # ValueError covers the mcap package's CRC errors and bad UTF-8 strings.
            error = f'a record is corrupt ({err})'
    _mark_incomplete(scan, path, error, sum(s.count for s in scan.topics.values()) - before,
                     last_ns)


def _mark_incomplete(scan: _Scan, path: Path, error: str | None, recovered: int,
                     last_ns: int | None) -> None:
    """Record that an MCAP file was not closed cleanly, or fail if nothing was recoverable."""
    if not scan.topics:
        raise BagError(f'{path} was not closed cleanly and holds no complete chunk '
                       f'({error or "no footer"}): nothing can be recovered')
    scan.complete = False
    upto = (f'up to t={_seconds(last_ns):.3f} s ({iso_utc(_seconds(last_ns))})'
            if last_ns is not None else 'before the first message')
    scan.problems.append(f'the bag was not closed cleanly: recovered {recovered} messages '
                         f'{upto}; later data is lost')


def _register_schema(typestore: Typestore, schema: Schema) -> None:
    """Register a ros2msg/ros2idl schema stored in an MCAP file; keep Jazzy's on conflict."""
    text = schema.data.decode()
    try:
        if schema.encoding == 'ros2msg':
            typestore.register(get_types_from_msg(text, schema.name))
        elif schema.encoding == 'ros2idl':
            sep = '=' * 80 + '\n'
            for part in text.split(sep)[1:] if text.startswith(sep) else [text]:
                typestore.register(get_types_from_idl(part.split('\n', 1)[1]
                                                      if part.startswith('IDL: ') else part))
    except (TypesysError, ValueError):
        # A definition that differs from Jazzy's (or does not parse) keeps Jazzy's type.
        pass


# ---------------------------------------------------------------- bag_info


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
    return _info_from_scan(path, _scan(path, lambda _topic: False))


def _info_from_scan(path: Path, scan: _Scan) -> BagInfo:
    """Build the public BagInfo from one scan."""
    topics = tuple(_topic_info(name, stats) for name, stats in sorted(scan.topics.items()))
    counted = [stats for stats in scan.topics.values() if stats.count]
    start = _seconds(min(s.first_ns for s in counted)) if counted else None
    end = _seconds(max(s.last_ns for s in counted)) if counted else None
    return BagInfo(
        path=path, storage=scan.storage, topics=topics, start=start, end=end,
        duration=None if start is None or end is None else end - start,
        message_count=sum(s.count for s in counted), complete=scan.complete,
        problems=tuple(scan.problems))


def _topic_info(name: str, stats: _TopicStats) -> TopicInfo:
    """Build the public TopicInfo from scan statistics."""
    if not stats.count:
        return TopicInfo(name, stats.msgtype, 0, None, None, None, None)
    start, end = _seconds(stats.first_ns), _seconds(stats.last_ns)
    duration = end - start
    rate = (stats.count - 1) / duration if stats.count > 1 and duration > 0 else None
    return TopicInfo(name, stats.msgtype, stats.count, start, end, duration, rate)


# ---------------------------------------------------------------- read_signal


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


def read_signal(path: str | Path, topic: str, names: Sequence[str] | None = None) -> Signal:
    """
    Read the numbers of one topic as time-major arrays.

    Parameters
    ----------
    path : str or pathlib.Path
        A rosbag2 folder, a single ``.mcap`` file or a ``.db3`` file.
    topic : str
        Topic name, with or without the leading ``/``.
    names : sequence of str, optional
        Columns to return (JointState names, ``data`` or ``data0``...); default all columns
        of the first message.

    Returns
    -------
    Signal
        ``t`` (N,) [s] and ``values`` (N, k); NaN values are kept for the caller to decide.

    Raises
    ------
    BagError
        The bag cannot be read, the topic is missing, has no usable numbers or no messages,
        or a name is not in the messages.

    """
    path = Path(path)
    wanted_topic = _absolute(topic)
    scan = _scan(path, lambda name: _absolute(name) == wanted_topic)
    recorded = next((name for name in scan.topics if _absolute(name) == wanted_topic), None)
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


def _topic_list(scan: _Scan) -> str:
    """List topics with their types, for error messages."""
    return ', '.join(f'{name} ({stats.msgtype})' for name, stats in sorted(scan.topics.items()))


def _missing_topic_message(path: Path, topic: str, scan: _Scan) -> str:
    """Explain a missing topic; say so differently when no topic has usable numbers."""
    topics = _topic_list(scan) or 'none'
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
        return _Sample(tuple(msg.name), position, stamp.sec * _NS_PER_S + stamp.nanosec, log_ns)
    if msgtype in _SCALAR_TYPES:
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
    t = np.array([_seconds(int(x)) for x in ns], dtype=np.float64)  # type: ignore[arg-type]
    if (backwards := int(np.count_nonzero(np.diff(t) < 0))):
        problems.append(f'topic {topic}: time goes backwards {backwards} time(s)')
    return t, source


# ---------------------------------------------------------------- raw messages (replay)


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
    chosen = None if topics is None else {_absolute(t) for t in topics}
    scan = _scan(path, lambda name: chosen is None or _absolute(name) in chosen)
    missing = sorted((chosen or set()) - {_absolute(name) for name in scan.topics})
    if missing:
        raise BagError(f'bag {path} has no topic {", ".join(missing)}; its topics: '
                       f'{_topic_list(scan)}')
    messages = sorted(scan.messages, key=lambda m: m.log_time_ns)
    return messages, _info_from_scan(path, scan)


# ---------------------------------------------------------------- writing


class BagWriter:
    """
    Write serialized messages to a new rosbag2 bag with rosbags' Writer (MCAP or sqlite3).

    Message definitions come from a rosbags typestore (default ROS 2 Jazzy), so
    ``ros2 bag info/play``, Foxglove and PlotJuggler can open the bag.  ``flush()`` makes
    everything written so far survive a SIGKILL: rosbags' MCAP writer keeps the open chunk
    in memory until it reaches 1 MiB, so flush closes that chunk and flushes the file; a
    bag killed later is recovered up to its last flush by :func:`bag_info`.

    Parameters
    ----------
    path : str or pathlib.Path
        Bag folder to create; it must not exist.
    storage : {'mcap', 'sqlite3'}
        Storage plugin.
    typestore : rosbags Typestore, optional
        Where message definitions come from; default ``Stores.ROS2_JAZZY``.

    Raises
    ------
    BagError
        The folder exists or cannot be created, or storage is unknown.

    """

    def __init__(self, path: str | Path, storage: str = 'mcap',
                 typestore: Typestore | None = None) -> None:
        self.path = Path(path)
        plugins = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
        if storage not in plugins:
            raise BagError(f'storage {storage!r} is unknown; use mcap or sqlite3')
        if self.path.exists():
            raise BagError(f'{self.path} exists already; choose another output folder '
                           '(bags are never overwritten)')
        self.typestore = typestore or get_typestore(Stores.ROS2_JAZZY)
        self._writer = Writer(self.path, version=Writer.VERSION_LATEST,
                              storage_plugin=plugins[storage])
        self._connections: dict[str, Any] = {}
        self.message_count = 0
        try:
            self._writer.open()
        except (WriterError, OSError) as err:
            raise BagError(f'cannot create bag {self.path}: {err}') from err

    def add_topic(self, topic: str, msgtype: str) -> None:
        """
        Declare a topic before writing to it.

        Parameters
        ----------
        topic : str
            Topic name (stored absolute, with a leading ``/``).
        msgtype : str
            Message type such as ``sensor_msgs/msg/JointState``; must be in the typestore.

        Raises
        ------
        BagError
            The type is not in the typestore.

        """
        if msgtype not in self.typestore.fielddefs:
            raise BagError(f'message type {msgtype} of topic {topic} is not known to rosbags '
                           '(ROS 2 Jazzy store), so its definition cannot be stored')
        self._connections[_absolute(topic)] = self._writer.add_connection(
            _absolute(topic), msgtype, typestore=self.typestore)

    def write(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """
        Write one CDR-serialized message.

        Parameters
        ----------
        topic : str
            A topic declared with :meth:`add_topic`.
        log_time_ns : int
            Log (receive) time [ns since the epoch].
        data : bytes
            The CDR bytes, written as they are.

        """
        self._writer.write(self._connections[_absolute(topic)], log_time_ns, data)
        self.message_count += 1

    def flush(self) -> None:
        """Close the pending MCAP chunk (if it holds messages) and flush the file to the OS."""
        storage = self._writer.storage
        if isinstance(storage, McapWriter):
            # rosbags only closes a chunk at 1 MiB or on close(); its close_chunk() writes
            # the chunk and its message indexes, so the file is complete up to here.
            if storage.chunk.msgs:
                storage.close_chunk()
            storage.bio.flush()

    def close(self) -> None:
        """Write the MCAP summary/footer and metadata.yaml; the bag is then complete."""
        if self._writer.storage is not None:
            self._writer.close()


def write_joint_state_bag(path: str | Path,
                          signals: Mapping[str, tuple[Any, Sequence[str], Any]],
                          storage: str = 'mcap') -> Path:
    """
    Write arrays as JointState messages to a new rosbag2 bag (for tests and tools).

    Parameters
    ----------
    path : str or pathlib.Path
        Bag folder to create; it must not exist.
    signals : mapping of str to (t, names, values)
        Per topic: ``t`` (N,) sample times [s, >= 0], ``names`` k signal names and
        ``values`` (N, k). Each sample becomes one message with ``header.stamp = t`` and
        log time ``t`` (rounded to whole ns); messages of all topics are written in time order.
    storage : {'mcap', 'sqlite3'}
        Storage plugin.

    Returns
    -------
    pathlib.Path
        The bag folder.

    Raises
    ------
    ConfigError
        Shapes do not match or a time is negative or not finite.
    BagError
        The folder exists.

    """
    rows = []
    for topic, (t, names, values) in signals.items():
        t_arr, v_arr = _checked_arrays(topic, t, names, values)
        rows += [(round(ti * _NS_PER_S), topic, tuple(names), v_arr[i])
                 for i, ti in enumerate(t_arr.tolist())]
    rows.sort(key=lambda row: row[0])
    writer = BagWriter(path, storage)
    joint_state = writer.typestore.types[JOINT_STATE]
    header = writer.typestore.types['std_msgs/msg/Header']
    stamp = writer.typestore.types['builtin_interfaces/msg/Time']
    for topic in signals:
        writer.add_topic(topic, JOINT_STATE)
    empty = np.zeros(0)
    for ns, topic, names, row in rows:
        sec, nanosec = divmod(ns, _NS_PER_S)
        msg = joint_state(header=header(stamp=stamp(sec=sec, nanosec=nanosec), frame_id=''),
                          name=list(names), position=np.asarray(row, dtype=np.float64),
                          velocity=empty, effort=empty)
        writer.write(topic, ns, bytes(writer.typestore.serialize_cdr(msg, JOINT_STATE)))
    writer.close()
    return Path(path)


def _checked_arrays(topic: str, t: Any, names: Sequence[str],
                    values: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return t as (N,) and values as (N, k) floats, or raise ConfigError naming the topic."""
    t_arr = np.asarray(t, dtype=np.float64)
    v_arr = np.asarray(values, dtype=np.float64)
    if v_arr.ndim == 1:
        v_arr = v_arr[:, None]
    if t_arr.ndim != 1 or v_arr.shape != (t_arr.size, len(names)):
        raise ConfigError(f'signal {topic}: t must have shape (N,) and values (N, k) with '
                          f'k = len(names) = {len(names)}; got {t_arr.shape} and {v_arr.shape}')
    if not all(math.isfinite(x) and x >= 0 for x in t_arr.tolist()):
        raise ConfigError(f'signal {topic}: times t must be finite and >= 0 s')
    return t_arr, v_arr
