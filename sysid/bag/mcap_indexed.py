"""
Indexed reading of cleanly closed MCAP files: the summary, chunk and message indexes.

A file with a footer and a summary says where every chunk is and, per chunk, where each
channel's messages are (message index records of log time and offset). So counts and
first/last log times of every topic come from the indexes alone (numpy over their bytes),
and a topic's messages are cut out of each chunk at their offsets without parsing the other
channels' records. Each chunk's CRC is checked; one that fails is skipped and counted,
and the chunks after it are read. A file without summary, with a compression this reader
does not know, or with a summary that fails its CRC, is left to the record-by-record
stream reader of :mod:`sysid.bag.storage_mcap`, which recovers what it can and says what is wrong.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
import struct
from typing import BinaryIO, Callable, Iterable
import zlib

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Chunk, ChunkIndex, Schema
from mcap.stream_reader import CRCValidationError, get_chunk_data_stream
import numpy as np
from numpy.typing import NDArray

from sysid.bag.datatypes import RawMessage, Scan, TopicStats, Wanted
from sysid.bag.progress import ReadProgress
from sysid.timebase import to_seconds

__all__ = ['chunk_crc_error', 'scan_indexed', 'summary_crc_error']

_INDEX_ENTRY = np.dtype([('log_time', '<u8'), ('offset', '<u8')])
_MESSAGE_HEADER = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel, sequence, two times
_OP_MESSAGE_INDEX = 0x07
_OP_CHUNK = 0x06
_MAGIC_SIZE = 8
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc


def _message_indexes(block: bytes) -> dict[int, NDArray[np.void]]:
    """Parse the message index records after a chunk: channel id -> (log_time, offset)."""
    out: dict[int, NDArray[np.void]] = {}
    pos = 0
    while pos + 9 <= len(block):
        opcode = block[pos]
        (length,) = struct.unpack_from('<Q', block, pos + 1)
        body = pos + 9
        if opcode == _OP_MESSAGE_INDEX:
            channel, size = struct.unpack_from('<HI', block, body)
            out[channel] = np.frombuffer(block, _INDEX_ENTRY, size // 16, body + 6)
        pos = body + length
    return out


def chunk_crc_error(chunk: Chunk) -> str | None:
    """Return why a chunk's records cannot be trusted (CRC mismatch, unknown compression)."""
    try:
        get_chunk_data_stream(chunk, validate_crc=True)
    except CRCValidationError as err:
        return str(err)
    except (McapError, ValueError, RuntimeError, MemoryError) as err:  # zstd/lz4 errors
        return f'it does not decompress ({type(err).__name__}: {err})'
    return None


def summary_crc_error(file: BinaryIO) -> str | None:
    """
    Return why an MCAP file's summary fails its CRC; None if it matches or has none.

    The summary CRC covers the summary section and the footer's fields before the CRC.
    """
    size = file.seek(0, 2)
    footer = size - _MAGIC_SIZE - _FOOTER_SIZE
    if footer < 0:
        return None
    file.seek(footer)
    record = file.read(_FOOTER_SIZE)
    start, _, crc = struct.unpack_from('<QQI', record, 9)
    if record[0] != 0x02 or crc == 0 or start == 0:
        return None
    if start > footer:  # the CRC cannot say so: the footer itself is damaged
        return f'the footer is corrupt: its summary start {start} lies beyond the file'
    file.seek(start)
    actual = zlib.crc32(file.read(footer + _FOOTER_SIZE - 4 - start))
    if actual == crc:
        return None
    return f'the summary fails its CRC (expected {crc}, calculated {actual})'


def _chunk_records(file: BinaryIO, index: ChunkIndex) -> tuple[bytes, str | None]:
    """Return the uncompressed records of one chunk, or b'' and why it cannot be used."""
    file.seek(index.chunk_start_offset)
    raw = file.read(index.chunk_length)
    if len(raw) != index.chunk_length or raw[0] != _OP_CHUNK:
        return b'', 'no chunk record where its index says'
    chunk = Chunk.read(ReadDataStream(BytesIO(raw[9:])))
    if problem := chunk_crc_error(chunk):
        return b'', problem
    stream, size = get_chunk_data_stream(chunk, validate_crc=False)
    return stream.read(size), None


@dataclass
class _Tally:
    """Log times of the intact chunks per channel, and what the damaged ones held."""

    times: dict[int, list[NDArray[np.uint64]]]
    listed: Counter[int] = field(default_factory=Counter)
    messages: list[RawMessage] = field(default_factory=list)
    damaged: list[str] = field(default_factory=list)


def scan_indexed(path: Path, wanted: Wanted, scan: Scan,
                 register: Callable[[Scan, Iterable[Schema]], None]) -> bool:
    """
    Add one MCAP file to ``scan`` from its indexes; False if it cannot.

    Every chunk is read and its CRC checked; a chunk that fails is skipped and said in
    ``scan.damaged`` with the count and times of its messages (from its message index), and
    the chunks after it are read. A summary that fails its CRC is not used: False, with
    that said in ``scan.damaged`` (the stream reader then reads the file's own records).

    Parameters
    ----------
    path : pathlib.Path
        The ``.mcap`` file.
    wanted : callable
        ``wanted(topic)``: keep the data of this topic's messages.
    scan : Scan
        Collects topics, counts, times and the wanted messages (file order).
    register : callable
        ``register(scan, schemas)`` puts the file's schemas in the scan's typestore.

    Returns
    -------
    bool
        True when the file was read from its indexes.

    """
    try:
        with path.open('rb') as file:
            summary = make_reader(file).get_summary()
            if summary is None or not summary.chunk_indexes or summary.statistics is None:
                return False
            if problem := summary_crc_error(file):
                scan.damage(f'{path.name}: {problem}; its records are read one by one instead')
                return False
            if any(c.compression not in ('', 'zstd', 'lz4') for c in summary.chunk_indexes):
                return False
            channels = {cid: (ch.topic, summary.schemas[ch.schema_id].name
                              if ch.schema_id in summary.schemas else '')
                        for cid, ch in summary.channels.items()}
            tally = _read_chunks(file, path, summary.chunk_indexes, channels, wanted)
    except (McapError, OSError, ValueError, struct.error, KeyError, IndexError, EOFError):
        return False
    expected = summary.statistics.channel_message_counts
    if any(expected.get(cid, 0) != tally.listed[cid] for cid in channels):
        return False  # indexes disagree with the statistics: let the stream reader count
    register(scan, summary.schemas.values())
    _add_counts(scan, channels, tally)
    for problem in tally.damaged:
        scan.damage(problem)
    return True


def _read_chunks(file: BinaryIO, path: Path, indexes: list[ChunkIndex],
                 channels: dict[int, tuple[str, str]], wanted: Wanted) -> _Tally:
    """Read every chunk (CRC checked), cutting out the wanted channels' messages."""
    keep = {cid for cid, (topic, _) in channels.items() if wanted(topic)}
    tally = _Tally({cid: [] for cid in channels})
    progress = ReadProgress(path)
    ordered = sorted(indexes, key=lambda c: c.chunk_start_offset)
    for number, index in enumerate(ordered, 1):
        file.seek(index.chunk_start_offset + index.chunk_length)
        per_channel = _message_indexes(file.read(index.message_index_length))
        count = sum(entries.size for entries in per_channel.values())
        for cid, entries in per_channel.items():
            tally.listed[cid] += entries.size
        data, problem = _chunk_records(file, index)
        if problem:
            tally.damaged.append(_skipped(path, number, len(ordered), problem, count, index))
            continue
        for cid, entries in per_channel.items():
            if cid in tally.times:
                tally.times[cid].append(entries['log_time'])
        wanted_here = [cid for cid in per_channel if cid in keep and per_channel[cid].size]
        if wanted_here:
            tally.messages += _cut_messages(data, per_channel, wanted_here, channels)
        progress.add(count)
    progress.done()
    return tally


def _skipped(path: Path, number: int, total: int, problem: str, count: int,
             index: ChunkIndex) -> str:
    """Say which chunk was skipped, why, and what it held."""
    held = f'its {count} messages' if count else 'its messages'
    return (f'{path.name}: chunk {number} of {total} is damaged ({problem}); {held}, logged '
            f'{to_seconds(index.message_start_time):.3f} .. '
            f'{to_seconds(index.message_end_time):.3f} s, are skipped')


def _add_counts(scan: Scan, channels: dict[int, tuple[str, str]], tally: _Tally) -> None:
    """Add the intact chunks' counts and first/last times per topic, and their messages."""
    for cid, (topic, msgtype) in channels.items():
        stats = scan.topics.setdefault(topic, TopicStats(msgtype))
        if not tally.times[cid]:
            continue
        t = np.concatenate(tally.times[cid])
        if t.size:
            first, last = int(t.min()), int(t.max())
            stats.first_ns = first if stats.count == 0 else min(stats.first_ns, first)
            stats.last_ns = last if stats.count == 0 else max(stats.last_ns, last)
            stats.count += int(t.size)
    scan.messages += tally.messages


def _cut_messages(data: bytes, per_channel: dict[int, NDArray[np.void]], wanted: list[int],
                  channels: dict[int, tuple[str, str]]) -> list[RawMessage]:
    """Cut the wanted channels' messages out of one chunk at their offsets, in file order."""
    offsets = np.concatenate([per_channel[cid]['offset'] for cid in wanted]).astype(np.int64)
    owners = np.concatenate([np.full(per_channel[cid].size, cid) for cid in wanted])
    order = np.argsort(offsets, kind='stable')
    offsets, owners = offsets[order], owners[order]
    # The record headers of all of them at once: opcode, length, channel id, log time.
    raw = np.frombuffer(data, np.uint8)
    if offsets.size and int(offsets.max()) + _MESSAGE_HEADER > raw.size:
        raise ValueError('message index points past the chunk')

    def field(at: int, size: int, dtype: str) -> NDArray[np.generic]:
        picked = raw[offsets[:, None] + np.arange(at, at + size)]
        return np.ascontiguousarray(picked).view(dtype)[:, 0]

    length, channel = field(1, 8, '<u8').astype(np.int64), field(9, 2, '<u2')
    if np.any(raw[offsets] != 0x05) or np.any(channel != owners):
        raise ValueError('message index points at another record')
    log_times = field(15, 8, '<u8').tolist()
    starts, stops = (offsets + _MESSAGE_HEADER).tolist(), (offsets + 9 + length).tolist()
    names = [channels[cid] for cid in owners.tolist()]
    return [RawMessage(topic, msgtype, t, data[a:b])
            for (topic, msgtype), t, a, b in zip(names, log_times, starts, stops)]
