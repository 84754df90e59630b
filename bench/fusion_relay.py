"""
The baseline of the fusion benchmark: a bare rclpy relay of several sensor topics.

It subscribes to each topic named on the command line (default the three sensors of
config/tank_fusion.yaml) and republishes every message on relay/estimate, with the QoS of
bench/relay_node.py on both sides (reliable, keep-all, depth 1000). It spins rclpy's
SingleThreadedExecutor, as that relay does; ``--cached`` spins the nodes' executor
(estimation_nodes.executor.CachedExecutor) instead, to tell what the executor saves from
what the fusion costs. ``--take-input`` also takes every plant/input message (raw, keeping
the last), subscribed after the sensors as the fusion node subscribes.
"""
from __future__ import annotations

import sys

import rclpy
from rclpy.node import Node
from relay_node import QOS, spin
from sensor_msgs.msg import JointState

SENSOR_TOPICS = ('plant/ultrasonic', 'plant/pressure', 'plant/flow')


def main() -> int:
    """Relay the topics until SIGINT."""
    flags = {arg for arg in sys.argv[1:] if arg.startswith('--')}
    topics = [arg for arg in sys.argv[1:] if not arg.startswith('-')] or list(SENSOR_TOPICS)
    rclpy.init(args=sys.argv)
    node = Node('relay')
    pub = node.create_publisher(JointState, 'relay/estimate', QOS)
    for topic in topics:
        node.create_subscription(JointState, topic, pub.publish, QOS)
    if '--take-input' in flags:
        last_input: list[bytes] = [b'']
        node.create_subscription(JointState, 'plant/input',
                                 lambda data: last_input.__setitem__(0, data), QOS, raw=True)
    return spin(node, 'cached' if '--cached' in flags else None)


if __name__ == '__main__':
    raise SystemExit(main())
