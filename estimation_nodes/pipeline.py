"""
Run the package's nodes as processes, as a launch file would, and collect what they publish.

The demo and the node tests use this: start estimators (and a recorder), then a plant that
waits until every subscriber is there, collect the topics in-process, and stop everything.
Ordering makes the run complete: the collector subscribes to the plant's topics only after
it has matched every estimator output, so once the plant sees all its subscribers, nothing
published afterwards can be missed.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.utilities import try_shutdown
from sensor_msgs.msg import JointState
import yaml

from estimation_nodes.conversions import stamp_ns
from estimation_nodes.executor import make_executor
from estimation_nodes.qos import DATA_QOS
from sysid.io.config import load_params
from sysid.timebase import to_seconds

__all__ = ['Collector', 'ESTIMATOR_INPUTS', 'LOSSLESS_INPUTS', 'NodeSpec', 'Series',
           'config_path', 'executable', 'lossless', 'package_prefix', 'params_file_for',
           'run_pipeline']

Array = NDArray[np.float64]
PLANT_TOPICS = ('plant/input', 'plant/measurement', 'plant/state')
ESTIMATORS = ('kalman', 'observer', 'rls')


def lossless(topics: Sequence[str]) -> dict[str, str]:
    """Return the QoS overrides that make an estimator's subscriptions of ``topics`` lossless."""
    return {f'qos_overrides./{topic}.subscription.{policy}': value for topic in topics
            for policy, value in (('reliability', 'reliable'), ('history', 'keep_all'))}


#: The estimators' subscriptions default to best-effort (to hear sensor drivers); a run
#: faster than real time that must not lose a sample asks for reliable, keep-all delivery
#: through the standard QoS override parameters.
ESTIMATOR_INPUTS = ('plant/input', 'plant/measurement')
LOSSLESS_INPUTS = lossless(ESTIMATOR_INPUTS)

#: With nothing lost in delivery, a measurement of such a run waits out a paused machine (a
#: busy host, a stopped VM) for its input, rather than take the held input after the
#: default 0.5 s and differ from an offline run of the same data.
PATIENT_INPUTS = {'input_wait': '10.0'}


def package_prefix() -> Path:
    """Return the install prefix of this package: the ament index's, else sys.prefix."""
    try:
        from ament_index_python.packages import get_package_prefix
        return Path(get_package_prefix('estimation_nodes'))
    except (ImportError, LookupError, ValueError, OSError):  # OSError: no AMENT_PREFIX_PATH
        return Path(sys.prefix)


def executable(name: str) -> Path:
    """Path of an installed executable of this package: <prefix>/lib/estimation_nodes/NAME."""
    return package_prefix() / 'lib' / 'estimation_nodes' / name


def config_path(name: str) -> Path:
    """Return a params file installed in <prefix>/share/estimation_nodes/config/."""
    return package_prefix() / 'share' / 'estimation_nodes' / 'config' / name


class _QuotingDumper(yaml.SafeDumper):
    """Quote every string: rcl reads unquoted y, n, on, off as booleans."""


_QuotingDumper.add_representer(
    str, lambda dumper, text: dumper.represent_scalar('tag:yaml.org,2002:str', text, style='"'))


def params_file_for(directory: Path, source: Path, node: str, new_node: str | None = None,
                    **overrides: object) -> Path:
    """Copy the ``node`` section of a params file under another node name, with overrides."""
    params = load_params(source, node)
    params.update(overrides)
    target = directory / f'{new_node or node}_{source.stem}.yaml'
    target.write_text(yaml.dump({new_node or node: {'ros__parameters': params}},
                               Dumper=_QuotingDumper))
    return target


@dataclass(frozen=True)
class NodeSpec:
    """
    One node process: executable, params files, single parameters and remappings.

    ``inputs``: the topics an estimator subscribes (a kalman with sensors: plant/input and
    its sensor topics), made lossless by the QoS overrides of :func:`lossless`.
    """

    executable: str
    params_files: Sequence[Path] = ()
    params: dict[str, str] = field(default_factory=dict)
    remaps: dict[str, str] = field(default_factory=dict)
    outputs: Sequence[str] = ()
    stops_by_itself: bool = False
    inputs: Sequence[str] = ESTIMATOR_INPUTS

    def command(self) -> list[str]:
        """Return the command line, as ``ros2 run estimation_nodes EXE --ros-args ...`` has it."""
        cmd = [str(executable(self.executable)), '--ros-args']
        for path in self.params_files:
            cmd += ['--params-file', str(path)]
        params = self.params
        if self.executable in ESTIMATORS:
            params = {**lossless(self.inputs), **PATIENT_INPUTS, **params}
        for name, value in params.items():
            cmd += ['-p', f'{name}:={value}']
        for old, new in self.remaps.items():
            cmd += ['-r', f'{old}:={new}']
        return cmd


@dataclass
class Series:
    """Messages of one topic: stamps [ns], names and values (one row per message)."""

    stamps: list[int] = field(default_factory=list)
    names: tuple[str, ...] = ()
    rows: list[list[float]] = field(default_factory=list)

    def add(self, msg: JointState) -> None:
        """Append one message."""
        self.stamps.append(stamp_ns(msg.header.stamp))
        self.names = tuple(msg.name)
        self.rows.append(list(msg.position))

    def values(self) -> Array:
        """Values as an (N, k) array."""
        return np.array(self.rows, dtype=float).reshape(len(self.rows), -1)

    def times(self) -> Array:
        """Stamps in seconds."""
        return np.array([to_seconds(s) for s in self.stamps], dtype=float)


class Collector:
    """An in-process node on its own context that records JointState topics."""

    def __init__(self, domain_id: int, name: str = 'collector') -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, context=self.context)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self.series: dict[str, Series] = {}
        self._subscriptions: dict[str, object] = {}

    def subscribe(self, topics: Iterable[str]) -> None:
        """Start recording these topics."""
        for topic in topics:
            series = self.series.setdefault(topic, Series())
            self._subscriptions[topic] = self.node.create_subscription(
                JointState, topic, series.add, DATA_QOS)

    def wait_matched(self, topics: Iterable[str], timeout: float) -> None:
        """Spin until each topic has a publisher; RuntimeError after timeout seconds."""
        deadline = time.monotonic() + timeout
        pending = list(topics)
        while pending:
            pending = [t for t in pending
                       if self._subscriptions[t].get_publisher_count() < 1]  # type: ignore
            if time.monotonic() > deadline:
                raise RuntimeError(f'no publisher appeared on {", ".join(pending)} within '
                                   f'{timeout:g} s')
            self.executor.spin_once(timeout_sec=0.05)

    def spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Spin until done() is true or timeout seconds pass; return done()."""
        deadline = time.monotonic() + timeout
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return bool(done())

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.node.destroy_node()
        try_shutdown(context=self.context)


def _source_spec(source: NodeSpec, nodes: Sequence[NodeSpec], samples: int,
                 subscribers: int) -> NodeSpec:
    """Return the plant (or replay) command with its start condition and length."""
    params = {**source.params, 'wait_for_subscribers': str(subscribers)}
    if source.executable == 'plant':
        recorders = sum(spec.executable == 'record' for spec in nodes)
        params.update({'samples': str(samples),
                       'wait_for_state_subscribers': str(1 + recorders)})
    return NodeSpec(source.executable, source.params_files, params, source.remaps)


def _stop(processes: Sequence[subprocess.Popen[bytes]], timeout: float = 10.0) -> None:
    for proc in processes:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    for proc in processes:
        try:
            proc.wait(max(deadline - time.monotonic(), 0.1))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def run_pipeline(domain_id: int, plant: NodeSpec, nodes: Sequence[NodeSpec], samples: int,
                 log_dir: Path, timeout: float = 120.0, plant_subscribers: int | None = None,
                 progress: Callable[[int, int], None] | None = None,
                 source_topics: Sequence[str] = PLANT_TOPICS,
                 expected: Mapping[str, int] | None = None) -> dict[str, Series]:
    """
    Start ``nodes``, then ``plant`` for ``samples`` samples; return every collected topic.

    ``plant`` may also be a ``replay`` node, which publishes ``source_topics`` (the plant's
    three topics by default) and waits for its subscribers the same way. ``expected``
    gives the messages of a source topic that carries fewer than ``samples`` (a sensor of
    the plant publishing every few samples).

    Each node's ``outputs`` are collected, and so are the plant's three topics. The plant
    starts when plant/input and plant/measurement have ``plant_subscribers`` subscribers
    (default: every node and the collector) and plant/state has the collector and every
    recorder (which record it by default). Logs of each process go to log_dir.
    Raises RuntimeError, naming the log, when a process fails or the run times out.

    """
    log_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    collector = Collector(domain_id)
    processes: list[subprocess.Popen[bytes]] = []
    logs: list[Path] = []

    def start(spec: NodeSpec, tag: str) -> subprocess.Popen[bytes]:
        log = log_dir / f'{tag}.log'
        logs.append(log)
        with open(log, 'wb') as out:
            proc = subprocess.Popen(spec.command(), stdout=out, stderr=subprocess.STDOUT,
                                    env=env)
        processes.append(proc)
        return proc

    try:
        outputs = [t for spec in nodes for t in spec.outputs]
        collector.subscribe(outputs)
        for i, spec in enumerate(nodes):
            start(spec, f'{i}_{spec.executable}')
        collector.wait_matched(outputs, timeout=30.0)
        collector.subscribe(source_topics)
        count = plant_subscribers if plant_subscribers is not None else len(nodes) + 1
        plant_proc = start(_source_spec(plant, nodes, samples, count), plant.executable)

        def outputs_done() -> bool:
            return all(len(collector.series[t].stamps) >= (expected or {}).get(t, samples)
                       for t in (*source_topics, *outputs))

        deadline = time.monotonic() + timeout
        while not outputs_done():
            collector.spin_until(outputs_done, timeout=0.5)
            if progress is not None:
                progress(len(collector.series[source_topics[-1]].stamps), samples)
            failed = [(p, log) for p, log in zip(processes, logs)
                      if p.poll() not in (None, 0)]
            if failed:
                raise RuntimeError(f'{failed[0][1].stem} exited with code '
                                   f'{failed[0][0].returncode}; see {failed[0][1]}')
            if time.monotonic() > deadline:
                have = {t: len(s.stamps) for t, s in collector.series.items()}
                raise RuntimeError(f'run not complete after {timeout:g} s: {have}')
        # Still collecting while the plant finishes: an estimator's last estimates (after
        # a sensor's delayed last sample) come after the plant's last sample.
        collector.spin_until(lambda: plant_proc.poll() is not None, timeout=30.0)
        plant_proc.wait(timeout=1)
        for spec, proc, log in zip(nodes, processes, logs):
            if spec.stops_by_itself and proc.wait(timeout=60) != 0:
                raise RuntimeError(f'{log.stem} exited with code {proc.returncode}; see {log}')
        return collector.series
    finally:
        _stop(processes)
        collector.close()
