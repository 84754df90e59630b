"""
Storage reader for MCAP files, record by record with the ``mcap`` package's StreamReader.

The stream reader needs no summary, so a file without summary/footer (a killed recorder)
is recovered up to its last complete chunk. Messages are decoded with a rosbags typestore
holding the schemas stored in the file (fallback: ROS 2 Jazzy's types).
"""
from __future__ import annotations

from pathlib import Path
import struct
from typing import BinaryIO, Sequence, TYPE_CHECKING

from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.typesys import get_types_from_idl, get_types_from_msg, get_typestore, Stores
from rosbags.typesys.base import TypesysError

from sysid.bag.records import Scan, TopicStats, Wanted
from sysid.errors import BagError
from sysid.timebase import iso_utc, to_seconds

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ['scan_mcap_files']

_MCAP_MAGIC = b'\x89MCAP0\r\n'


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


def scan_mcap_files(paths: Sequence[Path], wanted: Wanted) -> Scan:
    """Read MCAP files record by record, keeping everything up to the first bad record."""
    scan = Scan('mcap', get_typestore(Stores.ROS2_JAZZY))
    for path in paths:
        _scan_mcap_file(path, wanted, scan)
    return scan


def _scan_mcap_file(path: Path, wanted: Wanted, scan: Scan) -> None:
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
            reader = StreamReader(_ExactFile(file), validate_crcs=True)  # type: ignore[arg-type]
            for record in reader.records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                    if problem := _register_schema(scan.typestore, record):
                        scan.problems.append(problem)
                elif isinstance(record, Channel):
                    msgtype = schemas[record.schema_id].name if record.schema_id in schemas else ''
                    channels[record.id] = (record.topic, msgtype)
                    scan.topics.setdefault(record.topic, TopicStats(msgtype))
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


def _mark_incomplete(scan: Scan, path: Path, error: str | None, recovered: int,
                     last_ns: int | None) -> None:
    """Record that an MCAP file was not closed cleanly, or fail if nothing was recoverable."""
    if not scan.topics:
        raise BagError(f'{path} was not closed cleanly and holds no complete chunk '
                       f'({error or "no footer"}): nothing can be recovered')
    scan.complete = False
    upto = (f'up to t={to_seconds(last_ns):.3f} s ({iso_utc(to_seconds(last_ns))})'
            if last_ns is not None else 'before the first message')
    scan.problems.append(f'the bag was not closed cleanly: recovered {recovered} messages '
                         f'{upto}; later data is lost')


def _register_schema(typestore: Typestore, schema: Schema) -> str | None:
    """
    Register a ros2msg/ros2idl schema stored in an MCAP file; keep Jazzy's on conflict.

    Returns the problem, when the schema could not be registered.
    """
    try:
        text = schema.data.decode()
        if schema.encoding == 'ros2msg':
            typestore.register(get_types_from_msg(text, schema.name))
        elif schema.encoding == 'ros2idl':
            sep = '=' * 80 + '\n'
            for part in text.split(sep)[1:] if text.startswith(sep) else [text]:
                typestore.register(get_types_from_idl(part.split('\n', 1)[1]
                                                      if part.startswith('IDL: ') else part))
    except (TypesysError, ValueError) as err:
        return (f'the definition of {schema.name} stored in the file differs from ROS 2 '
                f"Jazzy's or does not parse ({err}); its messages are decoded with Jazzy's")
    return None
