"""
The fusion session's start-up checks and its robustness: steady gains of every sensor set,
a failed update that leaves the session as it was, no re-run for an input equal to the one
held, and a long gated stream against the sequential filter written in fusion_reference.
"""
from __future__ import annotations

import numpy as np
import pytest

from fusion_reference import MS, P0, Q, SENSORS, sequential_filter, simulate, X0
from sysid.errors import ConfigError
from sysid.estimators.fusion import FusedSteps, FusionSession, Sensor
from sysid.models.statespace import LinearModel

# a tank: level and outflow; the flow meter alone does not observe the level
TANK_C = LinearModel.from_matrices(A=np.array([[0.0, -10.0], [0.0, 0.0]]),
                                   B=np.array([[0.02], [0.0]]),
                                   C=np.array([[1.0, 0.0], [0.0, 10.0]]), D=np.zeros((2, 1)))
TANK_SENSORS = [Sensor('level', (0,), np.array([[0.01]])),
                Sensor('flow', (1,), np.array([[0.0025]]))]


def continuous() -> LinearModel:
    from fusion_reference import A_C, B_C, C_ALL
    return LinearModel.from_matrices(A_C, B_C, C_ALL, np.zeros((3, 1)), np.eye(2))


def session(sink, sensors=SENSORS, **options) -> FusionSession:
    return FusionSession(continuous().discretize(0.05), Q, sensors, sink,
                         continuous=continuous(), x0=X0, P0=P0, **options)


def test_steady_state_refuses_a_sensor_set_without_a_steady_gain_at_start_up():
    with pytest.raises(ConfigError, match=r'^sensors flow: mode steady_state has no '
                                          r'stabilizing steady gain .*use mode time_varying'):
        FusionSession(TANK_C.discretize(0.05), np.diag([5e-5, 5e-8]), TANK_SENSORS,
                      FusedSteps(), continuous=TANK_C, mode='steady_state', x0=[1.0, 0.0])
    # time_varying takes the same sensors: the level sensor observes what the flow cannot
    FusionSession(TANK_C.discretize(0.05), np.diag([5e-5, 5e-8]), TANK_SENSORS,
                  FusedSteps(), continuous=TANK_C, mode='time_varying', x0=[1.0, 0.0])


def test_steady_state_has_a_gain_for_every_sensor_set_a_gate_may_leave():
    fused = session(FusedSteps(), mode='steady_state')
    assert len(fused._math._gains) == 2 ** len(SENSORS) - 1  # type: ignore[attr-defined]


def feed(fused: FusionSession, events, inputs) -> None:
    timeline = sorted([(stamp, 0, i) for i, (stamp, _) in enumerate(inputs)] +
                      [(stamp, 1, i) for i, (stamp, _, _) in enumerate(events)])
    for _, kind, i in timeline:
        if kind == 0:
            fused.add_input(inputs[i][0], [inputs[i][1]])
        else:
            fused.add_measurement(events[i][1], events[i][0], events[i][2])


@pytest.mark.parametrize('mode', ['time_varying', 'steady_state'])
def test_a_failed_update_leaves_the_session_as_it_was(mode):
    names = ('ultrasonic', 'pressure', 'flow')
    events, inputs = simulate(3.0, names, seed=4)
    events = sorted(events, key=lambda event: event[0])
    bad_at = len(events) // 2
    clean_sink, broken_sink = FusedSteps(), FusedSteps()
    clean, broken = session(clean_sink, mode=mode), session(broken_sink, mode=mode)
    first, rest = events[:bad_at], events[bad_at:]
    split = rest[0][0]
    feed(clean, first, [i for i in inputs if i[0] < split])
    feed(broken, first, [i for i in inputs if i[0] < split])
    before = broken.diagnostics()
    published = len(broken_sink.published)
    correct = broken._math.correct

    def failing(*args, **kwargs):
        raise np.linalg.LinAlgError('singular matrix')
    broken._math.correct = failing  # type: ignore[method-assign]
    stamp, name, y = rest[0]
    with pytest.raises(np.linalg.LinAlgError):
        broken.add_measurement(name, stamp + 1, y)  # one bad message, on its own stamp
    with pytest.raises(np.linalg.LinAlgError):
        broken.add_measurement(name, first[-5][0] + 1, y)  # a late one, re-running
    broken._math.correct = correct  # type: ignore[method-assign]
    assert repr(broken.diagnostics()) == repr(before)  # repr: a nan NIS mean equals itself
    assert len(broken_sink.published) == published
    feed(clean, rest, [i for i in inputs if i[0] >= split])
    feed(broken, rest, [i for i in inputs if i[0] >= split])
    a, b = clean_sink.run(clean.diagnostics()), broken_sink.run(broken.diagnostics())
    np.testing.assert_array_equal(a.stamp_ns, b.stamp_ns)
    np.testing.assert_array_equal(a.x_post, b.x_post)
    np.testing.assert_array_equal(a.P_post, b.P_post)


def test_an_input_equal_to_the_one_held_changes_nothing_and_reruns_nothing():
    events, _ = simulate(1.0, ('ultrasonic', 'flow'), seed=6)
    inputs = [(0, 0.5), (400 * MS, -0.25)]
    plain_sink, echo_sink = FusedSteps(), FusedSteps()
    plain, echo = session(plain_sink), session(echo_sink)
    feed(plain, events, inputs)
    feed(echo, events, inputs)
    reruns = echo.totals['reruns']
    echo.add_input(200 * MS + 3, [0.5])  # late, equal to the one held since 0
    echo.add_input(400 * MS, [-0.25])  # re-sent, equal
    assert echo.totals['reruns'] == reruns
    np.testing.assert_array_equal(echo.predict_to(2000 * MS)[1], plain.predict_to(2000 * MS)[1])
    # the same input history in order: the equal input does not split the prediction
    in_order_sink = FusedSteps()
    in_order = session(in_order_sink)
    feed(in_order, events, inputs[:1] + [(200 * MS + 3, 0.5)] + inputs[1:])
    np.testing.assert_array_equal(in_order_sink.run({}).x_post, echo_sink.run({}).x_post)
    # a different late input re-runs, and gives the in-order result
    echo.add_input(200 * MS + 3, [0.75])
    assert echo.totals['reruns'] == reruns + 1
    changed_sink = FusedSteps()
    feed(session(changed_sink), events, inputs[:1] + [(200 * MS + 3, 0.75)] + inputs[1:])
    np.testing.assert_allclose(echo_sink.run({}).x_post, changed_sink.run({}).x_post,
                               rtol=0, atol=1e-12)


def test_a_long_gated_stream_equals_the_sequential_filter():
    names = ('ultrasonic', 'pressure', 'flow')
    events, inputs = simulate(30.0, names, seed=9)
    sink = FusedSteps()
    fused = session(sink, gate_false_alarm=1e-6, history_length=1.0)
    feed(fused, events, inputs)
    run = sink.run(fused.diagnostics())
    assert sum(run.diagnostics[name]['gated'] for name in names) == 0  # type: ignore[misc]
    reference = sequential_filter(events, inputs, SENSORS)
    assert len(run.stamp_ns) > 800
    np.testing.assert_allclose(run.x_post, [reference[s] for s in run.stamp_ns],
                               rtol=0, atol=1e-9)


def test_forgetting_in_batches_drops_and_keeps_what_forgetting_each_stamp_does(monkeypatch):
    import sysid.estimators.fusion as fusion
    names = ('ultrasonic', 'pressure', 'flow')
    events, inputs = simulate(8.0, names, seed=12)
    rng = np.random.default_rng(13)
    delays = rng.integers(0, 1400, len(events))  # a history of 1 s: some beyond it
    timeline = sorted([(stamp, 0, i) for i, (stamp, _) in enumerate(inputs)] +
                      [(stamp + int(delays[i]) * MS, 1, i)
                       for i, (stamp, _, _) in enumerate(events)])
    runs = []
    for batch in (1, fusion.PRUNE_BATCH):
        monkeypatch.setattr(fusion, 'PRUNE_BATCH', batch)
        sink = FusedSteps()
        fused = session(sink, history_length=1.0)
        for _, kind, i in timeline:
            if kind == 0:
                fused.add_input(inputs[i][0], [inputs[i][1]])
            else:
                fused.add_measurement(events[i][1], events[i][0], events[i][2])
        runs.append((sink.run(fused.diagnostics()), fused.diagnostics()))
    (each, each_values), (batched, batched_values) = runs
    assert sum(each_values[name]['late'] for name in names) > 10  # type: ignore[misc]
    for name in names:
        for key in ('samples', 'late', 'gated'):
            assert each_values[name][key] == batched_values[name][key]
    assert each_values['']['history_stamps'] == batched_values['']['history_stamps']
    np.testing.assert_array_equal(each.stamp_ns, batched.stamp_ns)
    np.testing.assert_array_equal(each.x_post, batched.x_post)


def test_a_first_input_of_zero_is_the_zero_held_before_it():
    events, _ = simulate(0.5, ('ultrasonic',), seed=3)
    sink = FusedSteps()
    fused = session(sink, sensors=SENSORS[:1])
    feed(fused, events, [])
    before = sink.run({}).x_post
    fused.add_input(100 * MS, [0.0])  # late, but u = 0 held from the start: nothing changes
    assert fused.totals['reruns'] == 0
    np.testing.assert_array_equal(sink.run({}).x_post, before)
    fused.add_input(200 * MS, [1.0])
    assert fused.totals['reruns'] == 1
