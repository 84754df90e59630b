"""Outgoing JointState messages built once per topic and refilled per sample (the hot path)."""
from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import NDArray
from sensor_msgs.msg import JointState

from sysid.timebase import to_stamp

__all__ = ['JointStateOut']


class JointStateOut:
    """
    One reusable JointState for one output topic: names set once, stamp and values per sample.

    Building a JointState per message (its header, two Time objects and the name list)
    took about a third of a kalman node's callback; publish() serializes the message
    before it returns, so refilling the same object for the next sample is safe. The
    message is the one :func:`estimation_nodes.conversions.joint_state` builds.

    Parameters
    ----------
    names : sequence of str
        The names of the values.
    frame_id : str
        The header's frame id.

    """

    def __init__(self, names: Sequence[str], frame_id: str = '') -> None:
        self.msg = JointState()
        self.msg.name = list(names)
        self.msg.header.frame_id = frame_id
        self._stamp = self.msg.header.stamp

    def fill(self, values: NDArray[np.float64], ns: int) -> JointState:
        """Set the stamp [ns] and the values; return the message to publish."""
        self._stamp.sec, self._stamp.nanosec = to_stamp(ns)
        self.msg.position = np.asarray(values, dtype=float).reshape(-1).tolist()
        return self.msg
