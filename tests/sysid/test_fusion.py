"""
Several sensors, one Kalman estimate (issue 23): sysid.estimators.fusion against a sequential
Kalman filter written here with numpy alone, shuffled arrival against in-order, history bounds.
"""
from __future__ import annotations

from dataclasses import replace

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
from sysid.errors import ConfigError
from sysid.estimators.fusion import FusedSteps, FusionSession, run_fused, Sensor
from sysid.estimators.kalman import run_kalman
from sysid.models.statespace import LinearModel


def streams_of(events):
    streams: dict[str, tuple[list[int], list[np.ndarray]]] = {}
    for stamp, name, y in events:
        streams.setdefault(name, ([], []))
        streams[name][0].append(stamp)
        streams[name][1].append(y)
    return streams


def continuous() -> LinearModel:
    return LinearModel.from_matrices(A_C, B_C, C_ALL, np.zeros((3, 1)), np.eye(2))


def discrete() -> LinearModel:
    return continuous().discretize(TS)


def fused(events, inputs, sensors, **options):
    input_stamps = [s for s, _ in inputs]
    values = np.array([[v] for _, v in inputs])
    return run_fused(discrete(), Q, sensors, streams_of(events), (input_stamps, values),
                     continuous=continuous(), x0=X0, P0=P0, **options)


@pytest.mark.parametrize('names', [('ultrasonic', 'pressure'),
                                   ('ultrasonic', 'pressure', 'flow')])
def test_fused_run_equals_an_independent_sequential_filter(names):
    sensors = tuple(s for s in SENSORS if s.name in names)
    events, inputs = simulate(6.0, names)
    run = fused(events, inputs, sensors, history_length=1.0)
    reference = sequential_filter(events, inputs, sensors)
    assert list(run.stamp_ns) == sorted(reference)
    expected = np.array([reference[s] for s in run.stamp_ns])
    np.testing.assert_allclose(run.x_post, expected, rtol=0, atol=1e-9)
    # several sensors at one stamp (t = 7 ms: all of them) are one update
    assert set(run.sensors[0]) == set(names)
    assert run.diagnostics['pressure']['samples'] == 12


def arrive(session: FusionSession, events, inputs, delays_ms) -> None:
    """Feed events in the order of their arrival (stamp + delay), inputs with no delay."""
    timeline = [(stamp + delays_ms[i] * MS, 1, i) for i, (stamp, _, _) in enumerate(events)]
    timeline += [(stamp, 0, i) for i, (stamp, _) in enumerate(inputs)]
    for now, kind, i in sorted(timeline):
        if kind == 0:
            session.add_input(inputs[i][0], [inputs[i][1]])
        else:
            stamp, name, y = events[i]
            session.add_measurement(name, stamp, y, now_ns=now)


def session_of(sink, sensors, history_length):
    return FusionSession(discrete(), Q, sensors, sink, continuous=continuous(),
                         history_length=history_length, x0=X0, P0=P0)


def test_delayed_and_shuffled_arrival_equals_in_order_arrival():
    names = ('ultrasonic', 'pressure', 'flow')
    events, inputs = simulate(6.0, names, seed=5)
    in_order = fused(events, inputs, SENSORS, history_length=1.0)
    rng = np.random.default_rng(11)
    delays = [DELAY_MS[name] + int(rng.integers(0, 600)) for _, name, _ in events]
    sink = FusedSteps()
    session = session_of(sink, SENSORS, history_length=1.0)
    arrive(session, events, inputs, delays)
    shuffled = sink.run(session.diagnostics())
    np.testing.assert_array_equal(shuffled.stamp_ns, in_order.stamp_ns)
    np.testing.assert_allclose(shuffled.x_post, in_order.x_post, rtol=0, atol=1e-9)
    np.testing.assert_allclose(shuffled.P_post, in_order.P_post, rtol=0, atol=1e-9)
    totals = session.diagnostics()['']
    assert totals['reruns'] > 0 and sum(session.diagnostics()[n]['late'] for n in names) == 0
    reran = [step for step in sink.published if step.restart_ns is not None]
    assert reran and all(step.stamp_ns >= step.restart_ns for step in reran)


def test_a_measurement_older_than_the_history_is_dropped_and_counted():
    names = ('ultrasonic', 'pressure')
    events, inputs = simulate(4.0, names, seed=8)
    late_index = next(i for i, (stamp, name, _) in enumerate(events)
                      if name == 'pressure' and stamp > 2000 * MS)
    delays = [1500 if i == late_index else 0 for i in range(len(events))]
    sink = FusedSteps()
    session = session_of(sink, SENSORS[:2], history_length=1.0)
    arrive(session, events, inputs, delays)
    assert session.diagnostics()['pressure']['late'] == 1
    without = [e for i, e in enumerate(events) if i != late_index]
    expected = fused(without, inputs, SENSORS[:2], history_length=1.0)
    got = sink.run(session.diagnostics())
    np.testing.assert_allclose(got.x_post, expected.x_post, rtol=0, atol=1e-9)


def test_a_late_input_reruns_the_predictions_after_it():
    names = ('ultrasonic',)
    events, inputs = simulate(3.0, names, seed=2)
    in_order = fused(events, inputs, SENSORS[:1], history_length=1.0)
    sink = FusedSteps()
    session = session_of(sink, SENSORS[:1], history_length=1.0)
    timeline = [(stamp, 1, i) for i, (stamp, _, _) in enumerate(events)]
    timeline += [(stamp + 250 * MS, 0, i) for i, (stamp, _) in enumerate(inputs)]
    for _, kind, i in sorted(timeline):
        if kind == 0:
            session.add_input(inputs[i][0], [inputs[i][1]])
        else:
            session.add_measurement(events[i][1], events[i][0], events[i][2])
    np.testing.assert_allclose(sink.run({}).x_post, in_order.x_post, rtol=0, atol=1e-9)


def test_predict_to_now_holds_the_input_over_the_real_interval():
    events, inputs = simulate(1.0, ('ultrasonic',))
    sink = FusedSteps()
    session = session_of(sink, SENSORS[:1], history_length=1.0)
    arrive(session, events, inputs, [0] * len(events))
    last = sink.published[-1]
    stamp, x, _ = session.predict_to(last.stamp_ns + 30 * MS)
    Ad, Bd = zoh(0.030)
    np.testing.assert_allclose(x, Ad @ last.x_post + Bd[:, 0] * inputs[-1][1], atol=1e-12)
    assert stamp == last.stamp_ns + 30 * MS


def test_steady_state_single_sensor_on_the_grid_equals_the_kalman_filter():
    model = discrete()
    sensor = Sensor('all', (0, 1, 2), np.diag([0.04, 0.0004, 0.01]))
    rng = np.random.default_rng(1)
    y = rng.normal(0, 0.1, (40, 3))
    u = rng.normal(0, 1, (40, 1))
    stamps = [k * int(TS * 1e9) for k in range(40)]
    run = run_fused(model, Q, [sensor], {'all': (stamps, y)}, (stamps, u),
                    mode='steady_state', x0=X0)
    reference = run_kalman(model, Q, sensor.R, u, y, x0=X0, mode='steady_state')
    np.testing.assert_allclose(run.x_post, reference.x_post, rtol=0, atol=1e-9)


def test_grid_mode_equals_the_kalman_filter_with_all_outputs():
    model = discrete()
    sensor = Sensor('all', (0, 1, 2), np.diag([0.04, 0.0004, 0.01]))
    rng = np.random.default_rng(4)
    y = rng.normal(0, 0.1, (30, 3))
    u = rng.normal(0, 1, (30, 1))
    stamps = [k * int(TS * 1e9) for k in range(30)]
    run = run_fused(model, Q, [sensor], {'all': (stamps, y)}, (stamps, u), x0=X0, P0=P0)
    reference = run_kalman(model, Q, sensor.R, u, y, x0=X0, P0=P0)
    np.testing.assert_allclose(run.x_post, reference.x_post, rtol=0, atol=1e-9)


def test_timeouts_rejections_and_duplicates_are_counted_per_sensor():
    sink = FusedSteps()
    sensors = (Sensor('a', (0,), np.array([[0.1]]), timeout=0.5), SENSORS[1])
    session = session_of(sink, sensors, history_length=1.0)
    session.add_measurement('a', 0, [1.0])
    session.add_measurement('a', 0, [1.0])
    session.add_measurement('a', 10 * MS, [float('nan')])
    session.add_measurement('pressure', 10 * MS, [1.0, 2.0])
    assert session.check_timeouts(400 * MS) == []
    assert session.check_timeouts(600 * MS) == ['a']
    assert session.check_timeouts(900 * MS) == []  # counted once per silence
    values = session.diagnostics()
    assert (values['a']['duplicates'], values['a']['rejected'], values['a']['timeouts'],
            values['pressure']['rejected']) == (1, 1, 1, 1)


@pytest.mark.parametrize('sensor, words', [
    (Sensor('bad', (3,), np.array([[1.0]])), 'sensors.bad.outputs'),
    (Sensor('bad', (0, 0), np.eye(2)), 'sensors.bad.outputs'),
    (Sensor('bad', (0,), np.array([[-1.0]])), 'sensors.bad.R'),
    (Sensor('bad', (0, 1), np.eye(3)), 'sensors.bad.R'),
])
def test_a_wrong_sensor_is_refused_in_one_line(sensor, words):
    with pytest.raises(ConfigError, match=words) as error:
        FusionSession(discrete(), Q, [sensor], FusedSteps())
    assert '\n' not in str(error.value)


def test_a_variance_from_the_message_replaces_the_sensors_R():
    names = ('ultrasonic', 'pressure')
    events, inputs = simulate(3.0, names, seed=9)
    rng = np.random.default_rng(3)
    variances = [float(rng.uniform(0.01, 0.09)) if name == 'ultrasonic' else None
                 for _, name, _ in events]
    sensors = (replace(SENSORS[0], use_message_variance=True), SENSORS[1])
    sink = FusedSteps()
    session = session_of(sink, sensors, history_length=1.0)
    timeline = sorted([(s, 0, i) for i, (s, _) in enumerate(inputs)] +
                      [(s, 1, i) for i, (s, _, _) in enumerate(events)])
    for _, kind, i in timeline:
        if kind == 0:
            session.add_input(inputs[i][0], [inputs[i][1]])
        else:
            session.add_measurement(events[i][1], events[i][0], events[i][2], R=variances[i])
    # the reference: one sensor per message, with the message's R
    per_message = tuple(Sensor(f'm{i}', SENSORS[0].outputs, np.array([[v]]))
                        for i, v in enumerate(variances) if v is not None) + (SENSORS[1],)
    renamed = [(s, f'm{i}' if variances[i] is not None else name, y)
               for i, (s, name, y) in enumerate(events)]
    reference = sequential_filter(renamed, inputs, per_message)
    got = sink.run({})
    np.testing.assert_allclose(got.x_post, [reference[s] for s in got.stamp_ns], rtol=0,
                               atol=1e-9)
    session.add_measurement('ultrasonic', 10**10, [0.0], R=-1.0)
    session.add_measurement('ultrasonic', 10**10, [0.0], R=float('nan'))
    assert session.diagnostics()['ultrasonic']['rejected'] == 2


def test_message_variance_is_refused_in_steady_state_mode():
    sensors = (replace(SENSORS[0], use_message_variance=True),)
    with pytest.raises(ConfigError, match='sensors.ultrasonic.use_message_variance needs mode'):
        FusionSession(discrete(), Q, sensors, FusedSteps(), mode='steady_state')


def test_the_nis_of_a_shuffled_run_is_that_of_the_in_order_run():
    names = ('ultrasonic', 'pressure', 'flow')
    events, inputs = simulate(4.0, names, seed=6)
    in_order = fused(events, inputs, SENSORS, history_length=1.0)
    sink = FusedSteps()
    session = session_of(sink, SENSORS, history_length=1.0)
    rng = np.random.default_rng(12)
    arrive(session, events, inputs, [int(rng.integers(0, 500)) for _ in events])
    for name in names:
        got = session.diagnostics()[name]['nis_mean']
        assert got == pytest.approx(in_order.diagnostics[name]['nis_mean'], rel=1e-9)


def test_the_history_keeps_at_most_max_history_stamps(monkeypatch):
    import sysid.estimators.fusion as fusion
    monkeypatch.setattr(fusion, 'MAX_HISTORY', 20)
    sink = FusedSteps()
    session = session_of(sink, SENSORS[:2], history_length=3600.0)
    for k in range(100):
        session.add_measurement('ultrasonic', k * MS, [0.1])
    session.add_measurement('pressure', 90 * MS, [0.0])  # 10 stamps back: kept, re-run
    session.add_measurement('pressure', 60 * MS, [0.0])  # 40 back: beyond 20 stamps
    values = session.diagnostics()
    assert values['pressure']['late'] == 1 and values['pressure']['samples'] == 1
    assert values['']['history_stamps'] <= 20


def test_a_late_measurement_at_1_khz_with_a_long_history_reruns_quickly():
    import time
    sink = FusedSteps()
    session = session_of(sink, SENSORS[:2], history_length=3600.0)
    for k in range(5000):
        session.add_measurement('ultrasonic', k * MS, [0.1])
    started = time.perf_counter()
    session.add_measurement('pressure', 3100 * MS, [0.0])
    assert time.perf_counter() - started < 1.0
    assert session.diagnostics()['pressure']['late'] == 0


def test_the_composed_zoh_equals_the_direct_one_at_jittered_intervals():
    from sysid.estimators.fusion import IntervalZoh
    zoh_pieces = IntervalZoh(continuous())
    rng = np.random.default_rng(0)
    for interval in [1, 255, 256, 49_999_871, *rng.integers(1, 2 * 10**9, 50)]:
        A, B = zoh_pieces.at(int(interval))
        Ad, Bd = zoh(int(interval) / 1e9)
        np.testing.assert_allclose(A, Ad, rtol=0, atol=1e-13)
        np.testing.assert_allclose(B, Bd, rtol=0, atol=1e-13)


def test_values_beyond_the_models_scale_are_rejected():
    sink = FusedSteps()
    fused = session_of(sink, SENSORS[:1], history_length=1.0)
    fused.add_measurement('ultrasonic', 0, [1e200])
    fused.add_input(0, [1e200])
    values = fused.diagnostics()
    assert values['ultrasonic']['rejected'] == 1 and values['']['rejected_inputs'] == 1
    assert not sink.published


def test_steady_state_uses_one_gain_per_sensor_set_computed_once():
    from dataclasses import replace as replaced

    from sysid.design.kalman_gains import filter_gain
    model = discrete()
    sensors = SENSORS[:2]
    rng = np.random.default_rng(7)
    stamps = [k * int(TS * 1e9) for k in range(40)]
    streams = {'ultrasonic': (stamps, rng.normal(0, 0.1, (40, 1))),
               'pressure': (stamps[::10], rng.normal(0, 0.1, (4, 1)))}
    run = run_fused(model, Q, sensors, streams, mode='steady_state', x0=X0)
    # by hand: the steady filter gain of each set (rows of C, R stacked), x predicted on Ts
    gains = {}
    for rows, R in (((0,), np.diag([0.04])), ((0, 1), np.diag([0.04, 0.0004]))):
        part = replaced(model, C=model.C[list(rows)], D=model.D[list(rows)], output_names=())
        gains[rows] = filter_gain(part, Q, R)[0]
    x, expected = X0.copy(), []
    for k, stamp in enumerate(stamps):
        if k:
            x = model.A @ x
        rows = (0, 1) if k % 10 == 0 else (0,)
        y = np.array([streams['ultrasonic'][1][k, 0]] +
                     ([streams['pressure'][1][k // 10, 0]] if rows == (0, 1) else []))
        x = x + gains[rows] @ (y - model.C[list(rows)] @ x)
        expected.append(x)
    np.testing.assert_allclose(run.x_post, expected, rtol=0, atol=1e-9)
