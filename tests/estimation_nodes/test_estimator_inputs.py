"""
Bad messages and runtime parameter changes, through real kalman and observer processes.

The test node publishes u and y itself, one sample at a time, so it knows which sample a
bad message or a parameter change falls on, and compares every published estimate with
the sysid estimator stepped the same way offline.
"""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState

from estimation_nodes.conversions import joint_state
from estimation_nodes.pipeline import Collector
from estimation_nodes.qos import DATA_QOS
from sysid.io.config import (
    kalman_from_params,
    load_params,
    model_from_params,
    noise_from_params,
    observer_from_params,
    poles_from_params,
)
from sysid.timebase import sample_stamp_ns

from node_support import config_file, node_executable

DT = 0.1


class Feed:
    """A test node that feeds an estimator process and records its estimates."""

    def __init__(self, domain: int, node: str, estimate_topic: str, log: Path,
                 *ros_args: str) -> None:
        self.log = log
        with open(log, 'wb') as out:
            self.proc = subprocess.Popen(
                [str(node_executable(node)), '--ros-args', *ros_args],
                stdout=out, stderr=subprocess.STDOUT, env=dict(os.environ))
        self.collector = Collector(domain, 'feed')
        self.collector.subscribe([estimate_topic])
        self.estimates = self.collector.series[estimate_topic]
        self.diagnostics: list[DiagnosticArray] = []
        node_ = self.collector.node
        node_.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append, 10)
        self.u_pub = node_.create_publisher(JointState, 'plant/input', DATA_QOS)
        self.y_pub = node_.create_publisher(JointState, 'plant/measurement', DATA_QOS)
        self.params = AsyncParameterClient(node_, node)
        self.collector.wait_matched([estimate_topic], timeout=30.0)
        ready = self.collector.spin_until(
            lambda: self.u_pub.get_subscription_count() and self.y_pub.get_subscription_count(),
            timeout=30.0)
        assert ready, 'the estimator did not subscribe'
        # The estimator's first diagnostics reaching us show it has matched our readers,
        # the estimate reader included (announced together): no estimate can be lost.
        assert self.collector.spin_until(lambda: bool(self.diagnostics), timeout=10.0), \
            'no diagnostics from the estimator'

    def publish(self, k: int, u: list[float], y: list[float], u_names: tuple[str, ...],
                y_names: tuple[str, ...]) -> None:
        """Publish one sample's input and measurement."""
        stamp = sample_stamp_ns(k, DT)
        self.u_pub.publish(joint_state(u_names, np.array(u), stamp))
        self.y_pub.publish(joint_state(y_names, np.array(y), stamp))

    def raw(self, publisher: Any, k: int, names: list[str], values: list[float]) -> None:
        """Publish a message as it is, however wrong."""
        msg = JointState(name=names, position=values)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(sample_stamp_ns(k, DT),
                                                                1_000_000_000)
        publisher.publish(msg)

    def wait_estimates(self, count: int) -> None:
        """Spin until ``count`` estimates have arrived."""
        assert self.collector.spin_until(lambda: len(self.estimates.stamps) >= count, 30.0), \
            f'{len(self.estimates.stamps)} of {count} estimates'

    def set(self, **values: Any) -> Any:
        """Set parameters like `ros2 param set`; return the results."""
        assert self.params.wait_for_services(timeout_sec=10.0)
        future = self.params.set_parameters([Parameter(k.replace('__', '.'), value=v)
                                             for k, v in values.items()])
        self.collector.spin_until(future.done, 10.0)
        return future.result().results

    def diagnostic(self, key: str) -> Callable[[], str | None]:
        """The latest value of a diagnostics key, as a callable for spin_until."""
        def latest() -> str | None:
            for array in reversed(self.diagnostics):
                for status in array.status:
                    for pair in status.values:
                        if pair.key == key:
                            return pair.value
            return None
        return latest

    def close(self) -> str:
        """Stop the process; return its log."""
        self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.collector.close()
        return self.log.read_text()


def _signals(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, 5.0, (n, 1)), rng.normal(1.0, 0.3, (n, 1))


@pytest.fixture
def kalman_feed(ros_domain: int, tmp_path: Path):  # type: ignore[no-untyped-def]
    # The random y here (std 0.3) is far from what R = 0.01 predicts, so the innovation gate
    # would rightly refuse some of it; these tests are about pairing and rejection, the gate
    # is tested in test_node_faults.py.
    feed = Feed(ros_domain, 'kalman', 'kalman/estimate', tmp_path / 'kalman.log',
                '--params-file', str(config_file('kalman.yaml')),
                '-p', 'gating.false_alarm:=0.0')
    yield feed
    feed.close()


def test_bad_messages_are_dropped_counted_and_leave_the_state_alone(kalman_feed: Feed) -> None:
    feed = kalman_feed
    u, y = _signals(60, seed=5)
    bad = {10: (feed.y_pub, ['level'], [float('nan')]),
           20: (feed.y_pub, ['level', 'extra'], [1.0, 2.0]),
           30: (feed.y_pub, ['height'], [1.0]),
           40: (feed.u_pub, ['pump'], [float('inf')]),
           50: (feed.u_pub, [], [1.0, 2.0])}
    for k in range(60):
        if k in bad:
            feed.raw(bad[k][0], k, bad[k][1], bad[k][2])
        feed.publish(k, list(u[k]), list(y[k]), ('pump',), ('level',))
        feed.collector.spin_until(lambda: False, 0.005)
    feed.wait_estimates(60)
    offline = kalman_from_params(load_params(config_file('kalman.yaml'), 'kalman'))
    expected = np.array([offline.step(u[k], y[k]).x_post for k in range(60)])
    np.testing.assert_allclose(feed.estimates.values(), expected, rtol=0, atol=1e-9)
    # Diagnostics come at 1 Hz: wait for one published after the last sample.
    assert feed.collector.spin_until(lambda: feed.diagnostic('samples')() == '60', 5.0)
    assert feed.diagnostic('rejected_input')() == '2'
    assert feed.diagnostic('rejected_measurement')() == '3'
    log = feed.close()
    assert 'dropped a message on plant/measurement: non-finite values' in log
    assert 'Traceback' not in log


def test_an_output_subscribed_later_is_published_from_then_on(kalman_feed: Feed) -> None:
    """
    Outputs nobody reads are skipped; a reader that comes later gets them.

    The node learns of the new reader from its publisher's matched event; this test fails
    when that event is not followed (the prediction then never comes).
    """
    feed = kalman_feed
    u, y = _signals(80, seed=7)
    offline = kalman_from_params(load_params(config_file('kalman.yaml'), 'kalman'))
    expected = np.array([offline.step(u[k], y[k]).x_pred for k in range(80)])
    for k in range(40):
        feed.publish(k, list(u[k]), list(y[k]), ('pump',), ('level',))
        feed.collector.spin_until(lambda: False, 0.005)
    feed.wait_estimates(40)
    feed.collector.subscribe(['kalman/prediction'])
    feed.collector.wait_matched(['kalman/prediction'], timeout=30.0)
    predictions = feed.collector.series['kalman/prediction']
    for k in range(40, 80):
        feed.publish(k, list(u[k]), list(y[k]), ('pump',), ('level',))
        feed.collector.spin_until(lambda: False, 0.005)
    feed.wait_estimates(80)
    # The node's side of the match may lag ours by the first few samples, not by 10 of 40.
    assert feed.collector.spin_until(lambda: len(predictions.stamps) >= 30, 10.0), \
        f'{len(predictions.stamps)} predictions of the last 40 samples'
    got = [round(stamp / (DT * 1e9)) - 1 for stamp in predictions.stamps]  # x(k+1|k) at k+1
    assert min(got) >= 40
    np.testing.assert_allclose(predictions.values(), expected[got], rtol=0, atol=1e-9)


def test_runtime_noise_change_is_checked_and_applies_from_the_next_sample(
        kalman_feed: Feed) -> None:
    feed = kalman_feed
    u, y = _signals(80, seed=6)
    params = load_params(config_file('kalman.yaml'), 'kalman')
    offline = kalman_from_params(params)
    expected = []
    for k in range(80):
        if k == 40:
            refused = feed.set(noise__R=[-1.0])
            assert not refused[0].successful
            assert 'noise.R must be positive definite' in refused[0].reason
            accepted = feed.set(noise__R=[0.04], noise__Q=[1e-3, 0.0, 0.0, 1e-6])
            assert accepted[0].successful, accepted[0].reason
            model = model_from_params(params)
            noise = noise_from_params({**params, 'noise.R': [0.04],
                                       'noise.Q': [1e-3, 0.0, 0.0, 1e-6]}, model,
                                      require_r_definite=True)
            offline.set_noise(noise.Q, noise.R)
        feed.publish(k, list(u[k]), list(y[k]), ('pump',), ('level',))
        feed.wait_estimates(k + 1)
        expected.append(offline.step(u[k], y[k]).x_post)
    np.testing.assert_allclose(feed.estimates.values(), np.array(expected), rtol=0, atol=1e-9)
    assert feed.proc.poll() is None, 'the node must keep running after a refused change'


def test_observer_runtime_tr_change(ros_domain: int, tmp_path: Path) -> None:
    feed = Feed(ros_domain, 'observer', 'observer/estimate', tmp_path / 'observer.log',
                '--params-file', str(config_file('observer.yaml')))
    try:
        u, y = _signals(40, seed=7)
        params = load_params(config_file('observer.yaml'), 'observer')
        offline = observer_from_params(params)
        expected = []
        for k in range(40):
            if k == 20:
                refused = feed.set(Tr=0.0)
                assert not refused[0].successful and 'Tr must be' in refused[0].reason
                for bad in ('abc', [1.0, 2.0]):  # fixed types: refused by rclpy, with the reason
                    refused = feed.set(Tr=bad)
                    assert not refused[0].successful
                    assert "Wrong parameter type, expected 'Type.DOUBLE'" in refused[0].reason
                refused = feed.set(Tr=-1.0)  # the descriptor's range
                assert not refused[0].successful and 'out of range' in refused[0].reason
                refused = feed.set(design='poles')  # read-only
                assert not refused[0].successful
                assert feed.set(Tr=1)[0].successful  # an integer for a double: taken as 1.0
                offline.set_poles(poles_from_params({**params, 'Tr': 1.0}, 2, DT))
            feed.publish(k, list(u[k]), list(y[k]), ('pump',), ('level',))
            feed.wait_estimates(k + 1)
            expected.append(offline.step(u[k], y[k]).x_post)
        np.testing.assert_allclose(feed.estimates.values(), np.array(expected), rtol=0,
                                   atol=1e-9)
    finally:
        feed.close()
