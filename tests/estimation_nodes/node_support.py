"""Helpers for tests that run the installed nodes (needs rclpy; tests/estimation_nodes only)."""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest

from estimation_nodes.pipeline import Collector, executable
from sysid.estimators.session import run_stamped
from sysid.io.config import (
    continuous_model_from_params,
    guard_settings_from_params,
    kalman_from_params,
    load_params,
    model_from_params,
    operating_point,
    timing_from_params,
)

from support import REPO

PREFIX = Path(sys.prefix)
WAIT_S = 30.0
#: How long a service request waits for its answer before it is sent again [s].
CALL_RETRY_S = 5.0


def node_executable(name: str) -> Path:
    """Return the installed executable of a node; fail clearly if the package is not installed."""
    path = executable(name)
    if not path.exists():
        pytest.fail(f'{path} is missing: install the package first (make install)')
    return path


def run_node(name: str, *ros_args: str, timeout: float = 60.0,
             args: tuple[str, ...] = ()) -> subprocess.CompletedProcess[str]:
    """Run an installed node to completion with --ros-args and return its result."""
    cmd = [str(node_executable(name)), *args]
    if ros_args:
        cmd += ['--ros-args', *ros_args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ))


def config_file(name: str) -> Path:
    """Return a params file shipped in config/."""
    return REPO / 'config' / name


class Graph:
    """Node processes plus one in-process test node (publishers, readers, service calls)."""

    def __init__(self, domain: int, tmp_path: Path) -> None:
        self.tmp_path = tmp_path
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.collector = Collector(domain, 'graph_test')
        self.node = self.collector.node
        self.diagnostics: list[DiagnosticArray] = []
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append,
                                      100)

    def start(self, name: str, executable: str, *ros_args: str) -> None:
        """Start an installed node with --ros-args; its log goes to tmp_path/NAME.log."""
        with open(self.tmp_path / f'{name}.log', 'wb') as out:
            self.procs[name] = subprocess.Popen(
                [str(node_executable(executable)), '--ros-args', *ros_args],
                stdout=out, stderr=subprocess.STDOUT, env=dict(os.environ))

    def log(self, name: str) -> str:
        """The log of a started node."""
        return (self.tmp_path / f'{name}.log').read_text()

    def spin_until(self, done: Callable[[], Any], what: str, timeout: float = WAIT_S) -> None:
        """Spin until done() is true; fail naming what was awaited."""
        assert self.collector.spin_until(lambda: bool(done()), timeout), f'timed out: {what}'

    def spin(self, seconds: float) -> None:
        """Spin for a while (lets messages flow)."""
        self.collector.spin_until(lambda: False, seconds)

    def call(self, srv_type: Any, name: str, request: Any) -> Any:
        """
        Call a service like `ros2 service call`; return the response.

        A request sent right after discovery can be lost (a known DDS race: the server's
        reader matched, its writer of responses not yet): one without an answer within
        CALL_RETRY_S is sent again, as a ros2cli user would, until WAIT_S have passed.

        """
        client = self.node.create_client(srv_type, name)
        self.spin_until(lambda: client.service_is_ready(), f'service {name}')
        deadline = time.monotonic() + WAIT_S
        while True:
            future = client.call_async(request)
            if self.collector.spin_until(future.done, min(CALL_RETRY_S,
                                                          deadline - time.monotonic())):
                break
            client.remove_pending_request(future)
            assert time.monotonic() < deadline, f'timed out: response of {name}'
        self.node.destroy_client(client)
        return future.result()

    def status(self, node: str) -> DiagnosticStatus | None:
        """The latest diagnostics status of a node."""
        for array in reversed(self.diagnostics):
            for status in array.status:
                if status.name == node:
                    return status
        return None

    def value(self, node: str, key: str) -> str | None:
        """The latest diagnostics value of a node's key."""
        status = self.status(node)
        return None if status is None else {p.key: p.value for p in status.values}.get(key)

    def wait_diagnostics(self, node: str, key: str, value: str) -> None:
        """Spin until a node reports key = value (reports come once a second)."""
        self.spin_until(lambda: self.value(node, key) == value, f'{node} {key} = {value}')

    def stop(self, name: str) -> int:
        """SIGINT a node; return its exit code."""
        proc = self.procs.pop(name)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            return proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            return proc.wait()

    def close(self) -> None:
        """Stop every node and the test node."""
        for name in list(self.procs):
            self.stop(name)
        self.collector.close()


def kalman_node_equals_offline(series: dict[str, Any], params: Path, u: Any,
                               y: Any) -> tuple[Any, Any, Any, Any]:
    """
    Check a kalman node's estimates against ``run_stamped`` on the same stamped data, to 1e-9.

    The offline run gets the messages the node got (the series of plant/input and
    plant/measurement) and the node's own parameters, operating point included: nothing
    of the node's work is redone here. ``u`` and ``y`` (the recorded arrays) must be what
    the series carry.

    Returns the model, the offline x(k|k) (N, n) and the operating point (u0, y0).

    """
    section = load_params(params, 'kalman')
    model = model_from_params(section)
    u0, y0 = operating_point(section, model)
    u_series, y_series = series['plant/input'], series['plant/measurement']
    np.testing.assert_array_equal(u_series.values(), np.asarray(u).reshape(len(u), -1))
    np.testing.assert_array_equal(y_series.values(), np.asarray(y).reshape(len(y), -1))
    offline = run_stamped(lambda: kalman_from_params(section),
                          timing_from_params(section, model),
                          continuous_model_from_params(section), u_series.stamps,
                          u_series.values(), y_series.stamps, y_series.values(),
                          guard_settings_from_params(section), u0, y0)
    live = series['kalman/estimate']
    assert live.stamps == list(offline.stamp_ns)
    x_post = offline.fields['x_post']
    err = float(np.max(np.abs(live.values() - x_post)))
    assert err <= 1e-9, f'max |node - offline| = {err:.3g}'
    return model, x_post, u0, y0
