"""Write bags: :class:`BagWriter` (serialized messages) and :func:`write_joint_state_bag`."""
from __future__ import annotations

from binascii import crc32
import math
import os
from pathlib import Path
import struct
from typing import Any, Mapping, Sequence, TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import get_typestore, Stores

from sysid.bag.datatypes import absolute_topic, JOINT_STATE
from sysid.errors import BagError, ConfigError
from sysid.timebase import to_ns, to_stamp

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ['BagWriter', 'write_joint_state_bag', 'write_section_crcs']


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
        mcap = self._writer.storage
        if isinstance(mcap, McapWriter):
            mcap.close_chunk = self._closer_with_crc(mcap)  # type: ignore[method-assign]

    @staticmethod
    def _closer_with_crc(storage: McapWriter) -> Any:
        """
        Wrap rosbags' close_chunk so that each chunk record carries its CRC.

        rosbags writes 0 in the chunk's uncompressed_crc field (MCAP: "not computed"), so a
        bit flip inside a chunk passes unnoticed. The wrapper computes the CRC-32 of the
        uncompressed chunk, lets rosbags write the chunk, then writes the CRC into the
        field in place: the record starts at the chunk index's chunk_start_offset, its
        opcode (1 byte) and length (8) are followed by message_start_time,
        message_end_time and uncompressed_size (8 each), then the 4-byte CRC.
        """
        original = storage.close_chunk

        def close_chunk() -> None:
            crc = crc32(storage.chunk.bio.getvalue())
            original()
            index = storage.chunks[-1].getvalue()
            chunk_start = struct.unpack_from('<Q', index, 16)[0]
            end = storage.bio.tell()
            storage.bio.seek(chunk_start + 1 + 8 + 24)
            storage.bio.write(struct.pack('<I', crc))
            storage.bio.seek(end, os.SEEK_SET)

        return close_chunk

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
        self._connections[absolute_topic(topic)] = self._writer.add_connection(
            absolute_topic(topic), msgtype, typestore=self.typestore)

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
        self._writer.write(self._connections[absolute_topic(topic)], log_time_ns, data)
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
        """Write the MCAP summary/footer (with its CRCs) and metadata.yaml: the bag is complete."""
        storage = self._writer.storage
        if storage is not None:
            self._writer.close()
            if isinstance(storage, McapWriter):
                write_section_crcs(storage.path)

    def abandon(self) -> None:
        """
        Stop writing after a write error (a full disk) without trying to finish the file.

        The file keeps what was written up to its last complete chunk, which
        :func:`sysid.bag.reading.bag_info` recovers; the pending chunk is dropped and
        nothing more is written (no summary, no metadata.yaml).

        """
        storage = self._writer.storage
        bio = getattr(storage, 'bio', None)
        if bio is not None:
            try:
                bio.close()
            except OSError:
                pass  # the buffered tail cannot be written either; the file ends earlier
        self._writer.storage = None


_DATA_END_SIZE = 1 + 8 + 4  # opcode, length, data_section_crc
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc
_MAGIC_SIZE = 8
_CRC_BLOCK = 2**24


def write_section_crcs(path: Path) -> None:
    """
    Fill in the data-section and summary CRCs of a closed MCAP file, which rosbags leaves 0.

    MCAP defines the data-section CRC (in DataEnd) over every byte from the start of the
    file to the DataEnd record, and the summary CRC (in the Footer) over the summary section
    and the footer's fields before the CRC. rosbags writes DataEnd right before the summary.
    """
    with path.open('r+b') as file:
        size = file.seek(0, os.SEEK_END)
        footer = size - _MAGIC_SIZE - _FOOTER_SIZE
        file.seek(footer)
        record = file.read(_FOOTER_SIZE)
        summary_start = struct.unpack_from('<Q', record, 9)[0]
        data_end = summary_start - _DATA_END_SIZE
        file.seek(data_end)
        if record[0] != 0x02 or summary_start == 0 or file.read(1) != b'\x0f':
            raise BagError(f'{path}: the MCAP file written by rosbags has an unexpected layout '
                           '(no DataEnd record before the summary); its CRCs cannot be written')
        data_crc = _crc_of_range(file, 0, data_end)
        summary_crc = _crc_of_range(file, summary_start, footer + _FOOTER_SIZE - 4)
        file.seek(data_end + 9)
        file.write(struct.pack('<I', data_crc))
        file.seek(footer + _FOOTER_SIZE - 4)
        file.write(struct.pack('<I', summary_crc))


def _crc_of_range(file: Any, start: int, end: int) -> int:
    """CRC-32 of the bytes [start, end) of an open file, read in blocks."""
    crc = 0
    file.seek(start)
    while start < end:
        block = file.read(min(_CRC_BLOCK, end - start))
        if not block:
            break
        crc, start = crc32(block, crc), start + len(block)
    return crc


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
        rows += [(to_ns(ti), topic, tuple(names), v_arr[i])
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
        sec, nanosec = to_stamp(ns)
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
