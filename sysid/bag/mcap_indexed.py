"""
Indexed reading of cleanly closed MCAP files: the summary, chunk and message indexes.

A file with a footer and a summary says where every chunk is and, per chunk, where each
channel's messages are (message index records of log time and offset). So counts and
first/last log times of every topic come from the indexes alone (numpy over their bytes),
and a topic's messages are cut out of each chunk at their offsets without parsing the other
channels' records. A file without summary, with chunk CRCs that do not match, or with a
compression this reader does not know, is left to the record-by-record stream reader of
:mod:`sysid.bag.storage_mcap`, which recovers what it can and says what is wrong.
"""
from __future__ import annotations

from io import BytesIO
from pathlib import Path
import struct
from typing import BinaryIO, Callable, Iterable
import zlib

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Chunk, ChunkIndex, Schema
from mcap.stream_reader import get_chunk_data_stream
import numpy as np
from numpy.typing import NDArray

from sysid.bag.progress import ReadProgress
from sysid.bag.records import RawMessage, Scan, TopicStats, Wanted

__all__ = ['scan_indexed']

_INDEX_ENTRY = np.dtype([('log_time', '<u8'), ('offset', '<u8')])
_MESSAGE_HEADER = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel, sequence, two times
_OP_MESSAGE_INDEX = 0x07
_OP_CHUNK = 0x06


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


def _chunk_records(file: BinaryIO, index: ChunkIndex) -> bytes | None:
    """Return the uncompressed records of one chunk; None if its CRC does not match."""
    file.seek(index.chunk_start_offset)
    raw = file.read(index.chunk_length)
    if len(raw) != index.chunk_length or raw[0] != _OP_CHUNK:
        return None
    chunk = Chunk.read(ReadDataStream(BytesIO(raw[9:])))
    stream, size = get_chunk_data_stream(chunk, validate_crc=False)
    data = stream.read(size)
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        return None
    return data


def scan_indexed(path: Path, wanted: Wanted, scan: Scan,
                 register: Callable[[Scan, Iterable[Schema]], None]) -> bool:
    """
    Add one MCAP file to ``scan`` from its indexes; False (scan untouched) if it cannot.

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
            if any(c.compression not in ('', 'zstd', 'lz4') for c in summary.chunk_indexes):
                return False
            channels = {cid: (ch.topic, summary.schemas[ch.schema_id].name
                              if ch.schema_id in summary.schemas else '')
                        for cid, ch in summary.channels.items()}
            keep = {cid for cid, (topic, _) in channels.items() if wanted(topic)}
            times: dict[int, list[NDArray[np.uint64]]] = {cid: [] for cid in channels}
            messages: list[RawMessage] = []
            progress = ReadProgress(path)
            for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                file.seek(index.chunk_start_offset + index.chunk_length)
                block = file.read(index.message_index_length)
                per_channel = _message_indexes(block)
                for cid, entries in per_channel.items():
                    if cid in times:
                        times[cid].append(entries['log_time'])
                wanted_here = [cid for cid in per_channel if cid in keep and
                               per_channel[cid].size]
                if not wanted_here:
                    continue
                data = _chunk_records(file, index)
                if data is None:
                    return False
                messages += _cut_messages(data, per_channel, wanted_here, channels)
                progress.add(sum(per_channel[cid].size for cid in wanted_here))
            progress.done()
    except (McapError, OSError, ValueError, struct.error, KeyError, IndexError, EOFError):
        return False
    counted = {cid: np.concatenate(t) if t else np.zeros(0, np.uint64)
               for cid, t in times.items()}
    expected = summary.statistics.channel_message_counts
    if any(expected.get(cid, 0) != t.size for cid, t in counted.items()):
        return False  # indexes disagree with the statistics: let the stream reader count
    register(scan, summary.schemas.values())
    for cid, (topic, msgtype) in channels.items():
        stats = scan.topics.setdefault(topic, TopicStats(msgtype))
        t = counted[cid]
        if t.size:
            first, last = int(t.min()), int(t.max())
            stats.first_ns = first if stats.count == 0 else min(stats.first_ns, first)
            stats.last_ns = last if stats.count == 0 else max(stats.last_ns, last)
            stats.count += int(t.size)
    scan.messages += messages
    return True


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
