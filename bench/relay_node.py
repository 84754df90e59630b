"""
The baseline: a bare rclpy relay node (subscribe plant/measurement, republish it).

With ``--take-input`` it also takes every plant/input message (raw; it keeps the last):
the least a node that needs both of the driver's messages per sample must do, to tell
what the second message costs from what the estimators cost.
"""
from __future__ import annotations

import os
import sys

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000,
                 reliability=ReliabilityPolicy.RELIABLE)


def main() -> int:
    rclpy.init(args=sys.argv)
    node = Node('relay')
    pub = node.create_publisher(JointState, 'relay/estimate', QOS)
    # The measurement first, as the estimators subscribe (an input and a measurement
    # ready together: the measurement is served first).
    node.create_subscription(JointState, 'plant/measurement', pub.publish, QOS)
    if '--take-input' in sys.argv:
        last_input: list[bytes] = [b'']
        node.create_subscription(JointState, 'plant/input',
                                 lambda data: last_input.__setitem__(0, data), QOS, raw=True)
    # The baseline spins rclpy's SingleThreadedExecutor. RELAY_EXECUTOR=events picks
    # rclpy.experimental.EventsExecutor, which in rclpy 7.1.6 spins at 100 % CPU when idle
    # (bench_executors.py); --cached (or RELAY_EXECUTOR=cached) the executor of this
    # package's nodes (estimation_nodes.executor), to tell what the executor saves from
    # what the estimators cost.
    return spin(node, 'cached' if '--cached' in sys.argv else os.environ.get('RELAY_EXECUTOR'))


def spin(node: Node, choice: str | None) -> int:
    """Spin ``node`` until SIGINT on rclpy's SingleThreadedExecutor, or the one chosen."""
    executor: Executor
    if choice == 'events':
        from rclpy.experimental import EventsExecutor
        executor = EventsExecutor()
    elif choice == 'cached':
        from estimation_nodes.executor import CachedExecutor
        executor = CachedExecutor()
    else:
        executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
