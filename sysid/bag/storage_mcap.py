"""
Storage reader for MCAP files, record by record with the ``mcap`` package's StreamReader.

The stream reader needs no summary, so a file without summary/footer (a killed recorder)
is recovered up to its last complete chunk. Messages are decoded with a rosbags typestore
holding the schemas stored in the file (fallback: ROS 2 Jazzy's types).
"""
from __future__ import annotations

from pathlib import Path
import struct
from typing import BinaryIO, Iterable, Sequence, TYPE_CHECKING

from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Schema
from mcap.stream_reader import breakup_chunk, StreamReader
from rosbags.typesys import get_types_from_idl, get_types_from_msg, get_typestore, Stores
from rosbags.typesys.base import TypesysError

from sysid.bag.datatypes import Scan, TopicStats, Wanted
from sysid.bag.mcap_indexed import chunk_crc_error, scan_indexed
from sysid.bag.progress import ReadProgress
from sysid.errors import BagError
from sysid.timebase import iso_utc, to_seconds
from sysid.userfiles import regular_file

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ['register_schemas', 'scan_mcap_files']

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
        regular_file(path, 'bag file', BagError)  # a FIFO or /dev/zero is not read
        # A cleanly closed file is read from its indexes (sysid.bag.mcap_indexed): only
        # the wanted channels' messages are cut out; anything else is streamed.
        if not scan_indexed(path, wanted, scan, register_schemas):
            _scan_mcap_file(path, wanted, scan)
    return scan


def register_schemas(scan: Scan, schemas: Iterable[Schema]) -> None:
    """Register the schemas of a file in the scan's typestore; note the ones that fail."""
    for schema in schemas:
        if problem := _register_schema(scan.typestore, schema):
            scan.problems.append(problem)


class _RecordScan:
    """The state of reading one MCAP file record by record: schemas, channels, chunks."""

    def __init__(self, path: Path, wanted: Wanted, scan: Scan) -> None:
        self.path, self.wanted, self.scan = path, wanted, scan
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, tuple[str, str]] = {}
        self.last_ns: int | None = None
        self.chunks = 0
        self.in_summary = False  # after DataEnd: the summary's copies of schemas and channels
        self.progress = ReadProgress(path)

    def take(self, record: object) -> bool:
        """Account for one top-level record; True at the footer (the file is complete)."""
        if isinstance(record, DataEnd):
            self.in_summary = True
        if self.in_summary:
            return isinstance(record, Footer)
        if isinstance(record, Chunk):
            self.chunks += 1
            if problem := chunk_crc_error(record):
                start, end = to_seconds(record.message_start_time), \
                    to_seconds(record.message_end_time)
                self.scan.damage(f'{self.path.name}: chunk {self.chunks} is damaged ({problem}); '
                                 f'its messages, logged {start:.3f} .. {end:.3f} s, are skipped')
                return False
            for inner in breakup_chunk(record):
                self.take(inner)
        elif isinstance(record, Schema):
            self.schemas[record.id] = record
            if problem := _register_schema(self.scan.typestore, record):
                self.scan.problems.append(problem)
        elif isinstance(record, Channel):
            schema = self.schemas.get(record.schema_id)
            self.channels[record.id] = (record.topic, schema.name if schema else '')
            self.scan.topics.setdefault(record.topic, TopicStats(self.channels[record.id][1]))
        elif isinstance(record, Message) and record.channel_id in self.channels:
            topic, msgtype = self.channels[record.channel_id]
            self.scan.add(topic, msgtype, record.log_time,
                          record.data if self.wanted(topic) else None)
            self.last_ns = record.log_time if self.last_ns is None else \
                max(self.last_ns, record.log_time)
            self.progress.add()
        return isinstance(record, Footer)


def _scan_mcap_file(path: Path, wanted: Wanted, scan: Scan) -> None:
    """
    Add the messages of one MCAP file to scan; mark it incomplete if it has no footer.

    A chunk that fails its CRC is skipped (and said in ``scan.damaged``); the records after
    it are read. A record that does not parse ends the reading: what follows it is lost.
    """
    with path.open('rb') as file:
        head = file.read(len(_MCAP_MAGIC))
        if not head:
            raise BagError(f'{path} is empty: the recorder stopped before it wrote anything')
        if head != _MCAP_MAGIC:
            raise BagError(f'{path} is not an MCAP file (it does not start with the MCAP '
                           'magic bytes)')
        file.seek(0)
        before = sum(stats.count for stats in scan.topics.values())
        state = _RecordScan(path, wanted, scan)
        error: str | None = None
        try:
            reader = StreamReader(_ExactFile(file), emit_chunks=True)  # type: ignore[arg-type]
            for record in reader.records:
                if state.take(record):
                    state.progress.done()
                    return
        except _Truncated:
            error = 'the file ends inside a record'
        except (McapError, ValueError, struct.error, KeyError, MemoryError) as err:
            # ValueError covers bad UTF-8 strings; MemoryError a length field gone wild.
            error = f'a record is corrupt ({err})'
    _mark_incomplete(scan, path, error, sum(s.count for s in scan.topics.values()) - before,
                     state.last_ns)


def _mark_incomplete(scan: Scan, path: Path, error: str | None, recovered: int,
                     last_ns: int | None) -> None:
    """Record that an MCAP file was not closed cleanly, or fail if nothing was recoverable."""
    corrupt = error is not None and error.startswith('a record is corrupt')
    if not any(stats.count for stats in scan.topics.values()):
        what = 'is corrupt' if corrupt else 'was not closed cleanly'
        damage = f'; {"; ".join(scan.damaged)}' if scan.damaged else ''
        raise BagError(f'{path} {what} and holds no complete chunk '
                       f'({error or "no footer"}){damage}: nothing can be recovered')
    scan.complete = False
    upto = (f'up to t={to_seconds(last_ns):.3f} s ({iso_utc(to_seconds(last_ns))})'
            if last_ns is not None else 'before the first message')
    what = f'the bag is corrupt ({error})' if corrupt else 'the bag was not closed cleanly'
    scan.problems.append(f'{what}: recovered {recovered} messages {upto}; later data is lost')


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
