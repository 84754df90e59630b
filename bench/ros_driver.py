"""Drive a node under test over Fast DDS on loopback: start-up, latency, sustained rate."""
from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
from typing import Any

from common import BENCH_DIR, ROOT, ros_env
from estimation_nodes.executor import CachedExecutor
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000,
                 reliability=ReliabilityPolicy.RELIABLE)
TS_NS = 100_000_000  # every config used here has Ts = 0.1 s: sample k is stamped k * Ts
LIB = Path(sys.prefix) / 'lib' / 'estimation_nodes'

NODES: dict[str, tuple[list[str], str]] = {
    'relay': ([sys.executable, str(BENCH_DIR / 'relay_node.py')], 'relay/estimate'),
    'relay_cached': ([sys.executable, str(BENCH_DIR / 'relay_node.py'), '--cached'],
                     'relay/estimate'),
    'relay_input': ([sys.executable, str(BENCH_DIR / 'relay_node.py'), '--take-input'],
                    'relay/estimate'),
    'kalman_tv': ([str(LIB / 'kalman'), '--ros-args', '--params-file',
                   str(ROOT / 'config/kalman.yaml')], 'kalman/estimate'),
    'kalman_ss': ([str(LIB / 'kalman'), '--ros-args', '--params-file',
                   str(ROOT / 'config/kalman.yaml'), '-p', 'mode:=steady_state'],
                  'kalman/estimate'),
    'observer': ([str(LIB / 'observer'), '--ros-args', '--params-file',
                  str(ROOT / 'config/observer.yaml')], 'observer/estimate'),
    'kalman_fopdt31': ([str(LIB / 'kalman'), '--ros-args', '--params-file',
                        str(ROOT / 'config/kalman_fopdt.yaml')], 'kalman/estimate'),
}


@dataclass
class Phase:
    """Receipt times of one phase, by sample index."""

    sent: dict[int, float] = field(default_factory=dict)
    received: dict[int, float] = field(default_factory=dict)
    # A reliable keep-all publisher whose reader falls behind fills its history and then
    # refuses to publish: the node did not keep up.
    refused: bool = False


class Driver:
    """Publishes plant/input + plant/measurement and listens to the node's estimate."""

    def __init__(self, estimate_topic: str) -> None:
        self.node = Node('bench_driver')
        self.u_pub = self.node.create_publisher(JointState, 'plant/input', QOS)
        self.y_pub = self.node.create_publisher(JointState, 'plant/measurement', QOS)
        self.node.create_subscription(JointState, estimate_topic, self._on_estimate, QOS)
        self.topic = estimate_topic
        self.phase = Phase()
        self.k = 1
        self.first_receipt: float | None = None
        # Not the EventsExecutor: in rclpy 7.1.6 it spins at 100 % CPU while idle (see
        # bench_executors.py), which on two cores starves the node under test. The cached
        # executor of the nodes takes about half the SingleThreadedExecutor's CPU per
        # estimate received, which leaves more of the two cores to the node under test
        # (the relay's and the nodes' runs use the same driver).
        self.executor = CachedExecutor()
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_estimate(self, msg: JointState) -> None:
        now = time.perf_counter()
        if self.first_receipt is None:
            self.first_receipt = now
        ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.phase.received.setdefault(int(round(ns / TS_NS)), now)

    def _msg(self, value: float, k: int) -> JointState:
        msg = JointState()
        ns = k * TS_NS
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        msg.position = [value]
        return msg

    def send(self, k: int) -> None:
        u, y = self._msg(1.0, k), self._msg(0.5, k)
        self.u_pub.publish(u)
        self.phase.sent[k] = time.perf_counter()
        self.y_pub.publish(y)

    def run(self, rate_hz: float, count: int, grace_s: float = 2.0) -> Phase:
        self.phase = phase = Phase()
        period = 1.0 / rate_hz
        start = time.perf_counter()
        for i in range(count):
            delay = start + i * period - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            try:
                self.send(self.k)
            except Exception:  # rclpy's RCLError: the history is full
                phase.refused = True
                break
            self.k += 1
        deadline = time.perf_counter() + grace_s
        while len(phase.received) < count and time.perf_counter() < deadline:
            time.sleep(0.01)
        return phase

    def close(self) -> None:
        self.executor.shutdown()
        self.thread.join(5.0)
        self.node.destroy_node()


def latency_ms(phase: Phase) -> np.ndarray:
    keys = [k for k in phase.sent if k in phase.received]
    return np.array([(phase.received[k] - phase.sent[k]) * 1e3 for k in keys])


def cpu_s(pid: int) -> float:
    """User plus system CPU time of a process, all its threads [s]."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def rss_mb(pid: int) -> float:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return float(line.split()[1]) / 1024.0
    return float('nan')


class NodeUnderTest:
    """The node in its own process; start-up time is exec to the first estimate received."""

    def __init__(self, name: str, timeout_s: float = 30.0) -> None:
        cmd, topic = NODES[name]
        self.driver = Driver(topic)
        _wait_for_no_publisher(self.driver.node, topic, timeout_s)
        t0 = time.perf_counter()
        self.proc = subprocess.Popen(cmd, env=ros_env(), stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL, cwd=ROOT,
                                     start_new_session=True)
        while self.driver.first_receipt is None:
            if time.perf_counter() - t0 > timeout_s or self.proc.poll() is not None:
                self.stop()
                raise RuntimeError(f'{name} did not answer within {timeout_s} s')
            self.driver.send(self.driver.k)
            self.driver.k += 1
            time.sleep(0.01)
        self.startup_s = self.driver.first_receipt - t0
        time.sleep(0.5)
        self.rss_mb = rss_mb(self.proc.pid)
        if self.driver.node.count_publishers(topic) > 1:
            self.stop()
            raise RuntimeError(f'another process publishes {topic} in this domain')

    def stop(self) -> None:
        stop_group(self.proc, 5.0)
        self.driver.close()


def stop_group(proc: subprocess.Popen[bytes], timeout: float) -> None:
    """SIGINT a node's process group (then SIGKILL after ``timeout`` s).

    The node runs in a session of its own (the ROS wheels may re-exec it): that process
    group, which the bench started, and nothing else.
    """
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)


def _wait_for_no_publisher(node: Node, topic: str, timeout_s: float) -> None:
    # A test run of another session that walks into this domain would answer for the node
    # under test (an estimate 0.2 s after exec was seen): wait until it has gone.
    deadline = time.perf_counter() + timeout_s
    while node.count_publishers(topic):
        if time.perf_counter() > deadline:
            raise RuntimeError(f'another process publishes {topic} in this domain')
        time.sleep(0.1)


def init() -> None:
    os.environ.update({k: v for k, v in ros_env().items()
                       if k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID')})
    rclpy.init()


def shutdown() -> None:
    rclpy.try_shutdown()


def describe(values: Any) -> dict[str, float]:
    arr = np.asarray(values, dtype=float)
    if arr.size == 0:
        return {'p50': float('nan'), 'p99': float('nan')}
    return {'p50': float(np.percentile(arr, 50)), 'p99': float(np.percentile(arr, 99))}
