"""
Fusion (issue 23): the kalman node with three sensors against a relay of the three topics.

Three JointState sensor topics (plant/ultrasonic, plant/pressure, plant/flow of
config/tank_fusion.yaml) and one input topic (plant/input), published by this script's
driver over Fast DDS on loopback; the node under test publishes one message per sensor
message (the fusion node its estimate, the relay the message itself), which the driver
receives. Both sides use the QoS of bench/relay_node.py (reliable, keep-all, depth 1000:
the node's subscriptions through qos_overrides). Per sample period the driver sends the
input, then the three sensors a third of the period apart: the stamps never coincide, and
the input's stamp is never behind the newest measurement (no re-run).

- Latency: each sensor at 100 Hz (300 messages/s) for LATENCY_SECONDS, publish to
  receipt of the message with its stamp, p50 and p99 over every message.
- Load: each sensor at 333.3 Hz (1 kHz in total, plus the input at 333.3 Hz) for
  LOAD_SECONDS: every sensor message sent, every message received, whether the node kept
  up (no backlog at the end), and the fusion node's diagnostics counters over the run
  (samples per sensor equal to those sent, no late, rejected, duplicate or gated message,
  no callback error; re-runs reported).

Every run is bounded in messages and time; the script holds the lock of its domain id in
the tests' lock directory (tests/conftest.py), so a test run started meanwhile takes
another domain. ``FUSION_BENCH_PROFILE=DIR`` runs the fusion nodes under cProfile
(bench/profiled_node.py) and writes DIR/kalman-PID.prof; ``FUSION_BENCH_TIMING=DIR`` times
each of their message callbacks (DIR/kalman-PID.json: seconds per message, by topic).
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field
import fcntl
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any, Iterator

from common import BENCH_DIR, figure, OUT_DIR, ROOT, ros_env, save_results
from diagnostic_msgs.msg import DiagnosticArray
from fusion_verdict import counter_growth, kept_up
import numpy as np
from rclpy.node import Node
import ros_driver as rd
from sensor_msgs.msg import JointState

from estimation_nodes.executor import CachedExecutor

REPS = 3
LATENCY_RATE = 100.0       # Hz per sensor
LATENCY_SECONDS = 3.0
LOAD_RATE = 1000.0 / 3.0   # Hz per sensor: 1 kHz in total
LOAD_SECONDS = 10.0
WARMUP_SECONDS = 1.0
#: The sensors of config/tank_fusion.yaml: name (its topic plant/NAME), output, noise std.
SENSORS = (('ultrasonic', 'level_ultrasonic', 0.1), ('pressure', 'level_pressure', 0.01),
           ('flow', 'outflow', 0.05))
SENSOR_NAMES = tuple(name for name, _, _ in SENSORS)
#: The tank at rest: level 1, no outflow disturbance, pump 0 (an equilibrium of the model).
TRUE_OUTPUT = {'level_ultrasonic': 1.0, 'level_pressure': 1.0, 'outflow': 0.0}
#: Stamps start here [ns]; each phase goes on from where the last one ended.
FIRST_STAMP_NS = 1_000_000_000


#: What the bench's params file (written at run time) sets for every fusion node, read
#: after config/tank_fusion.yaml: a ``-p`` does not override that file's kalman section
#: (seen here: ``-p mode:=steady_state`` left the node time-varying, and publish_rate 50).
FUSION_PARAMS: dict[str, Any] = {
    # The path of a sensor message alone (~/estimate_now is a timer of its own).
    'publish_rate': 0.0,
    # The tank's true state: a steady-state filter starts with its steady P, small enough
    # that a prior 1 away from the level would gate every measurement.
    'x0': [1.0, 0.0],
    'qos_overrides': {topic: {'subscription': {'reliability': 'reliable',
                                               'history': 'keep_all', 'depth': 1000}}
                      for topic in ['/plant/input'] + [f'/plant/{name}'
                                                       for name, _, _ in SENSORS]},
}
#: Steady-state: the flow meter alone (outflow = 10 d) does not observe the level, so no
#: steady gain exists for it; there the third sensor is a second level sensor.
STEADY_OUTPUTS = {'flow': 'level_ultrasonic'}


def params_file(name: str, extra: dict[str, Any]) -> Path:
    """Write the bench's params file of one fusion node (under OUT_DIR) and return it."""
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    path = OUT_DIR / f'fusion-{name}.yaml'
    path.write_text(json.dumps({'kalman': {'ros__parameters': {**FUSION_PARAMS, **extra}}},
                               indent=1))  # JSON is YAML
    return path


def _fusion_cmd(name: str, **extra: Any) -> list[str]:
    profile = os.environ.get('FUSION_BENCH_PROFILE') or os.environ.get('FUSION_BENCH_TIMING')
    program = [sys.executable, str(BENCH_DIR / 'profiled_node.py')] if profile else \
        [str(rd.LIB / 'kalman')]
    return [*program, '--ros-args', '--params-file', str(ROOT / 'config/tank_fusion.yaml'),
            '--params-file', str(params_file(name, extra))]


@dataclass(frozen=True)
class NodeSpec:
    """How to start one node under test and drive it."""

    cmd: list[str]
    topic: str                       # its output: one message per sensor message
    outputs: dict[str, str] = field(default_factory=dict)  # sensor: output, else SENSORS'
    # Periods by which each input is sent ahead of the sensors of its stamp: 1 makes an
    # input's stamp newer than every measurement sent with it, so the fusion node never
    # re-runs for it, whatever order it serves its topics in (it serves the sensors first).
    input_lead: int = 0


RELAY = [sys.executable, str(BENCH_DIR / 'fusion_relay.py')]
STEADY = {'mode': 'steady_state', **{f'sensors.{sensor}.outputs': [output]
                                     for sensor, output in STEADY_OUTPUTS.items()}}
NODES: dict[str, NodeSpec] = {
    'relay': NodeSpec(RELAY, 'relay/estimate'),
    'relay_cached': NodeSpec([*RELAY, '--cached'], 'relay/estimate'),
    'fusion_tv': NodeSpec(_fusion_cmd('fusion_tv'), 'kalman/estimate'),
    'fusion_ss': NodeSpec(_fusion_cmd('fusion_ss', **STEADY), 'kalman/estimate',
                          STEADY_OUTPUTS),
    # The same nodes with each input sent one period ahead: no re-run for an input, the
    # same work otherwise (what the re-runs cost under load).
    'fusion_tv_ahead': NodeSpec(_fusion_cmd('fusion_tv'), 'kalman/estimate', input_lead=1),
    'fusion_ss_ahead': NodeSpec(_fusion_cmd('fusion_ss', **STEADY), 'kalman/estimate',
                                STEADY_OUTPUTS, input_lead=1),
}
LABELS = {'relay': 'the relay of the three topics',
          'relay_cached': 'the relay on the nodes\' executor',
          'fusion_tv': 'kalman, three sensors, time-varying',
          'fusion_ss': 'kalman, three sensors, steady-state (the flow topic carrying a level)',
          'fusion_tv_ahead': 'kalman time-varying, each input sent one period ahead',
          'fusion_ss_ahead': 'kalman steady-state, each input sent one period ahead'}


@dataclass
class Phase:
    """Send and receipt times of one phase's sensor messages, by stamp [ns]."""

    sent: dict[int, float] = field(default_factory=dict)
    sent_per_sensor: dict[str, int] = field(default_factory=dict)
    received: dict[int, float] = field(default_factory=dict)
    messages: int = 0          # every message received: re-published estimates, a late one
    #                            of the phase before
    refused: bool = False      # a reliable keep-all history filled up: the node fell behind
    seconds: float = 0.0       # from the first send to the last

    def returned(self) -> int:
        """How many of the messages sent came back (each stamp counted once)."""
        return sum(1 for stamp in self.sent if stamp in self.received)

    def latency_ms(self) -> np.ndarray:
        return np.array([(self.received[k] - t) * 1e3 for k, t in self.sent.items()
                         if k in self.received])


def _message(names: list[str], value: float, stamp_ns: int) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.name = names
    msg.position = [value]
    return msg


class FusionDriver:
    """Publishes plant/input and the three sensor topics; listens to the node's output."""

    def __init__(self, output_topic: str, outputs: dict[str, str], input_lead: int = 0,
                 seed: int = 0) -> None:
        self.node = Node('bench_fusion_driver')
        self.input_lead = input_lead
        self.outputs = {name: outputs.get(name, output) for name, output, _ in SENSORS}
        self.u_pub = self.node.create_publisher(JointState, 'plant/input', rd.QOS)
        self.pubs = {name: self.node.create_publisher(JointState, f'plant/{name}', rd.QOS)
                     for name, _, _ in SENSORS}
        self.node.create_subscription(JointState, output_topic, self._on_output, rd.QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.topic = output_topic
        self.phase = Phase()
        self.next_stamp_ns = FIRST_STAMP_NS
        self.first_receipt: float | None = None
        self.diagnostics: tuple[int, dict[str, dict[str, str]]] | None = None
        self.rng = np.random.default_rng(seed)
        # The nodes' executor, as bench/ros_driver.py's driver (its CPU per message is
        # about half of the SingleThreadedExecutor's: more of the two cores for the node).
        self.executor = CachedExecutor()
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_output(self, msg: JointState) -> None:
        now = time.perf_counter()
        if self.first_receipt is None:
            self.first_receipt = now
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.phase.messages += 1
        self.phase.received.setdefault(stamp, now)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        statuses = {s.name: {kv.key: kv.value for kv in s.values} for s in msg.status
                    if s.name.startswith('/kalman')}
        if statuses:
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            self.diagnostics = (stamp, statuses)

    def schedule(self, rate_hz: float, samples: int) -> list[tuple[float, Any, JointState,
                                                                   str | None]]:
        """Return the events of ``samples`` periods: (send time [s], publisher, msg, sensor)."""
        period_ns = int(round(1e9 / rate_hz))
        start = self.next_stamp_ns
        events = []
        for k in range(samples):
            base = start + k * period_ns
            sent_at = max(0, k - self.input_lead) * period_ns * 1e-9
            events.append((sent_at, self.u_pub, _message(['pump'], 0.0, base), None))
            for i, (name, _, std) in enumerate(SENSORS):
                output = self.outputs[name]
                offset = i * period_ns // len(SENSORS)
                value = TRUE_OUTPUT[output] + std * float(self.rng.standard_normal())
                events.append(((k * period_ns + offset) * 1e-9, self.pubs[name],
                               _message([output], value, base + offset), name))
        self.next_stamp_ns = start + samples * period_ns
        return sorted(events, key=lambda event: event[0])  # stable: an input first

    def run(self, rate_hz: float, seconds: float, grace_s: float = 5.0) -> Phase:
        """Send each sensor at ``rate_hz`` for ``seconds``; wait for the outputs."""
        events = self.schedule(rate_hz, int(round(rate_hz * seconds)))
        self.phase = phase = Phase(sent_per_sensor={name: 0 for name, _, _ in SENSORS})
        start = time.perf_counter()
        for at, pub, msg, sensor in events:
            delay = start + at - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            sent = time.perf_counter()  # before: the answer may come before publish returns
            try:
                pub.publish(msg)
            except Exception:  # noqa: BLE001 - rclpy's RCLError: the history is full
                phase.refused = True
                break
            if sensor is not None:
                stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                phase.sent[stamp] = sent
                phase.sent_per_sensor[sensor] += 1
        phase.seconds = time.perf_counter() - start
        deadline = time.perf_counter() + grace_s
        while phase.returned() < len(phase.sent) and time.perf_counter() < deadline:
            time.sleep(0.01)
        return phase

    def diagnostics_after(self, wall_ns: int, timeout_s: float = 5.0) -> dict[str, Any] | None:
        """Return the node's first diagnostics stamped after ``wall_ns`` (system time)."""
        deadline = time.perf_counter() + timeout_s
        while time.perf_counter() < deadline:
            got = self.diagnostics
            if got is not None and got[0] > wall_ns:
                return got[1]
            time.sleep(0.05)
        return None

    def close(self) -> None:
        self.executor.shutdown()
        self.thread.join(5.0)
        self.node.destroy_node()


class NodeUnderTest:
    """The node in its own process, answering (start-up: exec to the first output)."""

    def __init__(self, name: str, timeout_s: float = 30.0) -> None:
        spec = NODES[name]
        cmd, topic = spec.cmd, spec.topic
        self.driver = FusionDriver(topic, spec.outputs, spec.input_lead)
        rd._wait_for_no_publisher(self.driver.node, topic, timeout_s)  # noqa: SLF001
        t0 = time.perf_counter()
        self.proc = subprocess.Popen(cmd, env=ros_env(), stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL, cwd=ROOT,
                                     start_new_session=True)
        while self.driver.first_receipt is None:
            if time.perf_counter() - t0 > timeout_s or self.proc.poll() is not None:
                self.stop()
                raise RuntimeError(f'{name} did not answer within {timeout_s} s')
            self.driver.run(100.0, 0.01, grace_s=0.0)  # one sample period
            time.sleep(0.01)
        self.startup_s = self.driver.first_receipt - t0
        self.qos = self._endpoint_qos(topic)
        if self.driver.node.count_publishers(topic) > 1:
            self.stop()
            raise RuntimeError(f'another process publishes {topic} in this domain')

    def _endpoint_qos(self, output_topic: str) -> dict[str, str]:
        """Return the reliability of the node's endpoints (the graph does not say history)."""
        node = self.driver.node
        found = {}
        for name, _, _ in SENSORS:
            for info in node.get_subscriptions_info_by_topic(f'/plant/{name}'):
                if info.node_name != node.get_name():
                    found[f'/plant/{name}'] = info.qos_profile.reliability.name.lower()
        for info in node.get_publishers_info_by_topic(f'/{output_topic}'):
            found[f'/{output_topic}'] = info.qos_profile.reliability.name.lower()
        return found

    def stop(self) -> None:
        rd.stop_group(self.proc, 10.0)
        self.driver.close()


def _grown(growth: dict[str, int] | None) -> str:
    """Return the counters other than samples and updates that grew, as JSON."""
    return json.dumps(growth if growth is None else {
        key: value for key, value in growth.items()
        if value and not key.endswith(('samples', 'updates'))})


def measure(name: str, rep: int) -> dict[str, Any]:
    """Start the node, warm it up, run the latency and the load phase; stop it."""
    node = NodeUnderTest(name)
    try:
        out: dict[str, Any] = {'startup_s': node.startup_s, 'qos': node.qos}
        node.driver.run(LATENCY_RATE, WARMUP_SECONDS)
        fusion = name.startswith('fusion')

        def counters() -> dict[str, Any] | None:
            return node.driver.diagnostics_after(time.time_ns()) if fusion else None
        start = counters()
        cpu = rd.cpu_s(node.proc.pid)
        phase = node.driver.run(LATENCY_RATE, LATENCY_SECONDS)
        cpu = rd.cpu_s(node.proc.pid) - cpu
        lat = phase.latency_ms()
        before = counters()
        out['latency'] = {**rd.describe(lat), 'sent': len(phase.sent),
                          'received': phase.returned(), 'refused': phase.refused,
                          'cpu_us': cpu / max(1, len(phase.sent)) * 1e6,
                          'counters': counter_growth(SENSOR_NAMES, start, before)}
        cpu = rd.cpu_s(node.proc.pid)
        phase = node.driver.run(LOAD_RATE, LOAD_SECONDS)
        cpu = rd.cpu_s(node.proc.pid) - cpu
        growth = counter_growth(SENSOR_NAMES, before, counters())
        lat = phase.latency_ms()
        tail = lat[-max(1, lat.size // 10):] if lat.size else lat
        tail_p50 = float(np.median(tail)) if tail.size else None
        out['load'] = {**rd.describe(lat), 'sent': len(phase.sent),
                       'sent_per_sensor': phase.sent_per_sensor,
                       'received': phase.returned(), 'messages': phase.messages,
                       'refused': phase.refused, 'send_seconds': phase.seconds,
                       'tail_p50_ms': tail_p50,
                       'cpu_us': cpu / max(1, len(phase.sent)) * 1e6,
                       'counters': growth,
                       'ok': kept_up(sent=len(phase.sent), returned=phase.returned(),
                                     refused=phase.refused, tail_p50_ms=tail_p50,
                                     sent_per_sensor=phase.sent_per_sensor if fusion else None,
                                     growth=growth)}
        out['load_average'] = os.getloadavg()[0]
        print(f'{name} rep {rep}: start-up {node.startup_s:.2f} s; 100 Hz each: p50 '
              f'{out["latency"]["p50"]:.3f} ms, p99 {out["latency"]["p99"]:.3f} ms, '
              f'{out["latency"]["received"]}/{out["latency"]["sent"]}; 1 kHz: '
              f'{out["load"]["received"]}/{out["load"]["sent"]} received, '
              f'p50 {out["load"]["p50"]:.3f} ms, p99 {out["load"]["p99"]:.3f} ms, '
              f'ok {out["load"]["ok"]}; counters that grew, 100 Hz '
              f'{_grown(out["latency"]["counters"])}, 1 kHz {_grown(growth)}; load average '
              f'{out["load_average"]:.2f}; QoS {node.qos}', file=sys.stderr, flush=True)
        return out
    finally:
        node.stop()


@contextmanager
def domain_lock(timeout_s: float = 120.0) -> Iterator[None]:
    """Hold the tests' lock of this domain id (tests/conftest.py), so they pick another."""
    domain = ros_env()['ROS_DOMAIN_ID']
    folder = Path(tempfile.gettempdir()) / 'estimation_nodes-test-domains'
    folder.mkdir(exist_ok=True)
    with open(folder / f'{domain}.lock', 'w') as lock:
        deadline = time.perf_counter() + timeout_s
        while True:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.perf_counter() > deadline:
                    raise RuntimeError(f'domain {domain} is held by a test run for more than '
                                       f'{timeout_s:.0f} s; set ROS_DOMAIN_ID to another id')
                time.sleep(1.0)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def code_measured() -> dict[str, Any]:
    """
    Return which code the fusion nodes ran: the commit, and the installed fusion files.

    The nodes run the installed package (make install), which may hold uncommitted work of
    the tree: the SHA-1 of each installed file tells runs of different code apart.
    """
    import hashlib

    import estimation_nodes
    import sysid
    head = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=ROOT, text=True,
                          capture_output=True, check=False).stdout.strip()
    files = {}
    for package, names in ((sysid, ('estimators/fusion.py', 'estimators/fusion_math.py')),
                           (estimation_nodes, ('fusion_node.py',))):
        folder = Path(package.__file__).parent
        for name in names:
            path = folder / name
            if path.exists():
                files[f'{package.__name__}/{name}'] = \
                    hashlib.sha1(path.read_bytes()).hexdigest()[:12]
    return {'head': head, 'installed_sha1': files}


def summarize(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Median (min-max) over the repetitions of one node."""
    out: dict[str, Any] = {'startup_s': figure([r['startup_s'] for r in runs], 's'),
                           'load_average': [r['load_average'] for r in runs]}
    for phase in ('latency', 'load'):
        for q, unit in (('p50', 'ms'), ('p99', 'ms'), ('cpu_us', 'us')):
            out[f'{phase}_{q}'] = figure([r[phase][q] for r in runs], unit)
        out[f'{phase}_lost'] = [r[phase]['sent'] - r[phase]['received'] for r in runs]
    out['load_ok'] = [r['load']['ok'] for r in runs]
    out['qos'] = runs[0]['qos']
    out['load_runs'] = [r['load'] for r in runs]
    out['latency_runs'] = [r['latency'] for r in runs]
    return out


def main() -> int:
    """Measure the nodes named on the command line (default all), REPS times interleaved."""
    names = sys.argv[1:] or list(NODES)
    os.environ.update({k: v for k, v in ros_env().items()
                       if k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID')})
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in names}
    with domain_lock():
        rd.init()
        try:
            # Interleaved: each repetition runs every node once, so a ratio compares runs
            # made within the same minute or two of the shared machine's load.
            for rep in range(REPS):
                for name in names:
                    runs[name].append(measure(name, rep))
                    time.sleep(0.3)
        finally:
            rd.shutdown()
    res = {name: summarize(r) for name, r in runs.items()}
    res['setup'] = {'latency_rate_hz': LATENCY_RATE, 'latency_seconds': LATENCY_SECONDS,
                    'load_rate_hz': LOAD_RATE, 'load_seconds': LOAD_SECONDS, 'reps': REPS,
                    'sensors': [name for name, _, _ in SENSORS], 'code': code_measured()}
    save_results('fusion', res)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
