"""
The fused estimate of a bag (issue 23 item 6): sysid.bag.streams reads several sensor
topics (JointState by name, FluidPressure with its variance) with integer stamps, and
sysid.estimators.fusion_bag runs the node's session on them: equal to the numpy sequential
filter of tests/fusion_reference.py and to a session fed by hand, to 1e-9; clear errors.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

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
from sysid.bag.streams import read_stamped_streams, StreamRequest
from sysid.bag.writing import BagWriter, write_joint_state_bag
from sysid.cli import main
from sysid.errors import BagError, ConfigError
from sysid.estimators.fusion import FusedSteps, session_from_params
from sysid.estimators.fusion_bag import fuse_bag, fusion_node_params, predicted_at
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

OUTPUTS = {'ultrasonic': 'y_level', 'pressure': 'y_rate', 'flow': 'y_sum'}
BASE_NS = 1_700_000_000_123_456_789  # wall-clock stamps: a float second keeps only us


def params(names: tuple[str, ...], **extra: Any) -> dict[str, Any]:
    """A kalman section with sensors, flat, as load_params returns it."""
    section: dict[str, Any] = {
        'Ts': TS, 'model.type': 'state_space', 'model.continuous': True,
        'model.A': A_C.ravel().tolist(), 'model.B': B_C.ravel().tolist(),
        'model.C': C_ALL.ravel().tolist(), 'model.D': [0.0] * 3,
        'model.state_names': ['position', 'velocity'], 'model.input_names': ['force'],
        'model.output_names': list(OUTPUTS.values()),
        'noise.Q': Q.ravel().tolist(), 'noise.R': np.diag([0.04, 0.0004, 0.01]).ravel().tolist(),
        'x0': X0.tolist(), 'P0': P0.ravel().tolist(), 'sensors': list(names)}
    for name in names:
        section[f'sensors.{name}.topic'] = f'sensors/{name}'
        section[f'sensors.{name}.outputs'] = [OUTPUTS[name]]
        section[f'sensors.{name}.R'] = [float(s.R[0, 0]) for s in SENSORS if s.name == name]
    section.update(extra)
    return section


def _stamp(writer: BagWriter, ns: int) -> Any:
    header = writer.typestore.types['std_msgs/msg/Header']
    time = writer.typestore.types['builtin_interfaces/msg/Time']
    return header(stamp=time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id='')


def _joint_state(writer: BagWriter, ns: int, names: list[str], values: Any,
                 effort: Any = ()) -> bytes:
    cls = writer.typestore.types['sensor_msgs/msg/JointState']
    msg = cls(header=_stamp(writer, ns), name=names,
              position=np.asarray(values, dtype=np.float64), velocity=np.zeros(0),
              effort=np.asarray(effort, dtype=np.float64))
    return bytes(writer.typestore.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))


def _fluid_pressure(writer: BagWriter, ns: int, value: float, variance: float) -> bytes:
    cls = writer.typestore.types['sensor_msgs/msg/FluidPressure']
    msg = cls(header=_stamp(writer, ns), fluid_pressure=value, variance=variance)
    return bytes(writer.typestore.serialize_cdr(msg, 'sensor_msgs/msg/FluidPressure'))


def write_rig_bag(path: Path, events, inputs, pressure_variances=None, delays_ms=None,
                  truth=None, chunk: int = 0) -> Path:
    """Write the rig's sensors (pressure as FluidPressure if variances are given) by arrival."""
    writer = BagWriter(path)
    typed = pressure_variances is not None
    for name in sorted({name for _, name, _ in events}):
        kind = 'sensor_msgs/msg/FluidPressure' if typed and name == 'pressure' else \
            'sensor_msgs/msg/JointState'
        writer.add_topic(f'/sensors/{name}', kind)
    writer.add_topic('/plant/input', 'sensor_msgs/msg/JointState')
    rows = []
    for i, (stamp, name, y) in enumerate(events):
        delay = (delays_ms or DELAY_MS)[name] * MS
        if typed and name == 'pressure':
            data = _fluid_pressure(writer, BASE_NS + stamp, float(y[0]), pressure_variances[i])
        else:
            data = _joint_state(writer, BASE_NS + stamp, [OUTPUTS[name]], y)
        rows.append((BASE_NS + stamp + delay, f'/sensors/{name}', data))
    rows += [(BASE_NS + stamp, '/plant/input', _joint_state(writer, BASE_NS + stamp, ['force'],
                                                             [u])) for stamp, u in inputs]
    if truth is not None:
        writer.add_topic('/plant/state', 'sensor_msgs/msg/JointState')
        rows += [(BASE_NS + stamp, '/plant/state',
                  _joint_state(writer, BASE_NS + stamp, ['position', 'velocity'], x))
                 for stamp, x in truth]
    for k, (log_ns, topic, data) in enumerate(sorted(rows, key=lambda row: row[0])):
        writer.write(topic, log_ns, data)
        if chunk and k % chunk == chunk - 1:
            writer.flush()  # closes the chunk: a bag of several chunks
    writer.close()
    return path


def by_hand(section: dict[str, Any], events, inputs, variances=None):
    """The session of the node's params fed in stamp order (inputs first at a stamp)."""
    sink = FusedSteps()
    session = session_from_params(fusion_node_params(section), sink)
    timeline = sorted([(s, 0, i) for i, (s, _) in enumerate(inputs)] +
                      [(s, 1, i) for i, (s, _, _) in enumerate(events)])
    for _, kind, i in timeline:
        if kind == 0:
            session.add_input(BASE_NS + inputs[i][0], [inputs[i][1]])
        else:
            stamp, name, y = events[i]
            R = None if variances is None or variances[i] is None else [variances[i]]
            session.add_measurement(name, BASE_NS + stamp, y, R=R)
    return sink.run(session.diagnostics())


@pytest.mark.parametrize('names', [('ultrasonic', 'pressure'),
                                   ('ultrasonic', 'pressure', 'flow')])
def test_fuse_bag_equals_the_sequential_filter(tmp_path, names, figures):
    events, inputs = simulate(6.0, names, seed=21)
    bag = write_rig_bag(tmp_path / 'bag', events, inputs)
    fused = fuse_bag(bag, params(names))
    stamps = sorted({BASE_NS + stamp for stamp, _, _ in events})
    assert list(fused.run.stamp_ns) == stamps
    reference = sequential_filter(events, inputs, tuple(s for s in SENSORS if s.name in names))
    expected = np.array([reference[s - BASE_NS] for s in stamps])
    err = float(np.max(np.abs(fused.run.x_post - expected)))
    figures.append(f'fuse_bag, {len(names)} sensors: max |bag - sequential filter| = '
                   f'{err:.3g} over {len(stamps)} stamps')
    assert err <= 1e-9
    counts = fused.run.diagnostics
    for name in names:
        assert counts[name]['samples'] == sum(n == name for _, n, _ in events)
        assert counts[name]['late'] == 0 and counts[name]['rejected'] == 0
    assert fused.inputs is not None and fused.inputs.stamp_ns.size == len(inputs)
    assert fused.truth is None and fused.rmse() is None


def test_a_fluid_pressure_variance_is_its_r_and_the_truth_gives_the_rmse(tmp_path):
    names = ('ultrasonic', 'pressure')
    events, inputs = simulate(4.0, names, seed=31)
    rng = np.random.default_rng(8)
    variances = [float(rng.uniform(1e-4, 1e-3)) if name == 'pressure' else None
                 for _, name, _ in events]
    truth = [(k * 50 * MS + 7 * MS, rng.normal(0.0, 1.0, 2)) for k in range(80)]
    bag = write_rig_bag(tmp_path / 'bag', events, inputs, variances, truth=truth)
    section = params(names, **{'sensors.pressure.type': 'fluid_pressure',
                               'sensors.pressure.use_message_variance': True})
    fused = fuse_bag(bag, section)
    expected = by_hand(section, events, inputs, variances)
    assert np.max(np.abs(fused.run.x_post - expected.x_post)) <= 1e-12
    fixed = by_hand(section, events, inputs)  # the sensor's own R differs
    assert np.max(np.abs(fused.run.x_post - fixed.x_post)) > 1e-6
    # the RMSE over the stamps the truth has, in integer ns (a float second would miss them)
    on_truth = {BASE_NS + s: x for s, x in truth}
    rows = [k for k, s in enumerate(fused.run.stamp_ns) if int(s) in on_truth]
    error = fused.run.x_post[rows] - np.array([on_truth[int(fused.run.stamp_ns[k])]
                                                for k in rows])
    np.testing.assert_allclose(fused.rmse(), np.sqrt(np.mean(error ** 2, axis=0)), rtol=1e-12)
    assert len(rows) >= 70


def test_arrival_order_drops_what_the_node_drops(tmp_path):
    names = ('ultrasonic', 'pressure')
    events, inputs = simulate(4.0, names, seed=5)
    delays = {'ultrasonic': 0, 'pressure': 1500}  # 1.5 s late: beyond a 1 s history
    bag = write_rig_bag(tmp_path / 'bag', events, inputs, delays_ms=delays)
    in_stamp_order = fuse_bag(bag, params(names))
    arrival = fuse_bag(bag, params(names), order='arrival')
    pressure = sum(name == 'pressure' for _, name, _ in events)
    assert in_stamp_order.run.diagnostics['pressure']['late'] == 0
    # the last pressure is sent at the end of the bag's sensors: some come in time
    late = arrival.run.diagnostics['pressure']['late']
    assert 0 < late <= pressure
    assert arrival.run.diagnostics['pressure']['samples'] == pressure - late
    longer = fuse_bag(bag, params(names, history_length=2.0), order='arrival')
    assert longer.run.diagnostics['pressure']['late'] == 0
    np.testing.assert_allclose(longer.run.x_post, in_stamp_order.run.x_post, rtol=0,
                               atol=1e-9)


def test_messages_a_node_rejects_are_counted_and_a_topic_without_the_name_is_refused(
        tmp_path):
    writer = BagWriter(tmp_path / 'bag')
    writer.add_topic('/sensors/ultrasonic', 'sensor_msgs/msg/JointState')
    writer.add_topic('/sensors/pressure', 'sensor_msgs/msg/JointState')
    for k in range(10):
        ns = BASE_NS + k * 50 * MS
        names = ['y_level'] if k != 4 else ['y_level', 'other']  # a node rejects that one
        writer.write('/sensors/ultrasonic', ns,
                     _joint_state(writer, ns, names, [0.1] * len(names)))
        writer.write('/sensors/pressure', ns, _joint_state(writer, ns, ['wrong'], [0.0]))
    writer.close()
    streams = read_stamped_streams(tmp_path / 'bag', {
        'u': StreamRequest('sensors/ultrasonic', ('y_level',))})
    assert streams['u'].rejected == 1 and streams['u'].stamp_ns.size == 9
    assert streams['u'].stamp_ns[0] == BASE_NS  # exact ns
    with pytest.raises(BagError) as err:
        fuse_bag(tmp_path / 'bag', params(('ultrasonic', 'pressure'), input_topic=''))
    text = str(err.value)
    assert '\n' not in text and 'sensors/pressure' in text and 'y_rate' in text and \
        'wrong' in text
    fused = fuse_bag(tmp_path / 'bag', params(('ultrasonic',), input_topic=''))
    assert fused.run.diagnostics['ultrasonic']['rejected'] == 1
    assert fused.run.diagnostics['ultrasonic']['samples'] == 9


def test_a_missing_topic_names_the_topics_of_the_bag(tmp_path):
    events, inputs = simulate(1.0, ('ultrasonic',), seed=2)
    bag = write_rig_bag(tmp_path / 'bag', events, inputs)
    with pytest.raises(BagError) as err:
        fuse_bag(bag, params(('ultrasonic', 'flow')))
    assert 'no topic sensors/flow (for flow)' in str(err.value)
    assert '/sensors/ultrasonic' in str(err.value) and '/plant/input' in str(err.value)
    with pytest.raises(BagError, match=r"no topic plant/u \(for input_topic, '' for none\)"):
        fuse_bag(bag, params(('ultrasonic',), input_topic='plant/u'))
    assert fuse_bag(bag, params(('ultrasonic',), input_topic='')).inputs is None
    with pytest.raises(ConfigError, match='order must be one of stamp, arrival'):
        fuse_bag(bag, params(('ultrasonic',)), order='random')


def test_a_damaged_bag_fuses_what_can_be_read_and_says_so(tmp_path):
    names = ('ultrasonic', 'pressure')
    events, inputs = simulate(30.0, names, seed=3)
    bag = write_rig_bag(tmp_path / 'bag', events, inputs, chunk=300)
    mcap = next(bag.glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 64] = bytes(64)  # a chunk in the middle of the file is damaged
    mcap.write_bytes(bytes(data))
    fused = fuse_bag(bag, params(names))
    assert any('is damaged' in problem for problem in fused.problems), fused.problems
    assert 0 < fused.run.stamp_ns.size < len({s for s, _, _ in events})
    data[:] = bytes(len(data) - 200) + data[-200:]  # nothing readable: one line
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError) as err:
        fuse_bag(bag, params(names))
    assert '\n' not in str(err.value)


def test_sysid_fuse_prints_the_table_and_writes_the_csv(tmp_path, capsys):
    names = ('ultrasonic', 'pressure', 'flow')
    events, inputs = simulate(3.0, names, seed=21)
    truth = [(s, np.zeros(2)) for s in sorted({s for s, _, _ in events})]
    bag = write_rig_bag(tmp_path / 'bag', events, inputs, truth=truth)
    section = params(names)
    params_file = tmp_path / 'fusion.yaml'
    flat = {key: value for key, value in section.items()}
    params_file.write_text(json.dumps({'kalman': {'ros__parameters': flat}}))
    out, plot = tmp_path / 'fused.csv', tmp_path / 'fused.png'
    assert main(['fuse', str(bag), '--params', str(params_file), '--out', str(out),
                 '--plot', str(plot)]) == 0
    text = capsys.readouterr().out
    for name in names:
        assert any(line.split()[:1] == [name] for line in text.splitlines()), text
    assert 'RMSE of the fused estimate against /plant/state' in text
    table = np.genfromtxt(out, delimiter=',', names=True, dtype=None, encoding=None)
    fused = fuse_bag(bag, section)
    assert [int(s) for s in table['stamp_ns']] == [int(s) for s in fused.run.stamp_ns]
    np.testing.assert_array_equal(table['position'], fused.run.x_post[:, 0])
    assert plot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert main(['fuse', str(bag), '--params', str(params_file), '--json']) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary['stamps'] == fused.run.stamp_ns.size
    assert summary['sensors']['ultrasonic']['samples'] == \
        sum(n == 'ultrasonic' for _, n, _ in events)
    assert summary['rmse']['position'] == pytest.approx(float(fused.rmse()[0]), rel=1e-12)
    assert main(['fuse', str(bag), '--params', str(params_file), '--skip', '-1']) == 1
    assert "--skip must be a finite number >= 0; got -1.0" in capsys.readouterr().err


def test_predicted_at_is_the_posterior_at_a_measurement_and_its_prediction_between():
    names = ('ultrasonic', 'pressure')
    events, inputs = simulate(3.0, names, seed=12)
    section = params(names)
    streams = {name: ([BASE_NS + s for s, n, _ in events if n == name],
                      [y for _, n, y in events if n == name]) for name in names}
    u = ([BASE_NS + s for s, _ in inputs], [[v] for _, v in inputs])
    at = [BASE_NS + k * 25 * MS for k in range(1, 110)]  # a 40 Hz controller
    got = predicted_at(section, streams, u, at)
    run = by_hand(section, events, inputs)
    reference = sequential_filter(events, inputs, tuple(s for s in SENSORS if s.name in names))
    checked = 0
    for row, stamp in zip(got, at):
        before = [s for s in run.stamp_ns if s <= stamp]
        if not before:
            np.testing.assert_array_equal(row, X0)  # the prior
            continue
        last = int(before[-1])
        x = reference[last - BASE_NS]
        # predicted from the last update over the inputs held in between (numpy ZOH)
        points = sorted({last, stamp} | {BASE_NS + s for s, _ in inputs if last < BASE_NS + s
                                         < stamp})
        for a, b in zip(points[:-1], points[1:]):
            held = [v for s, v in inputs if BASE_NS + s <= a]
            Ad, Bd = zoh((b - a) / 1e9)
            x = Ad @ x + Bd @ np.array([held[-1] if held else 0.0])
        assert np.max(np.abs(row - x)) <= 1e-9, (stamp, row, x)
        checked += 1
    assert checked > 100


def test_measured_states_are_the_outputs_that_measure_one_state(tmp_path):
    names = ('ultrasonic', 'pressure', 'flow')
    events, inputs = simulate(1.0, names, seed=6)
    fused = fuse_bag(write_rig_bag(tmp_path / 'bag', events, inputs), params(names))
    points = fused.measured_states()
    assert set(points) == {'ultrasonic', 'pressure'}  # flow measures x1 + x2: no one state
    t, values, state = points['pressure']
    assert state == 1 and np.array_equal(values, fused.streams['pressure'].values[:, 0])
    np.testing.assert_array_equal(t, fused.streams['pressure'].stamp_ns / 1e9)
    assert points['ultrasonic'][2] == 0


def test_a_params_file_without_sensors_fuses_its_one_topic_as_the_one_topic_filter(tmp_path):
    # config/tank.yaml: one sensor 'measurement' on plant/measurement, as the node takes it;
    # equal to the one-topic estimator's offline run (run_stamped, what that node runs)
    rng = np.random.default_rng(1)
    t = 1000.0 + np.arange(300) * 0.1
    u = np.where((np.arange(300) // 100) % 2, 5.0, -5.0)[:, None]
    y = 1.0 + rng.normal(0.0, 0.1, (300, 1))
    bag = write_joint_state_bag(tmp_path / 'bag', {'/plant/input': (t, ['pump'], u),
                                                   '/plant/measurement': (t, ['level'], y)})
    section = load_params(REPO / 'config' / 'tank.yaml', 'kalman')
    fused = fuse_bag(bag, section)
    model = model_from_params(section)
    u0, y0 = operating_point(section, model)
    streams = read_stamped_streams(bag, {'u': StreamRequest('plant/input', ('pump',)),
                                         'y': StreamRequest('plant/measurement', ('level',))})
    one_topic = run_stamped(lambda: kalman_from_params(section),
                            timing_from_params(section, model),
                            continuous_model_from_params(section),
                            streams['u'].stamp_ns.tolist(), streams['u'].values,
                            streams['y'].stamp_ns.tolist(), streams['y'].values,
                            guard_settings_from_params(section), u0, y0)
    assert list(fused.run.stamp_ns) == list(one_topic.stamp_ns)
    assert np.max(np.abs(fused.run.x_post - one_topic.fields['x_post'])) <= 1e-12
    assert list(fused.run.diagnostics) == ['measurement', '']


def _typed(writer: BagWriter, kind: str, ns: int, value: float, variance: float) -> bytes:
    cls = writer.typestore.types[f'sensor_msgs/msg/{kind}']
    field = {'Temperature': 'temperature', 'Range': 'range'}[kind]
    extra = {'variance': variance} if kind == 'Temperature' else {
        'radiation_type': 0, 'field_of_view': 0.1, 'min_range': 0.0, 'max_range': 10.0,
        'variance': variance}  # (Jazzy's Range has one; the fusion node does not take it)
    msg = cls(header=_stamp(writer, ns), **{field: value}, **extra)
    return bytes(writer.typestore.serialize_cdr(msg, f'sensor_msgs/msg/{kind}'))


@pytest.mark.parametrize('kind', ['Temperature', 'Range', 'JointState'])
def test_temperature_range_and_joint_state_effort_streams(tmp_path, kind):
    names = ('ultrasonic', 'pressure')
    events, inputs = simulate(2.0, names, seed=9)
    rng = np.random.default_rng(3)
    variances = [float(rng.uniform(1e-4, 1e-3)) if name == 'pressure' else None
                 for _, name, _ in events]
    writer = BagWriter(tmp_path / 'bag')
    writer.add_topic('/sensors/ultrasonic', 'sensor_msgs/msg/JointState')
    writer.add_topic('/sensors/pressure', f'sensor_msgs/msg/{kind}')
    writer.add_topic('/plant/input', 'sensor_msgs/msg/JointState')
    rows = [(BASE_NS + s, '/plant/input', _joint_state(writer, BASE_NS + s, ['force'], [v]))
            for s, v in inputs]
    for i, (stamp, name, y) in enumerate(events):
        ns = BASE_NS + stamp
        if name == 'ultrasonic':
            data = _joint_state(writer, ns, ['y_level'], y)
        elif kind == 'JointState':  # effort as the variance, an extra name beside
            data = _joint_state(writer, ns, ['other', 'y_rate'], [9.0, y[0]], [1.0, variances[i]])
        else:
            data = _typed(writer, kind, ns, float(y[0]), variances[i])
        rows.append((ns + DELAY_MS[name] * MS, f'/sensors/{name}', data))
    for log_ns, topic, data in sorted(rows, key=lambda row: row[0]):
        writer.write(topic, log_ns, data)
    writer.close()
    variance = kind != 'Range'
    type_name = {'Temperature': 'temperature', 'Range': 'range', 'JointState': 'joint_state'}
    section = params(names, **{'sensors.pressure.type': type_name[kind],
                               'sensors.pressure.use_message_variance': variance})
    fused = fuse_bag(tmp_path / 'bag', section)
    if kind == 'Range':  # its range is a float32
        events = [(s, n, y.astype(np.float32).astype(float) if n == 'pressure' else y)
                  for s, n, y in events]
    expected = by_hand(section, events, inputs, variances if variance else None)
    assert np.max(np.abs(fused.run.x_post - expected.x_post)) <= 1e-12
    assert fused.run.diagnostics['pressure']['samples'] == \
        sum(name == 'pressure' for _, name, _ in events)


def test_sysid_fuse_runs_the_ekf_and_the_observer(tmp_path, capsys):
    names = ('ultrasonic', 'pressure', 'flow')
    events, inputs = simulate(3.0, names, seed=21)
    bag = write_rig_bag(tmp_path / 'bag', events, inputs)
    linear = fuse_bag(bag, params(names))
    ekf = fuse_bag(bag, params(names, mode='ekf'))  # on a linear model: the same filter
    np.testing.assert_allclose(ekf.run.x_post, linear.run.x_post, rtol=0, atol=1e-9)
    section = {key: value for key, value in params(names).items()
               if not key.endswith('.R') and key not in ('noise.Q', 'noise.R', 'P0')}
    section.update({'design': 'butterworth', 'Tr': 2.0})
    path = tmp_path / 'observer.yaml'
    path.write_text(json.dumps({'observer': {'ros__parameters': section}}))
    out = tmp_path / 'observer.csv'
    assert main(['fuse', str(bag), '--params', str(path), '--observer', '--out', str(out)]) == 0
    text = capsys.readouterr().out
    assert '(observer)' in text and 'inputs: 30 on /plant/input' in text, text
    header = out.read_text().splitlines()[0]
    assert header == 'stamp_ns,t,position,velocity,sensors'  # no covariance
    observer = fuse_bag(bag, section, observer=True)
    assert observer.run.P_post.shape == (observer.run.stamp_ns.size, 0, 0)
    assert float(np.max(np.abs(observer.run.x_post - linear.run.x_post))) > 1e-3
