"""
Serialized messages of the live view, decoded: JointState and DiagnosticArray CDR.

A JointState is read straight from its bytes (:func:`sysid.bag.cdr.decode_joint_state`),
anything else through rosbags' ROS 2 Jazzy definitions, so the node (live messages) and a
bag (recorded ones) go through one decoder. Bytes that do not decode are None: the view
skips them (a viewer must not stop at one bad message).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sysid.bag.cdr import decode_joint_state
from sysid.timebase import from_stamp
from sysid.view.channels import DiagnosticStatusValues

__all__ = ['DIAGNOSTIC_ARRAY', 'DecodedDiagnostics', 'DecodedJointState', 'JOINT_STATE',
           'decode']

JOINT_STATE = 'sensor_msgs/msg/JointState'
DIAGNOSTIC_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'


@dataclass(frozen=True)
class DecodedJointState:
    """A JointState: header stamp [ns], names, positions."""

    stamp_ns: int
    names: tuple[str, ...]
    values: NDArray[np.float64]


@dataclass(frozen=True)
class DecodedDiagnostics:
    """A DiagnosticArray: header stamp [ns] and its statuses."""

    stamp_ns: int
    statuses: tuple[DiagnosticStatusValues, ...]


@lru_cache(maxsize=1)
def _typestore() -> Any:
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


def decode(msgtype: str, data: bytes) -> DecodedJointState | DecodedDiagnostics | None:
    """Decode one serialized message of type ``msgtype``; None for other types or bad bytes."""
    if msgtype == JOINT_STATE:
        fast = decode_joint_state(data)
        if fast is not None:
            names, values, stamp = fast
            return DecodedJointState(stamp, names, values)
    if msgtype not in (JOINT_STATE, DIAGNOSTIC_ARRAY):
        return None
    try:
        msg = _typestore().deserialize_cdr(data, msgtype)
    except Exception:  # noqa: BLE001 - rosbags raises many kinds on bytes that are no message
        return None
    stamp = from_stamp(msg.header.stamp.sec, msg.header.stamp.nanosec)
    if msgtype == JOINT_STATE:
        return DecodedJointState(stamp, tuple(msg.name),
                                 np.asarray(msg.position, dtype=np.float64))
    return DecodedDiagnostics(stamp, tuple(
        DiagnosticStatusValues(str(s.name), int(s.level), str(s.message),
                               {str(kv.key): str(kv.value) for kv in s.values})
        for s in msg.status))
