"""Damaged bags for the bag fault tests (issue 25): many chunks, bit flips, cuts."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from sysid.bag.writing import BagWriter

JOINT_STATE = 'sensor_msgs/msg/JointState'
#: Chunk record offsets: opcode (1), length (8), start/end time and size (24), then the CRC.
CHUNK_CRC_AT = 1 + 8 + 24


def chunked_bag(path: Path, samples: int = 3000, chunks: int = 13) -> Path:
    """
    Bag of /plant/input (u = sin) and /plant/measurement (y = cos) stamped 1 s + k 0.1 s,
    flushed into ``chunks`` chunks of equal size (the record node's flush makes them).
    """
    writer = BagWriter(path)
    store = writer.typestore
    joint, header = store.types[JOINT_STATE], store.types['std_msgs/msg/Header']
    stamp = store.types['builtin_interfaces/msg/Time']
    for topic in ('/plant/input', '/plant/measurement'):
        writer.add_topic(topic, JOINT_STATE)
    per_chunk = -(-2 * samples // chunks)
    for k in range(samples):
        ns = 10**9 + k * 10**8
        for topic, name, value in (('/plant/input', 'u', np.sin(k / 10)),
                                   ('/plant/measurement', 'y', np.cos(k / 10))):
            msg = joint(header=header(stamp=stamp(sec=ns // 10**9, nanosec=ns % 10**9),
                                      frame_id=''), name=[name], position=np.array([value]),
                        velocity=np.zeros(0), effort=np.zeros(0))
            writer.write(topic, ns, bytes(store.serialize_cdr(msg, JOINT_STATE)))
            if writer.message_count % per_chunk == 0:
                writer.flush()
    writer.close()
    return path


def chunk_offsets(mcap: Path) -> list[tuple[int, int]]:
    """(start, length) of every chunk record, from the file's chunk indexes."""
    from mcap.reader import make_reader
    with mcap.open('rb') as file:
        summary = make_reader(file).get_summary()
    assert summary is not None
    return sorted((c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes)


def flip_bit(path: Path, offset: int, bit: int = 4) -> None:
    """Flip one bit of a file in place."""
    data = bytearray(path.read_bytes())
    data[offset] ^= 1 << bit
    path.write_bytes(bytes(data))


def flip_in_chunk(mcap: Path, chunk: int) -> None:
    """Flip a bit in the middle of the message data of chunk number ``chunk`` (1-based)."""
    start, length = chunk_offsets(mcap)[chunk - 1]
    flip_bit(mcap, start + length // 2)
