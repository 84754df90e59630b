"""Messages <-> numpy: JointState vectors of named values, stamps, covariance, diagnostics."""
from __future__ import annotations

from typing import Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from numpy.typing import NDArray
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from sysid.bag.cdr import decode_joint_state, JointStateDecoder
from sysid.checks import all_finite
from sysid.timebase import from_stamp, to_stamp

__all__ = ['RejectedMessage', 'covariance_names', 'covariance_message', 'diagnostic_array',
           'joint_state', 'joint_state_values', 'ordered_values', 'stamp_ns',
           'vector_from_joint_state']

Array = NDArray[np.float64]


class RejectedMessage(ValueError):
    """A message that an estimator must not use; the text says why."""


def stamp_ns(stamp: Time) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return from_stamp(stamp.sec, stamp.nanosec)


def _time(ns: int) -> Time:
    sec, nanosec = to_stamp(ns)
    return Time(sec=sec, nanosec=nanosec)


def joint_state(names: Sequence[str], values: Array, ns: int, frame_id: str = '') -> JointState:
    """Build a JointState carrying ``values`` under ``names`` at the stamp ``ns``."""
    msg = JointState()
    msg.header.stamp = _time(ns)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = [float(v) for v in np.asarray(values).reshape(-1)]
    return msg


def vector_from_joint_state(msg: JointState, names: Sequence[str]) -> Array:
    """
    Return the values of ``msg`` in the order of ``names``.

    A message may list the names in any order; without names, its positions are taken in
    the configured order. Raises RejectedMessage for a wrong count, unknown or missing
    names, and NaN or inf.

    """
    return ordered_values(msg.name, np.asarray(msg.position, dtype=float), names)


def joint_state_values(data: bytes, names: Sequence[str],
                       decoder: JointStateDecoder | None = None) -> tuple[int, Array]:
    """
    Return the stamp [ns] and the values (in the order of ``names``) of a serialized JointState.

    The little-endian CDR that Fast DDS writes is read straight from the bytes
    (:func:`sysid.bag.cdr.decode_joint_state`, or the ``decoder`` of a subscription, which
    reuses the layout of the topic's last message); anything else goes through rclpy's
    deserialization. Raises RejectedMessage as :func:`vector_from_joint_state` does, and for
    bytes that are no JointState.

    """
    decoded = decode_joint_state(data) if decoder is None else decoder.decode(data)
    if decoded is not None:
        msg_names, values, stamp = decoded
        return stamp, ordered_values(msg_names, values, names)
    try:
        msg = deserialize_message(data, JointState)
    except Exception as err:  # noqa: BLE001 - rclpy raises a bare RuntimeError here
        raise RejectedMessage(f'not a JointState: {err}') from err
    return stamp_ns(msg.header.stamp), vector_from_joint_state(msg, names)


def ordered_values(msg_names: Sequence[str], values: Array, names: Sequence[str]) -> Array:
    """
    Return ``values``, named ``msg_names`` (or unnamed: empty), in the order of ``names``.

    Raises RejectedMessage for a wrong count, unknown or missing names, and NaN or inf.

    """
    if values.size != len(names):
        raise RejectedMessage(f'{values.size} values where {len(names)} are expected '
                              f'({", ".join(names)})')
    if len(msg_names) and tuple(msg_names) != tuple(names):
        if len(msg_names) != values.size:
            raise RejectedMessage(f'{len(msg_names)} names for {values.size} values')
        unknown = sorted(set(msg_names) - set(names))
        if unknown or len(set(msg_names)) != len(names):
            raise RejectedMessage(f'names {list(msg_names)!r} do not match the configured '
                                  f'{list(names)!r}')
        order = [list(msg_names).index(n) for n in names]
        values = values[order]
    if not all_finite(values):
        raise RejectedMessage(f'non-finite values {values.tolist()!r}')
    return values


def covariance_names(state_names: Sequence[str]) -> list[str]:
    """Names of the n*n entries of a covariance, row-major: 'P[a,b]'."""
    return [f'P[{a},{b}]' for a in state_names for b in state_names]


def covariance_message(state_names: Sequence[str], cov: Array, ns: int,
                       frame_id: str = '') -> JointState:
    """Build a JointState of a covariance: names 'P[a,b]', positions row-major."""
    return joint_state(covariance_names(state_names), np.asarray(cov).reshape(-1), ns,
                       frame_id)


def diagnostic_array(node_name: str, level: bytes, message: str,
                     values: dict[str, object], ns: int) -> DiagnosticArray:
    """One DiagnosticStatus named after the node, with key/value pairs."""
    status = DiagnosticStatus(level=level, name=node_name, message=message,
                              hardware_id=node_name)
    status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    array = DiagnosticArray()
    array.header.stamp = _time(ns)
    array.status = [status]
    return array
