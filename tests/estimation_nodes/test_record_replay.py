"""
record and replay nodes: real executables, real Fast DDS on loopback, per-test domain.

The publisher (for record) and the subscriber (for replay) are in-process rclpy nodes of
this test, in their own rclpy context, so no other node of the package is involved.
"""
from __future__ import annotations

from contextlib import contextmanager
import os
from pathlib import Path
import signal
import subprocess
import time
from typing import Callable, Iterator

import numpy as np
import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from estimation_nodes.qos import DATA_QOS
from sysid.bag.reading import bag_info, read_raw_messages
from sysid.bag.signals import read_signal
from sysid.bag.writing import write_joint_state_bag
from sysid.cli import main as sysid_main
from sysid.timebase import header_stamp_ns

from node_support import node_executable

START_TIMEOUT_S = 30.0  # discovery plus the interpreter re-exec of the wheels, on a busy machine
EXIT_TIMEOUT_S = 30.0


class RosHarness:
    """An in-process rclpy node with its own context and executor."""

    def __init__(self, domain: int) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node: Node = rclpy.create_node('record_replay_test', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, done: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin until done() or fail after timeout seconds."""
        end = time.monotonic() + timeout
        while not done():
            if time.monotonic() > end:
                pytest.fail(f'timed out after {timeout} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def ros(ros_domain: int) -> Iterator[RosHarness]:
    harness = RosHarness(ros_domain)
    try:
        yield harness
    finally:
        harness.close()


@contextmanager
def started(name: str, tmp_path: Path, *ros_args: str) -> Iterator[subprocess.Popen[str]]:
    """Start an installed node; kill it in the end if it is still running."""
    log = (tmp_path / f'{name}.log').open('w')
    proc = subprocess.Popen([str(node_executable(name)), '--ros-args', *ros_args],
                            stdout=log, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ))
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        log.close()


def node_log(tmp_path: Path, name: str) -> str:
    return (tmp_path / f'{name}.log').read_text()


def joint_state(k: int, names: list[str], values: list[float], dt: float = 0.01) -> JointState:
    """Sample k with stamp k*dt, as the plant publishes it."""
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(round(k * dt * 1e9), 10**9)
    msg.name = names
    msg.position = values
    return msg


def input_values(k: int) -> list[float]:
    return [0.1 * k + 0.123]


def measurement_values(k: int) -> list[float]:
    return [float(k), -0.5 * k + 1e-7]


def make_publishers(ros: RosHarness) -> tuple[object, object]:
    pub_u = ros.node.create_publisher(JointState, 'plant/input', DATA_QOS)
    pub_y = ros.node.create_publisher(JointState, 'plant/measurement', DATA_QOS)
    return pub_u, pub_y


def wait_matched(ros: RosHarness, *publishers: object) -> None:
    ros.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in publishers),
                   START_TIMEOUT_S, 'the recorder to subscribe')


RECORD_TOPICS = "topics:=['plant/input', 'plant/measurement']"


@pytest.mark.parametrize('stop', [signal.SIGINT, signal.SIGTERM])
def test_signal_stopped_recorder_loses_nothing(ros: RosHarness, tmp_path: Path,
                                               stop: signal.Signals) -> None:
    n = 2000
    bag = tmp_path / 'bag'
    pub_u, pub_y = make_publishers(ros)
    # flush_period long: every message must reach the file through the clean close alone
    with started('record', tmp_path, '-p', RECORD_TOPICS, '-p', f'output:={bag}',
                 '-p', 'flush_period:=3600.0') as proc:
        wait_matched(ros, pub_u, pub_y)
        for k in range(n):
            pub_u.publish(joint_state(k, ['pump'], input_values(k)))
            pub_y.publish(joint_state(k, ['h1', 'h2'], measurement_values(k)))
        assert pub_u.wait_for_all_acked(Duration(seconds=20))
        assert pub_y.wait_for_all_acked(Duration(seconds=20))
        # Acked means in the recorder's reader queue, maybe not yet taken: the signal comes
        # at once, and the recorder must still write them all before it closes the bag.
        proc.send_signal(stop)
        assert proc.wait(timeout=EXIT_TIMEOUT_S) == 0, node_log(tmp_path, 'record')
    assert 'recording 2 topics to' in node_log(tmp_path, 'record')
    assert (bag / 'metadata.yaml').exists()
    info = bag_info(bag)
    assert info.complete and info.problems == ()
    assert {t.name: t.count for t in info.topics} == {'/plant/input': n, '/plant/measurement': n}
    u = read_signal(bag, 'plant/input')
    y = read_signal(bag, 'plant/measurement')
    np.testing.assert_array_equal(u.values, [input_values(k) for k in range(n)])
    np.testing.assert_array_equal(y.values, [measurement_values(k) for k in range(n)])
    assert y.names == ('h1', 'h2') and u.stamp_source == 'header'
    np.testing.assert_allclose(u.t, 0.01 * np.arange(n), rtol=0, atol=1e-9)


@pytest.mark.slow
def test_sigkill_loses_at_most_the_flush_period(ros: RosHarness, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str],
                                                figures: list[str]) -> None:
    rate, flush, kill_after = 200.0, 0.5, 3.0
    bag = tmp_path / 'bag'
    pub_u, pub_y = make_publishers(ros)
    with started('record', tmp_path, '-p', RECORD_TOPICS, '-p', f'output:={bag}',
                 '-p', f'flush_period:={flush}') as proc:
        wait_matched(ros, pub_u, pub_y)
        start = time.monotonic()
        sent_at: list[float] = []
        k = 0
        while time.monotonic() - start < kill_after:
            if time.monotonic() - start >= k / rate:
                pub_u.publish(joint_state(k, ['pump'], input_values(k)))
                pub_y.publish(joint_state(k, ['h1', 'h2'], measurement_values(k)))
                sent_at.append(time.monotonic() - start)
                k += 1
            time.sleep(0.0005)
        proc.kill()
        proc.wait(timeout=EXIT_TIMEOUT_S)
    assert not (bag / 'metadata.yaml').exists()  # the kill left no metadata and no summary
    info = bag_info(bag)
    # Everything received more than one flush period before the kill is on disk; the extra
    # 0.5 s margin covers DDS delivery and a flush timer that fires late on a busy machine.
    must_have = sum(1 for t in sent_at if t < kill_after - flush - 0.5)
    counts = {t.name: t.count for t in info.topics}
    figures.append(f'SIGKILL after {kill_after} s at {rate} Hz, flush_period {flush} s: '
                   f'published {len(sent_at)} per topic, recovered {counts}, required >= '
                   f'{must_have}')
    assert min(counts.values()) >= must_have
    assert not info.complete
    assert any('the bag was not closed cleanly: recovered' in p for p in info.problems)
    np.testing.assert_array_equal(read_signal(bag, 'plant/input').values[:, 0],
                                  [input_values(i)[0] for i in range(counts['/plant/input'])])
    assert sysid_main(['info', str(bag)]) == 0
    out = capsys.readouterr().out
    assert 'closed cleanly: NO' in out and 'the bag was not closed cleanly: recovered' in out


def test_max_messages_stops_by_itself(ros: RosHarness, tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    pub_u = ros.node.create_publisher(JointState, 'plant/input', DATA_QOS)
    with started('record', tmp_path, '-p', "topics:=['plant/input']", '-p', f'output:={bag}',
                 '-p', 'max_messages:=100') as proc:
        wait_matched(ros, pub_u)
        for k in range(300):
            pub_u.publish(joint_state(k, ['pump'], input_values(k)))
        assert proc.wait(timeout=EXIT_TIMEOUT_S) == 0, node_log(tmp_path, 'record')
    info = bag_info(bag)
    assert info.complete and info.message_count == 100
    assert 'max_messages 100 reached' in node_log(tmp_path, 'record')


def test_max_duration_stops_by_itself(ros: RosHarness, tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    pub_u = ros.node.create_publisher(JointState, 'plant/input', DATA_QOS)
    with started('record', tmp_path, '-p', "topics:=['plant/input']", '-p', f'output:={bag}',
                 '-p', 'max_duration:=1.0') as proc:
        wait_matched(ros, pub_u)
        k = 0
        while proc.poll() is None and k < 1000:  # 100 Hz until the recorder stops
            pub_u.publish(joint_state(k, ['pump'], input_values(k)))
            k += 1
            time.sleep(0.01)
        assert proc.wait(timeout=EXIT_TIMEOUT_S) == 0, node_log(tmp_path, 'record')
    info = bag_info(bag)
    assert info.complete and info.message_count > 10
    # the limit is checked every 0.1 s from the subscription, which precedes the first message
    assert info.duration is not None and info.duration <= 1.0 + 0.2
    assert k < 500  # it stopped by itself, long before the publisher would have


def test_record_refuses_existing_output_and_bad_parameters(ros_domain: int,
                                                           tmp_path: Path) -> None:
    exe = str(node_executable('record'))
    done = subprocess.run([exe, '--ros-args', '-p', f'output:={tmp_path}'], capture_output=True,
                          text=True, timeout=EXIT_TIMEOUT_S, env=dict(os.environ))
    assert done.returncode == 1
    assert done.stderr.strip().splitlines()[-1].startswith('record: error: output ')
    assert 'exists already' in done.stderr
    bad = subprocess.run([exe, '--ros-args', '-p', f'output:={tmp_path / "x"}', '-p',
                          'flush_period:=0.0'], capture_output=True, text=True,
                         timeout=EXIT_TIMEOUT_S, env=dict(os.environ))
    assert bad.returncode == 2 and 'flush_period' in bad.stderr
    assert 'Traceback' not in bad.stderr
    assert not (tmp_path / 'x').exists()


@pytest.mark.parametrize('single_file', [False, True], ids=['rosbag2 folder', 'mcap file'])
def test_replay_publishes_everything_in_order_with_timing_and_clock(
        ros: RosHarness, tmp_path: Path, single_file: bool) -> None:
    t = np.arange(101) * 0.02  # 2 s at 50 Hz
    bag = write_joint_state_bag(tmp_path / 'bag', {
        'plant/input': (t + 1000.0, ['pump'], np.sin(t)[:, None]),
        'plant/measurement': (t + 1000.0, ['h1', 'h2'], np.c_[np.cos(t), t ** 2])})
    if single_file:  # an .mcap file on its own, as Foxglove and other writers leave it
        bag = next(bag.glob('*.mcap')).rename(tmp_path / 'alone.mcap')
    recorded, _ = read_raw_messages(bag)
    got: dict[str, list[tuple[float, bytes]]] = {'/plant/input': [], '/replayed/y': []}
    clocks: list[int] = []
    for topic, store in got.items():
        ros.node.create_subscription(
            JointState, topic, lambda data, s=store: s.append((time.monotonic(), data)),
            DATA_QOS, raw=True)
    ros.node.create_subscription(
        Clock, '/clock', lambda msg: clocks.append(msg.clock.sec * 10**9 + msg.clock.nanosec),
        DATA_QOS)
    with started('replay', tmp_path, '-p', f'bag:={bag}', '-p', 'rate:=4.0', '-p', 'clock:=true',
                 '-p', 'wait_for_subscribers:=1', '-r', 'plant/measurement:=replayed/y') as proc:
        ros.spin_until(lambda: proc.poll() is not None, START_TIMEOUT_S + 10, 'replay to end')
        assert proc.returncode == 0, node_log(tmp_path, 'replay')
        ros.spin_until(lambda: len(got['/plant/input']) == 101 and len(got['/replayed/y']) == 101,
                       5.0, 'the last messages')
    for topic, name in (('/plant/input', '/plant/input'), ('/replayed/y', '/plant/measurement')):
        assert [data for _, data in got[topic]] == [m.data for m in recorded if m.topic == name]
    span = got['/plant/input'][-1][0] - got['/plant/input'][0][0]
    # 2 s at rate 4 is 0.5 s; loose bounds because two processes share two busy cores
    assert 0.35 < span < 1.5, span
    # /clock is consistent with the header stamps (1000 s + t here, not the log times of
    # writing the bag): before each message, the latest stamp played so far.
    stamps = [header_stamp_ns(m.data) for m in recorded]
    assert clocks == list(np.maximum.accumulate(stamps))
    assert clocks[0] == 1000 * 10**9 and clocks[-1] == 1002 * 10**9
    assert len(clocks) == len(recorded)


@pytest.mark.parametrize(('value', 'expected'), [
    ('', 'parameter bag is empty'), ('/no/such/bag', 'does not exist')])
def test_replay_bad_bag_exits_1(ros_domain: int, value: str, expected: str) -> None:
    args = ['--ros-args', '-p', f'bag:={value}'] if value else []
    done = subprocess.run([str(node_executable('replay')), *args], capture_output=True,
                          text=True, timeout=EXIT_TIMEOUT_S, env=dict(os.environ))
    assert done.returncode == 1
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith('replay: error: ') and expected in last
