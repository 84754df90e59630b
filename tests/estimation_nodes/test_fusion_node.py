"""
The kalman node with sensors (issue 23), through real processes over DDS: two and three
sensors at 20, 2 and 7 Hz, one 0.3 s late and the rest shuffled, equal the offline fused run
and the numpy sequential filter of tests/fusion_reference.py to 1e-9; publish_rate 50 Hz on
~/estimate_now within 2 %; per-sensor diagnostics; modes ekf and ukf on the nonlinear tank,
and the observer node with sensors, equal their offline runs to 1e-9.
"""
from __future__ import annotations

import json
from pathlib import Path
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest
from sensor_msgs.msg import FluidPressure, JointState, Range, Temperature
import yaml

from estimation_nodes.conversions import joint_state
from estimation_nodes.qos import DATA_QOS
from fusion_reference import (
    A_C,
    B_C,
    C_ALL,
    DELAY_MS,
    MS,
    P0,
    Q,
    SENSORS,
    sequential_filter,
    simulate,
    TS,
    X0,
    zoh,
)
from sysid.estimators.fusion import FusedSteps, session_from_params
from sysid.io.config import load_params

from node_support import config_file, Graph, run_node

OUTPUTS = {'ultrasonic': 'y_level', 'pressure': 'y_rate', 'flow': 'y_sum'}
BASE_NS = 1_000_000_000_000  # stamps start here (any time line will do)


def params_file(folder: Path, names: tuple[str, ...], per_sensor: dict | None = None,
                **extra: object) -> Path:
    sensors = {name: {'topic': f'sensors/{name}', 'outputs': [OUTPUTS[name]],
                      'R': [float(s.R[0, 0]) for s in SENSORS if s.name == name],
                      **(per_sensor or {}).get(name, {})}
               for name in names}
    section = {
        'Ts': TS,
        'model': {'type': 'state_space', 'continuous': True, 'A': A_C.ravel().tolist(),
                  'B': B_C.ravel().tolist(), 'C': C_ALL.ravel().tolist(), 'D': [0.0] * 3,
                  'state_names': ['position', 'velocity'], 'input_names': ['force'],
                  'output_names': list(OUTPUTS.values())},
        'noise': {'Q': Q.ravel().tolist(), 'R': np.diag([0.04, 0.0004, 0.01]).ravel().tolist()},
        'x0': X0.tolist(), 'P0': P0.ravel().tolist(), 'gating': {'false_alarm': 0.0},
        'sensors': list(names), **extra}
    text = yaml.safe_dump({'kalman': {'ros__parameters': section}})
    # sensors: [...] beside sensors.NAME.*: the per-sensor keys are written flat (ROS
    # parameter names with dots; a list and a mapping under one key is not YAML).
    for name, values in sensors.items():
        for key, value in values.items():
            flow = json.dumps(value)
            text += f'    sensors.{name}.{key}: {flow}\n'
    path = folder / 'fusion.yaml'
    path.write_text(text)
    return path


def offline(path: Path, events, inputs, variances=None):
    section = load_params(path, 'kalman')
    sink = FusedSteps()
    session = session_from_params(section, sink)
    timeline = [(stamp, 0, i) for i, (stamp, _) in enumerate(inputs)]
    timeline += [(stamp, 1, i) for i, (stamp, _, _) in enumerate(events)]
    for _, kind, i in sorted(timeline):
        if kind == 0:
            session.add_input(inputs[i][0], [inputs[i][1]])
        else:
            session.add_measurement(events[i][1], events[i][0], events[i][2],
                                    R=None if variances is None else variances[i])
    return sink.run(session.diagnostics())


def shifted(events, inputs):
    return ([(BASE_NS + stamp, name, y) for stamp, name, y in events],
            [(BASE_NS + stamp, u) for stamp, u in inputs])


@pytest.mark.parametrize('names', [('ultrasonic', 'pressure'),
                                   ('ultrasonic', 'pressure', 'flow')])
def test_fusion_node_equals_offline_and_an_independent_filter(ros_domain, tmp_path, names,
                                                              figures):
    events, inputs = simulate(6.0, names, seed=21)
    path = params_file(tmp_path, names, history_length=1.0)
    graph = Graph(ros_domain, tmp_path)
    try:
        graph.collector.subscribe(['kalman/estimate'])
        graph.start('kalman', 'kalman', '--params-file', str(path))
        pubs = {name: graph.node.create_publisher(JointState, f'sensors/{name}', DATA_QOS)
                for name in names}
        pubs['input'] = graph.node.create_publisher(JointState, 'plant/input', DATA_QOS)
        graph.spin_until(lambda: all(p.get_subscription_count() for p in pubs.values()),
                         'the node subscribes to every sensor')
        graph.collector.wait_matched(['kalman/estimate'], timeout=30.0)
        graph.spin_until(lambda: graph.status('/kalman') is not None, 'first diagnostics')
        rng = np.random.default_rng(5)
        delays = [DELAY_MS[name] + int(rng.integers(0, 400)) for _, name, _ in events]
        timeline = [(stamp + delays[i] * MS, 1, i) for i, (stamp, _, _) in enumerate(events)]
        timeline += [(stamp, 0, i) for i, (stamp, _) in enumerate(inputs)]
        for _, kind, i in sorted(timeline):
            if kind == 0:
                stamp, u = inputs[i]
                pubs['input'].publish(joint_state(['force'], np.array([u]), BASE_NS + stamp))
            else:
                stamp, name, y = events[i]
                pubs[name].publish(joint_state([OUTPUTS[name]], y, BASE_NS + stamp))
            graph.spin(0.002)  # paced: the subscriptions are best-effort
        series = graph.collector.series['kalman/estimate']
        stamps = {BASE_NS + stamp for stamp, _, _ in events}
        graph.spin_until(lambda: stamps <= set(series.stamps), 'an estimate of every stamp')
        graph.spin(1.2)  # the diagnostics after the last message
        late = graph.value('/kalman: pressure', 'late')
    finally:
        graph.close()
    latest = dict(zip(series.stamps, series.values()))
    live = np.array([latest[s] for s in sorted(stamps)])
    shifted_events, shifted_inputs = shifted(events, inputs)
    expected = offline(path, shifted_events, shifted_inputs)
    assert list(expected.stamp_ns) == sorted(stamps)
    err = float(np.max(np.abs(live - expected.x_post)))
    figures.append(f'{len(names)} sensors, {len(stamps)} stamps: max |node - offline| = '
                   f'{err:.3g}')
    assert err <= 1e-9, f'max |node - offline| = {err:.3g}'
    reference = sequential_filter(events, inputs, tuple(s for s in SENSORS if s.name in names))
    independent = np.array([reference[s - BASE_NS] for s in sorted(stamps)])
    err = float(np.max(np.abs(live - independent)))
    figures.append(f'max |node - sequential filter| = {err:.3g}')
    assert err <= 1e-9, f'max |node - sequential filter| = {err:.3g}'
    assert late == '0'


def test_publish_rate_gives_the_estimate_predicted_to_now_at_50_hz(ros_domain, tmp_path,
                                                                   figures):
    names = ('ultrasonic', 'pressure', 'flow')
    path = params_file(tmp_path, names, publish_rate=50.0, input_topic='')
    graph = Graph(ros_domain, tmp_path)
    try:
        graph.collector.subscribe(['kalman/estimate', 'kalman/estimate_now'])
        graph.start('kalman', 'kalman', '--params-file', str(path))
        pubs = {name: graph.node.create_publisher(JointState, f'sensors/{name}', DATA_QOS)
                for name in names}
        graph.spin_until(lambda: all(p.get_subscription_count() for p in pubs.values()),
                         'the node subscribes to every sensor')
        graph.collector.wait_matched(['kalman/estimate', 'kalman/estimate_now'], timeout=30.0)
        # its first diagnostics show the node has matched our readers: nothing is lost
        graph.spin_until(lambda: graph.status('/kalman') is not None, 'first diagnostics')
        clock = graph.node.get_clock()
        periods = {'ultrasonic': 0.05, 'pressure': 0.5, 'flow': 1 / 7}
        due = {name: time.monotonic() for name in names}
        end = time.monotonic() + 4.0
        rng = np.random.default_rng(2)
        while time.monotonic() < end:
            for name in names:
                if time.monotonic() >= due[name]:
                    pubs[name].publish(joint_state([OUTPUTS[name]], rng.normal(0, 0.1, 1),
                                                   clock.now().nanoseconds))
                    due[name] += periods[name]
            graph.spin(0.002)
        graph.spin(0.3)
        status = graph.status('/kalman: ultrasonic')
    finally:
        graph.close()
    now = graph.collector.series['kalman/estimate_now']
    stamps = np.array(now.stamps[10:-5], dtype=np.int64)  # past the start-up
    periods = np.diff(stamps) / 1e9
    rate = 1.0 / float(np.median(periods))
    # A timer starved of the CPU for more than a period skips it (rcl does not burst to
    # catch up): on two cores shared with the other tests a few may go; the timer's own
    # rate is the median period's, and at least 95 % of the periods must be there.
    present = len(periods) / (float(np.sum(periods)) * 50.0)
    figures.append(f'~/estimate_now: {rate:.3f} Hz (median period) over {len(stamps)} '
                   f'messages, {100 * present:.1f} % of the periods published')
    assert abs(rate - 50.0) <= 1.0, f'{rate:.3f} Hz'
    assert present >= 0.95, f'{100 * present:.1f} % of the 50 Hz periods published'
    # each one the prediction to its stamp of one of the estimates before it (u = 0)
    estimates = graph.collector.series['kalman/estimate']
    fused = sorted(zip(estimates.stamps, map(tuple, estimates.values())))
    fused_stamps = [s for s, _ in fused]
    checked = 0
    for stamp, x_now in zip(now.stamps[10:-5], now.values()[10:-5]):
        at = int(np.searchsorted(fused_stamps, stamp, side='right'))
        errors = []
        for s, x in fused[max(0, at - 4):at]:
            Ad, _ = zoh((stamp - s) / 1e9)
            errors.append(float(np.max(np.abs(Ad @ np.array(x) - x_now))))
        assert errors and min(errors) <= 1e-9, (stamp, errors)
        checked += 1
    assert checked > 150
    assert status is not None and {v.key for v in status.values} >= {
        'samples', 'rate', 'last_stamp_ns', 'late', 'rejected', 'timeouts', 'nis_mean',
        'gate_nis'}


@pytest.mark.parametrize(('override', 'expected'), [
    ("sensors.ultrasonic.outputs:=['nope']", "sensors.ultrasonic.outputs: 'nope' is no model"),
    ('sensors.ultrasonic.R:=[1.0, 2.0]', 'sensors.ultrasonic.R must hold 1 variances'),
    ('sensors.ultrasonic.R:=[-1.0]', 'sensors.ultrasonic.R must be a positive definite'),
    ('mode:=nope', 'mode must be one of time_varying, steady_state, ekf, ukf with sensors'),
    ("sensors:=['a/b']", 'sensors must be distinct names'),
    ("sensors:=['pressure', 'pressure']", 'sensors must be distinct names'),
    ('sensors.flow.topic:=x', "unknown parameter 'sensors.flow.topic'"),
    ('lifecycle:=true', 'lifecycle: true is not available with sensors'),
    ('history_length:=-1.0', 'history_length'),
    ("sensors.pressure.type:=sonar", 'sensors.pressure.type must be one of joint_state'),
    ("sensors.pressure.outputs:=['y_rate', 'y_sum']", 'must name one output for type'),
])
def test_a_bad_sensor_parameter_stops_the_node_in_one_line(ros_domain, tmp_path, override,
                                                            expected):
    path = params_file(tmp_path, ('ultrasonic', 'pressure'), {'pressure': {
        'type': 'fluid_pressure', 'use_message_variance': True}})
    result = run_node('kalman', '--params-file', str(path), '-p', override, timeout=60)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and 'Traceback' not in result.stderr, result.stderr
    assert len(lines) == 1 and lines[0].startswith('kalman: error:'), lines
    assert expected in lines[0], lines[0]


def _variance_message(kind: str, value: float, variance: float, stamp: int) -> Any:
    """A FluidPressure, Temperature, Range or JointState (effort: the variance) message."""
    if kind == 'joint_state':
        msg = joint_state(['y_rate'], np.array([value]), stamp)
        msg.effort = [variance]
        return msg
    if kind == 'range':
        msg = Range(range=value, variance=variance)
    else:
        msg = FluidPressure(fluid_pressure=value, variance=variance) \
            if kind == 'fluid_pressure' else Temperature(temperature=value, variance=variance)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
    return msg


@pytest.mark.parametrize('kind', ['fluid_pressure', 'temperature', 'range', 'joint_state'])
def test_the_variance_a_message_carries_is_its_r(ros_domain, tmp_path, figures, kind):
    names = ('ultrasonic', 'pressure')
    events, inputs = simulate(4.0, names, seed=31)
    rng = np.random.default_rng(8)
    variances = [float(rng.uniform(1e-4, 1e-3)) if name == 'pressure' else None
                 for _, name, _ in events]
    if kind == 'range':  # its range and variance are float32: the offline run gets those
        events = [(s, n, y.astype(np.float32).astype(float) if n == 'pressure' else y)
                  for s, n, y in events]
        variances = [None if v is None else float(np.float32(v)) for v in variances]
    path = params_file(tmp_path, names, {'pressure': {'type': kind,
                                                      'use_message_variance': True}})
    message_type = {'fluid_pressure': FluidPressure, 'temperature': Temperature,
                    'range': Range, 'joint_state': JointState}[kind]
    graph = Graph(ros_domain, tmp_path)
    try:
        graph.collector.subscribe(['kalman/estimate'])
        graph.start('kalman', 'kalman', '--params-file', str(path))
        pubs = {'ultrasonic': graph.node.create_publisher(JointState, 'sensors/ultrasonic',
                                                          DATA_QOS),
                'pressure': graph.node.create_publisher(message_type, 'sensors/pressure',
                                                        DATA_QOS),
                'input': graph.node.create_publisher(JointState, 'plant/input', DATA_QOS)}
        graph.spin_until(lambda: all(p.get_subscription_count() for p in pubs.values()),
                         'the node subscribes to every sensor')
        graph.collector.wait_matched(['kalman/estimate'], timeout=30.0)
        # its first diagnostics show the node has matched our readers: nothing is lost
        graph.spin_until(lambda: graph.status('/kalman') is not None, 'first diagnostics')
        timeline = sorted([(s, 0, i) for i, (s, _) in enumerate(inputs)] +
                          [(s, 1, i) for i, (s, _, _) in enumerate(events)])
        for _, event, i in timeline:
            if event == 0:
                stamp, u = inputs[i]
                pubs['input'].publish(joint_state(['force'], np.array([u]), BASE_NS + stamp))
            elif events[i][1] == 'pressure':
                stamp, _, y = events[i]
                pubs['pressure'].publish(_variance_message(kind, float(y[0]), variances[i],
                                                           BASE_NS + stamp))
            else:
                stamp, name, y = events[i]
                pubs[name].publish(joint_state([OUTPUTS[name]], y, BASE_NS + stamp))
            graph.spin(0.002)
        series = graph.collector.series['kalman/estimate']
        stamps = {BASE_NS + stamp for stamp, _, _ in events}
        graph.spin_until(lambda: stamps <= set(series.stamps), 'an estimate of every stamp')
    finally:
        graph.close()
    latest = dict(zip(series.stamps, series.values()))
    live = np.array([latest[s] for s in sorted(stamps)])
    shifted_events, shifted_inputs = shifted(events, inputs)
    expected = offline(path, shifted_events, shifted_inputs, variances)
    err = float(np.max(np.abs(live - expected.x_post)))
    figures.append(f'{kind} variance as R: max |node - offline| = {err:.3g}')
    assert err <= 1e-9
    # and not the sensor's fixed R
    fixed = offline(path, shifted_events, shifted_inputs)
    assert float(np.max(np.abs(live - fixed.x_post))) > 1e-6


SENSOR_TOPICS = ('plant/ultrasonic', 'plant/pressure', 'plant/flow')


def test_the_tank_fusion_rig_plant_and_kalman(ros_domain, tmp_path, figures):
    """config/tank_fusion.yaml: the plant's three sensor topics, fused by kalman."""
    config = config_file('tank_fusion.yaml')
    graph = Graph(ros_domain, tmp_path)
    try:
        topics = [*SENSOR_TOPICS, 'plant/input', 'plant/state', 'kalman/estimate']
        graph.collector.subscribe(topics)
        graph.node.create_subscription(JointState, 'plant/measurement', lambda m: None,
                                       DATA_QOS)
        graph.node.create_subscription(JointState, 'plant/measurement', lambda m: None,
                                       DATA_QOS)
        graph.start('kalman', 'kalman', '--params-file', str(config))
        graph.spin_until(lambda: graph.status('/kalman') is not None, 'kalman diagnostics')
        graph.start('plant', 'plant', '--params-file', str(config), '-p', 'samples:=240',
                    '-p', 'real_time_factor:=4.0', '-p', 'wait_for_subscribers:=2')
        series = graph.collector.series
        graph.spin_until(lambda: len(series['plant/state'].stamps) >= 240, 'the plant run',
                         timeout=60.0)
        # The late sensor's last stamps are estimated (the collector, a late joiner, may
        # miss an early estimate: nearly all of the pressure stamps, and the last one).
        def late_pressure_used() -> bool:
            pressure = series['plant/pressure'].stamps
            estimated = set(series['kalman/estimate'].stamps)
            return bool(pressure) and pressure[-1] in estimated and \
                sum(stamp in estimated for stamp in pressure) >= 0.9 * len(pressure)
        graph.spin_until(late_pressure_used, 'the late pressure used')
        # The plant ends by itself (samples); a SIGINT during its teardown would race it.
        graph.spin_until(lambda: graph.procs['plant'].poll() is not None, 'the plant to end')
        assert graph.stop('plant') == 0, graph.log('plant')
        # silent beyond its 0.5 s timeout: counted once, and the sensor's status warns
        graph.wait_diagnostics('/kalman: ultrasonic', 'timeouts', '1')
        silent = graph.status('/kalman: ultrasonic')
        assert silent is not None and silent.level == DiagnosticStatus.WARN
        assert 'silent beyond its timeout' in silent.message
    finally:
        graph.close()
    counts = {topic: len(series[topic].stamps) for topic in SENSOR_TOPICS}
    assert counts == {'plant/ultrasonic': 240, 'plant/pressure': 24, 'plant/flow': 80}
    streams = {topic.split('/')[1]: (series[topic].stamps, series[topic].values())
               for topic in SENSOR_TOPICS}
    section = load_params(config, 'kalman')
    inputs = (series['plant/input'].stamps, series['plant/input'].values())
    expected = _fused_offline(section, streams, inputs)
    live = series['kalman/estimate']
    latest = dict(zip(live.stamps, live.values()))
    got = np.array([latest[s] for s in expected.stamp_ns])
    err = float(np.max(np.abs(got - expected.x_post)))
    figures.append(f'tank_fusion: max |node - offline| = {err:.3g} over '
                   f'{len(expected.stamp_ns)} stamps')
    assert err <= 1e-9
    truth = dict(zip(series['plant/state'].stamps, series['plant/state'].values()[:, 0]))
    rmse = {}
    truth_stamps = sorted(truth)
    for label, names in (('fused', ('ultrasonic', 'pressure', 'flow')),
                         ('ultrasonic alone', ('ultrasonic',)),
                         ('pressure alone', ('pressure',))):
        # the estimate at every sample (predicted from the last update), as a controller
        # sampling at 20 Hz gets it, in stamp order
        _, at = _fused_offline({**section, 'sensors': list(names)},
                               {n: streams[n] for n in names}, inputs, truth_stamps)
        level = at[:, 0] - np.array([truth[s] for s in truth_stamps])
        rmse[label] = float(np.sqrt(np.mean(level[len(level) // 4:] ** 2)))
    figures.append('level RMSE (last 3/4): ' + ', '.join(f'{k} {v:.4f}'
                                                         for k, v in rmse.items()))
    assert rmse['fused'] < rmse['ultrasonic alone'] and rmse['fused'] < rmse['pressure alone']


def _fused_offline(section, streams, inputs, at=None):
    """The fused run in stamp order; with ``at``, also the estimate predicted to each."""
    sink = FusedSteps()
    session = session_from_params(section, sink)
    events = [(int(t), 0, '', u) for t, u in zip(*inputs)]
    for name, (stamps, values) in streams.items():
        events += [(int(t), 1, name, y) for t, y in zip(stamps, values)]
    events += [(int(t), 2, '', None) for t in at or ()]
    predicted = []
    for stamp, kind, name, value in sorted(events, key=lambda e: e[:3]):
        if kind == 0:
            session.add_input(stamp, value)
        elif kind == 1:
            session.add_measurement(name, stamp, value)
        else:
            predicted.append(session.predict_to(stamp)[1])
    run = sink.run(session.diagnostics())
    return run if at is None else (run, np.array(predicted))


def test_a_rerun_is_marked_and_a_measurement_beyond_the_history_is_counted(ros_domain,
                                                                           tmp_path):
    names = ('ultrasonic', 'pressure')
    path = params_file(tmp_path, names, history_length=1.0, input_topic='')
    graph = Graph(ros_domain, tmp_path)
    try:
        graph.collector.subscribe(['kalman/estimate', 'kalman/rerun'])
        graph.start('kalman', 'kalman', '--params-file', str(path))
        pubs = {name: graph.node.create_publisher(JointState, f'sensors/{name}', DATA_QOS)
                for name in names}
        graph.spin_until(lambda: all(p.get_subscription_count() for p in pubs.values()),
                         'the node subscribes to every sensor')
        graph.collector.wait_matched(['kalman/estimate', 'kalman/rerun'], timeout=30.0)
        # its first diagnostics show the node has matched our readers: nothing is lost
        graph.spin_until(lambda: graph.status('/kalman') is not None, 'first diagnostics')
        for k in range(60):  # 3 s of the ultrasonic sensor alone
            pubs['ultrasonic'].publish(joint_state(['y_level'], np.array([0.1]),
                                                   BASE_NS + k * 50 * MS))
            graph.spin(0.002)
        estimates = graph.collector.series['kalman/estimate']
        # (best-effort: under load one may be lost; the checks use those that came)
        graph.spin_until(lambda: len(estimates.stamps) >= 50, 'the ultrasonic estimates')
        graph.spin(0.5)
        after = [s for s in estimates.stamps if s > BASE_NS + 2460 * MS]
        late_stamp, kept_stamp = BASE_NS + 510 * MS, BASE_NS + 2460 * MS
        pubs['pressure'].publish(joint_state(['y_rate'], np.array([0.0]), late_stamp))
        pubs['pressure'].publish(joint_state(['y_rate'], np.array([0.0]), kept_stamp))
        reruns = graph.collector.series['kalman/rerun']
        graph.spin_until(lambda: len(reruns.stamps) >= 1 + len(after), 'the re-run estimates')
        graph.wait_diagnostics('/kalman: pressure', 'late', '1')
        assert graph.value('/kalman: pressure', 'samples') == '1'
    finally:
        graph.close()
    # the re-run from the kept one's stamp re-published the estimates from there on
    assert reruns.stamps == [kept_stamp] + after
    np.testing.assert_allclose(reruns.values()[:, 1], kept_stamp / 1e9, rtol=0, atol=1e-9)
    assert kept_stamp in estimates.stamps and late_stamp not in estimates.stamps


def _write_section(folder: Path, node: str, section: dict, sensors: dict) -> Path:
    """A params file of one node section, the sensors.NAME.* keys written flat."""
    text = yaml.safe_dump({node: {'ros__parameters': section}})
    for name, values in sensors.items():
        for key, value in values.items():
            text += f'    sensors.{name}.{key}: {json.dumps(value)}\n'
    path = folder / f'{node}.yaml'
    path.write_text(text)
    return path


def _publish_shuffled(graph: Graph, pubs: dict, events, inputs, input_name: str,
                      outputs: dict[str, str], seed: int) -> None:
    """Publish inputs at their stamps and measurements late: 0.3 s for the pressure, and
    up to 0.4 s more at random (within the 1 s history)."""
    rng = np.random.default_rng(seed)
    delays = [DELAY_MS.get(name, 0) + int(rng.integers(0, 400)) for _, name, _ in events]
    timeline = [(stamp + delays[i] * MS, 1, i) for i, (stamp, _, _) in enumerate(events)]
    timeline += [(stamp, 0, i) for i, (stamp, _) in enumerate(inputs)]
    for _, kind, i in sorted(timeline):
        if kind == 0:
            stamp, u = inputs[i]
            pubs['input'].publish(joint_state([input_name], np.array([u]), BASE_NS + stamp))
        else:
            stamp, name, y = events[i]
            pubs[name].publish(joint_state([outputs[name]], y, BASE_NS + stamp))
        graph.spin(0.002)  # paced: the subscriptions are best-effort


def _run_live(ros_domain, tmp_path, node: str, path: Path, names, events, inputs,
              input_name: str, outputs: dict[str, str], seed: int):
    """Run the node on shuffled data; return the latest estimate of every stamp and the
    topics the node publishes."""
    graph = Graph(ros_domain, tmp_path)
    try:
        graph.collector.subscribe([f'{node}/estimate'])
        graph.start(node, node, '--params-file', str(path))
        pubs = {name: graph.node.create_publisher(JointState, f'sensors/{name}', DATA_QOS)
                for name in names}
        pubs['input'] = graph.node.create_publisher(JointState, 'plant/input', DATA_QOS)
        graph.spin_until(lambda: all(p.get_subscription_count() for p in pubs.values()),
                         'the node subscribes to every sensor')
        graph.collector.wait_matched([f'{node}/estimate'], timeout=30.0)
        graph.spin_until(lambda: graph.status(f'/{node}') is not None, 'first diagnostics')
        _publish_shuffled(graph, pubs, events, inputs, input_name, outputs, seed)
        series = graph.collector.series[f'{node}/estimate']
        stamps = {BASE_NS + stamp for stamp, _, _ in events}
        sent = {name: sum(n == name for _, n, _ in events) for name in names}
        # every sample taken (the diagnostics count it), then every estimate of every
        # re-run received (a reliable writer: none lost), not only a first one per stamp
        graph.spin_until(lambda: all(graph.value(f'/{node}: {name}', 'samples') == str(count)
                                     for name, count in sent.items()), 'every sample taken')
        updates = int(graph.value(f'/{node}', 'updates') or 0)
        graph.spin_until(lambda: len(series.stamps) >= updates > 0, 'every estimate')
        assert stamps <= set(series.stamps)
        topics = {name for name, _ in graph.node.get_topic_names_and_types()}
    finally:
        graph.close()
    latest = dict(zip(series.stamps, series.values()))
    return np.array([latest[s] for s in sorted(stamps)]), topics


TANK_OUTPUTS = {'ultrasonic': 'level', 'pressure': 'level'}


def _tank_events(seconds: float, seed: int):
    """Two level sensors of one tank (20 Hz noisy, 2 Hz precise) and the pump at 10 Hz."""
    rng = np.random.default_rng(seed)
    events, inputs = simulate(seconds, ('ultrasonic', 'pressure'), seed=seed)
    noise = {'ultrasonic': 0.03, 'pressure': 0.003}
    level = [(stamp, name, np.array([0.3 + 0.05 * np.sin(stamp / 1e9)
                                     + rng.normal(0.0, noise[name])]))
             for stamp, name, _ in events]
    # the pump about its equilibrium at 0.3 m (k_pump u = k_valve sqrt(h): u = 1.1)
    return level, [(stamp, 1.1 + 0.2 * u) for stamp, u in inputs]


@pytest.mark.parametrize('mode', ['ekf', 'ukf'])
def test_kalman_ekf_and_ukf_with_sensors_equal_offline(ros_domain, tmp_path, figures, mode):
    """The nonlinear tank (RK4 over each interval), a level sensor at 20 Hz and one at 2 Hz
    arriving 0.3 s late, the rest shuffled: the node equals session_from_params offline."""
    names = ('ultrasonic', 'pressure')
    events, inputs = _tank_events(4.0, seed=41)
    section = {'Ts': 0.1, 'mode': mode, 'x0': [0.25], 'P0': [0.01],
               'model': {'type': 'tank', 'substeps': 4,
                         'parameter_names': ['area', 'k_pump', 'k_valve', 'height'],
                         'parameter_values': [1.0, 0.01, 0.02, 1.0]},
               'noise': {'Q': [1e-6], 'R': [1e-3]}, 'gating': {'false_alarm': 0.0},
               'history_length': 1.0, 'sensors': list(names)}
    sensors = {'ultrasonic': {'topic': 'sensors/ultrasonic', 'outputs': ['level'],
                              'R': [9e-4]},
               'pressure': {'topic': 'sensors/pressure', 'outputs': ['level'], 'R': [9e-6]}}
    path = _write_section(tmp_path, 'kalman', section, sensors)
    live, _ = _run_live(ros_domain, tmp_path, 'kalman', path, names, events, inputs, 'pump',
                        TANK_OUTPUTS, seed=6)
    shifted_events, shifted_inputs = shifted(events, inputs)
    expected = offline(path, shifted_events, shifted_inputs)
    assert len(expected.stamp_ns) == len(live)
    err = float(np.max(np.abs(live - expected.x_post)))
    figures.append(f'kalman {mode}, tank, 2 sensors, {len(live)} stamps: max |node - '
                   f'offline| = {err:.3g}')
    assert err <= 1e-9, f'max |node - offline| = {err:.3g}'
    assert float(np.ptp(expected.x_post)) > 0.03  # the level moved: not a trivial run
    assert float(np.max(np.abs(expected.x_post[20:, 0] - 0.3))) < 0.1  # and it tracks


def _observer_file(folder: Path, names: tuple[str, ...], model: dict, outputs: dict) -> Path:
    section = {'Ts': TS, 'model': model, 'x0': X0.tolist(), 'design': 'butterworth',
               'Tr': 1.0, 'history_length': 1.0, 'sensors': list(names)}
    sensors = {name: {'topic': f'sensors/{name}', 'outputs': [outputs[name]]}
               for name in names}
    return _write_section(folder, 'observer', section, sensors)


RIG_MODEL = {'type': 'state_space', 'continuous': True, 'A': A_C.ravel().tolist(),
             'B': B_C.ravel().tolist(), 'C': C_ALL.ravel().tolist(), 'D': [0.0] * 3,
             'state_names': ['position', 'velocity'], 'input_names': ['force'],
             'output_names': list(OUTPUTS.values())}


def test_observer_with_two_sensors_equals_offline(ros_domain, tmp_path, figures):
    """The observer node with sensors: a Luenberger gain per sensor set, real intervals,
    the late pressure re-run; equal to session_from_params(observer=True) offline."""
    names = ('ultrasonic', 'pressure')
    events, inputs = simulate(5.0, names, seed=23)
    path = _observer_file(tmp_path, names, RIG_MODEL, OUTPUTS)
    live, topics = _run_live(ros_domain, tmp_path, 'observer', path, names, events, inputs,
                             'force', OUTPUTS, seed=9)
    sink = FusedSteps()
    session = session_from_params(load_params(path, 'observer'), sink, observer=True)
    timeline = sorted([(BASE_NS + s, 0, i) for i, (s, _) in enumerate(inputs)] +
                      [(BASE_NS + s, 1, i) for i, (s, _, _) in enumerate(events)])
    for stamp, kind, i in timeline:
        if kind == 0:
            session.add_input(stamp, [inputs[i][1]])
        else:
            session.add_measurement(events[i][1], stamp, events[i][2])
    expected = sink.run(session.diagnostics())
    err = float(np.max(np.abs(live - expected.x_post)))
    figures.append(f'observer, 2 sensors, {len(live)} stamps: max |node - offline| = '
                   f'{err:.3g}')
    assert err <= 1e-9, f'max |node - offline| = {err:.3g}'
    assert '/observer/estimate' in topics and '/observer/covariance' not in topics


def test_observer_refuses_an_unobservable_sensor_set_in_one_line(ros_domain, tmp_path):
    """The tank's outflow meter alone sees the disturbance, not the level: refused."""
    config = load_params(config_file('tank_fusion.yaml'), 'kalman')
    model = {key[len('model.'):]: value for key, value in config.items()
             if key.startswith('model.')}
    outputs = {'ultrasonic': 'level_ultrasonic', 'flow': 'outflow'}
    path = _observer_file(tmp_path, ('ultrasonic', 'flow'), model, outputs)
    result = run_node('observer', '--params-file', str(path), timeout=60)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and 'Traceback' not in result.stderr, result.stderr
    assert len(lines) == 1 and lines[0].startswith('observer: error: sensors flow: the '
                                                   'observer cannot place its poles'), lines


def test_observer_publish_rate_predicts_without_a_covariance(ros_domain, tmp_path):
    """The observer, sensor-only (input_topic ''), at publish_rate 50: ~/estimate_now is the
    prediction of an estimate to its stamp (u = 0), and no covariance topic exists."""
    path = _observer_file(tmp_path, ('ultrasonic',), RIG_MODEL, OUTPUTS)
    graph = Graph(ros_domain, tmp_path)
    try:
        graph.collector.subscribe(['observer/estimate', 'observer/estimate_now'])
        graph.start('observer', 'observer', '--params-file', str(path), '-p',
                    'publish_rate:=50.0', '-p', "input_topic:=''")
        pub = graph.node.create_publisher(JointState, 'sensors/ultrasonic', DATA_QOS)
        graph.spin_until(lambda: pub.get_subscription_count() > 0, 'the node subscribes')
        graph.collector.wait_matched(['observer/estimate', 'observer/estimate_now'],
                                     timeout=30.0)
        graph.spin_until(lambda: graph.status('/observer') is not None, 'first diagnostics')
        clock = graph.node.get_clock()
        now = graph.collector.series['observer/estimate_now']
        rng = np.random.default_rng(4)
        due = time.monotonic()
        while len(now.stamps) < 60:  # 20 Hz measurements until 60 predictions came
            if time.monotonic() >= due:
                pub.publish(joint_state(['y_level'], rng.normal(0, 0.1, 1),
                                        clock.now().nanoseconds))
                due += 0.05
            graph.spin(0.002)
            assert time.monotonic() < due + 30.0, 'timed out: 60 estimates now'
        topics = {name for name, _ in graph.node.get_topic_names_and_types()}
    finally:
        graph.close()
    estimates = graph.collector.series['observer/estimate']
    fused = sorted(zip(estimates.stamps, map(tuple, estimates.values())))
    fused_stamps = [s for s, _ in fused]
    checked = 0
    for stamp, x_now in zip(now.stamps[5:], now.values()[5:]):
        at = int(np.searchsorted(fused_stamps, stamp, side='right'))
        errors = [float(np.max(np.abs(zoh((stamp - s) / 1e9)[0] @ np.array(x) - x_now)))
                  for s, x in fused[max(0, at - 4):at]]
        assert errors and min(errors) <= 1e-9, (stamp, errors)
        checked += 1
    assert checked >= 50
    assert '/observer/estimate_now' in topics
    assert not {'/observer/covariance', '/observer/covariance_now'} & topics
