"""
CDR bytes of the message types sysid reads, decoded (and JointState encoded) directly.

rosbags' ``deserialize_cdr`` builds a Python message object per message; for the usable
types (JointState, std_msgs scalars, Float32/Float64MultiArray, ROS 2 Jazzy definitions)
the numbers sit at offsets that follow from the CDR rules (little-endian payload after a
4-byte encapsulation header, each primitive aligned to its size relative to the payload,
sequences as a uint32 count, strings as a uint32 length with the terminating NUL, no
alignment for the elements of an empty sequence). When every message of a topic has the
same byte layout (same names, same array lengths: a recorder's usual output), the whole
topic is one (N, L) byte matrix and its stamps and positions are numpy views of columns.
Big-endian payloads and anything that does not parse return None, and the caller falls
back to rosbags. :class:`JointStateEncoder` writes those same bytes (the padding zeroed)
for a node's outgoing estimates: names and frame once, stamp and values per message.
"""
from __future__ import annotations

import struct
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ['JointStateColumns', 'JointStateDecoder', 'JointStateEncoder', 'decode_joint_state',
           'decode_joint_states', 'decode_numbers']

Array = NDArray[np.float64]
_LE = b'\x00\x01'
_SCALARS = {
    'std_msgs/msg/Float64': ('<d', 8), 'std_msgs/msg/Float32': ('<f', 4),
    'std_msgs/msg/Int8': ('<b', 1), 'std_msgs/msg/UInt8': ('<B', 1),
    'std_msgs/msg/Int16': ('<h', 2), 'std_msgs/msg/UInt16': ('<H', 2),
    'std_msgs/msg/Int32': ('<i', 4), 'std_msgs/msg/UInt32': ('<I', 4),
    'std_msgs/msg/Int64': ('<q', 8), 'std_msgs/msg/UInt64': ('<Q', 8),
}
_ARRAYS = {'std_msgs/msg/Float64MultiArray': ('<f8', 8),
           'std_msgs/msg/Float32MultiArray': ('<f4', 4)}
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_NS_PER_S = 1_000_000_000


class _Reader:
    """Position in a CDR payload; offsets and alignment relative to the payload start."""

    def __init__(self, data: bytes) -> None:
        self.data, self.pos = data, 4

    def align(self, size: int) -> None:
        self.pos += -(self.pos - 4) % size

    def u32(self) -> int:
        self.align(4)
        (value,) = _U32.unpack_from(self.data, self.pos)
        self.pos += 4
        return int(value)

    def string(self) -> str:
        length = self.u32()
        if length == 0 or self.pos + length > len(self.data):
            raise ValueError('bad string')
        text = self.data[self.pos:self.pos + length - 1].decode()
        self.pos += length
        return text

    def doubles(self) -> tuple[int, int]:
        """Skip a float64 sequence; return its (offset, count)."""
        count = self.u32()
        if count:
            self.align(8)
        start = self.pos
        self.pos += 8 * count
        if self.pos > len(self.data):
            raise ValueError('sequence past the end')
        return start, count


def _joint_state_layout(data: bytes) -> tuple[tuple[str, ...], int, int, int] | None:
    """Parse one JointState: names, position offset and count, end of the payload."""
    size = len(data)
    if size < 16 or data[:2] != _LE:
        return None
    # Written out rather than through _Reader: a node decodes every message it gets.
    unpack = _U32.unpack_from
    try:
        (length,) = unpack(data, 12)  # frame_id, after the stamp (int32 sec, uint32 nanosec)
        if length == 0 or 16 + length > size:
            return None
        pos = 16 + length
        pos += -(pos - 4) % 4
        (count,) = unpack(data, pos)
        pos += 4
        names = []
        for _ in range(count):
            pos += -(pos - 4) % 4
            (length,) = unpack(data, pos)
            pos += 4
            if length == 0 or pos + length > size:
                return None
            names.append(data[pos:pos + length - 1].decode())
            pos += length
        arrays = []
        for _ in range(3):  # position, velocity, effort
            pos += -(pos - 4) % 4
            (length,) = unpack(data, pos)
            pos += 4
            if length:
                pos += -(pos - 4) % 8
            arrays.append((pos, length))
            pos += 8 * length
            if pos > size:
                return None
    except (struct.error, UnicodeDecodeError):
        return None
    return tuple(names), arrays[0][0], arrays[0][1], pos


def decode_joint_state(data: bytes) -> tuple[tuple[str, ...], Array, int] | None:
    """
    Names, positions and header stamp [ns] of one CDR JointState; None if it does not parse.

    Parameters
    ----------
    data : bytes
        The serialized message (with its 4-byte encapsulation header).

    Returns
    -------
    tuple or None
        ``(names, position (k,), stamp_ns)``.

    """
    layout = _joint_state_layout(data)
    if layout is None:
        return None
    names, offset, count, _ = layout
    return names, _positions(data, offset, count), _stamp_ns(data)


def _positions(data: bytes, offset: int, count: int) -> Array:
    return np.frombuffer(data, '<f8', count, offset).astype(np.float64)


def _stamp_ns(data: bytes) -> int:
    sec, nanosec = _STAMP.unpack_from(data, 4)
    return int(sec * _NS_PER_S + nanosec)


class JointStateDecoder:
    """
    :func:`decode_joint_state` for a stream of messages, such as a node's subscription.

    The layout of the last message parsed is kept with the bytes around its stamp and its
    positions; a message of the same length whose bytes there are the same has the same
    layout (every length and count the parse reads lies in them), and is read without
    parsing it again. Messages of a topic usually share one layout: a publisher's names and
    frame do not change.

    """

    def __init__(self) -> None:
        self._size = -1
        self._encapsulation = self._head = self._tail = b''
        self._layout: tuple[tuple[str, ...], int, int] = ((), 0, 0)

    def decode(self, data: bytes) -> tuple[tuple[str, ...], Array, int] | None:
        """Return what :func:`decode_joint_state` returns for ``data``."""
        names, offset, count = self._layout
        end = offset + 8 * count
        if len(data) != self._size or data[12:offset] != self._head or \
                data[end:] != self._tail or data[:4] != self._encapsulation:
            layout = _joint_state_layout(data)
            if layout is None:
                return None
            names, offset, count, _ = layout
            end = offset + 8 * count
            self._size, self._layout = len(data), (names, offset, count)
            self._encapsulation, self._head, self._tail = data[:4], data[12:offset], data[end:]
        return names, _positions(data, offset, count), _stamp_ns(data)


class JointStateColumns:
    """
    A topic of JointState messages with one byte layout, decoded as arrays.

    Attributes
    ----------
    names : tuple of str
        The names every message carries.
    position : (N, k) ndarray
        Positions, one row per message.
    stamp_ns : list of int
        Header stamps [ns].

    """

    def __init__(self, names: tuple[str, ...], position: Array, stamp_ns: list[int]) -> None:
        self.names, self.position, self.stamp_ns = names, position, stamp_ns


def decode_joint_states(datas: list[bytes]) -> JointStateColumns | None:
    """
    Decode a topic of JointState messages at once when they share one byte layout.

    The layout of the first message is parsed; every message must have its length and the
    same bytes outside the stamp and the float64 payloads (so the same names, frame id
    and array lengths). Then the stamps and positions are read as columns of the (N, L)
    byte matrix.

    Parameters
    ----------
    datas : list of bytes
        The serialized messages.

    Returns
    -------
    JointStateColumns or None
        None when the messages differ in layout (decode them one by one then).

    """
    if not datas:
        return None
    first = datas[0]
    layout = _joint_state_layout(first)
    if layout is None or layout[3] != len(first):
        return None
    names, offset, count, _ = layout
    size = len(first)
    if any(len(d) != size for d in datas):
        return None
    rows = np.frombuffer(b''.join(datas), np.uint8).reshape(len(datas), size)
    fixed = np.ones(size, dtype=bool)
    fixed[4:12] = False  # the stamp
    reader = _Reader(first)
    reader.pos = 12
    reader.string()
    for _ in range(reader.u32()):
        reader.string()
    for _ in range(3):  # position, velocity, effort values may differ per message
        start, n = reader.doubles()
        fixed[start:start + 8 * n] = False
    if not np.array_equal(rows[:, fixed], np.broadcast_to(rows[0, fixed],
                                                          (len(datas), int(fixed.sum())))):
        return None
    stamps = rows[:, 4:12].copy().view(np.dtype([('sec', '<i4'), ('nanosec', '<u4')]))[:, 0]
    stamp_ns = [s * 1_000_000_000 + n for s, n in zip(stamps['sec'].tolist(),
                                                      stamps['nanosec'].tolist())]
    position = np.ascontiguousarray(rows[:, offset:offset + 8 * count]).view('<f8')
    return JointStateColumns(names, position.astype(np.float64), stamp_ns)


def decode_numbers(data: bytes, msgtype: str) -> Array | None:
    """
    Return the numbers of a std_msgs scalar or multi-array message; None if unknown.

    Parameters
    ----------
    data : bytes
        The serialized message.
    msgtype : str
        Its type name.

    Returns
    -------
    (k,) ndarray or None
        ``[data]`` for a scalar, the data array for a multi-array.

    """
    if len(data) < 4 or data[:2] != _LE:
        return None
    try:
        if msgtype in _SCALARS:
            fmt, _ = _SCALARS[msgtype]
            (value,) = struct.unpack_from(fmt, data, 4)
            return np.array([float(value)])
        if msgtype in _ARRAYS:
            dtype, size = _ARRAYS[msgtype]
            reader = _Reader(data)
            for _ in range(reader.u32()):  # layout.dim: label, size, stride
                reader.string()
                reader.u32()
                reader.u32()
            reader.u32()  # layout.data_offset
            count = reader.u32()
            if count:
                reader.align(size)
            if reader.pos + size * count > len(data):
                return None
            return np.frombuffer(data, dtype, count, reader.pos).astype(np.float64)
    except (ValueError, struct.error, UnicodeDecodeError):
        return None
    return None


class JointStateEncoder:
    """
    CDR bytes of JointState messages whose names and frame id do not change.

    The bytes before and after the positions are built once; :meth:`encode` writes the
    stamp and the positions into them. Velocity and effort are empty.

    Parameters
    ----------
    names : sequence of str
        The names of the values, in order (empty: values without names).
    count : int
        How many positions each message has.
    frame_id : str
        The header's frame id.

    """

    def __init__(self, names: Sequence[str], count: int, frame_id: str = '') -> None:
        if names and len(names) != count:
            raise ValueError(f'{len(names)} names for {count} values')
        buffer = bytearray(_LE + b'\x00\x00') + bytearray(8)  # encapsulation, stamp
        _put_string(buffer, frame_id)
        _put_u32(buffer, len(names))
        for name in names:
            _put_string(buffer, name)
        _put_u32(buffer, count)
        if count:
            buffer += bytearray(-(len(buffer) - 4) % 8)
        self._offset = len(buffer)
        buffer += bytearray(8 * count)
        _put_u32(buffer, 0)  # velocity
        _put_u32(buffer, 0)  # effort
        self._buffer = buffer
        self._values = struct.Struct(f'<{count}d')

    def encode(self, values: Sequence[float] | Array, stamp_ns: int) -> bytes:
        """
        Return the serialized message (with its encapsulation header).

        Parameters
        ----------
        values : (count,) array_like
            The positions.
        stamp_ns : int
            The header stamp [ns].

        """
        sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
        _STAMP.pack_into(self._buffer, 4, sec, nanosec)
        self._values.pack_into(self._buffer, self._offset, *values)
        return bytes(self._buffer)


def _put_u32(buffer: bytearray, value: int) -> None:
    buffer += bytearray(-(len(buffer) - 4) % 4)
    buffer += _U32.pack(value)


def _put_string(buffer: bytearray, text: str) -> None:
    data = text.encode() + b'\x00'
    _put_u32(buffer, len(data))
    buffer += data
