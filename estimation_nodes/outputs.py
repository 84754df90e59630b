"""The published outputs of an estimator node: publishers, who listens, serialized sends."""
from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from sensor_msgs.msg import JointState

from estimation_nodes.qos import DATA_QOS, IncompatibleQosLog, overriding
from sysid.bag.cdr import JointStateEncoder

__all__ = ['Outputs']


class Outputs:
    """
    JointState publishers ``~/KEY`` of a node, each sent to only while anybody listens.

    An output without subscribers is skipped, unless its durability keeps messages for
    late subscribers (a QoS override to transient_local). A new subscriber is known from
    its matched event (which costs nothing per message): at once when the node is idle,
    within the executor's ``POLL_S`` (20 ms) when messages keep it busy. Each output's
    encoder (names, frame) is made on its first use; :meth:`clear` drops them (the model
    changed). The bytes are serialized here: rclpy's message objects took a third of a
    callback.

    """

    def __init__(self, node: Node, keys: Sequence[str], qos_log: IncompatibleQosLog,
                 frame_id: Callable[[], str]) -> None:
        self.frame_id = frame_id
        self.pubs = {key: node.create_publisher(
            JointState, f'~/{key}', DATA_QOS, qos_overriding_options=overriding(),
            event_callbacks=PublisherEventCallbacks(
                incompatible_qos=qos_log.callback(node.resolve_topic_name(f'~/{key}'),
                                                  'offers'),
                matched=self._matched_callback(key))) for key in keys}
        self._volatile = {key for key, pub in self.pubs.items()
                          if pub.qos_profile.durability == DurabilityPolicy.VOLATILE}
        self._audience = set(self.pubs) - self._volatile
        self._encoders: dict[str, JointStateEncoder] = {}

    def _matched_callback(self, key: str) -> Callable[[Any], None]:
        def on_matched(status: Any) -> None:  # rmw_matched_status_t
            if status.current_count or key not in self._volatile:
                self._audience.add(key)
            else:
                self._audience.discard(key)
        return on_matched

    def send(self, key: str, names: Sequence[str], values: NDArray[np.float64],
             stamp: int) -> None:
        """Publish ``values`` (1-D) on output ``key`` at ``stamp`` [ns], if anybody listens."""
        if key in self._audience:
            out = self._encoders.get(key)
            if out is None:
                out = self._encoders[key] = JointStateEncoder(names, values.size,
                                                              self.frame_id())
            self.pubs[key].publish(out.encode(values, stamp))

    def clear(self) -> None:
        """Forget the encoders: the next send makes them with the names it is given."""
        self._encoders.clear()
