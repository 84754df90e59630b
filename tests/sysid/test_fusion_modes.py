"""
Fusion in modes ekf, ukf and observer (issue 23 item 2): sysid.estimators.fusion against the
one-topic filters on the Ts grid, against an EKF and an observer written here with numpy and
scipy alone over real intervals, shuffled arrival against in-order, and on a linear model
against the linear fused filter.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.signal import place_poles

from fusion_reference import A_C, B_C, C_ALL, MS, P0, Q, SENSORS, simulate, TS, X0, zoh
from sysid.errors import ConfigError
from sysid.estimators.ekf import ExtendedKalmanFilter
from sysid.estimators.fusion import (
    FusedSteps,
    FusionSession,
    run_fused,
    Sensor,
    session_from_params,
)
from sysid.estimators.ukf import UnscentedKalmanFilter
from sysid.models.nonlinear import NonlinearModel
from sysid.models.statespace import LinearModel

SUBSTEPS = 4
STATES = 2


def pendulum_f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.array([x[1], -np.sin(x[0]) - 0.5 * x[1] + u[0]])


def pendulum_f_jacobian(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.array([[0.0, 1.0], [-np.cos(x[0]), -0.5]])


def pendulum_h(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.array([x[0], x[1], np.sin(x[0]) + 0.5 * x[1] ** 2])


def pendulum_h_jacobian(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.array([[1.0, 0.0], [0.0, 1.0], [np.cos(x[0]), x[1]]])


def pendulum(continuous: bool = True) -> NonlinearModel:
    """A damped pendulum, three outputs (angle, rate, a nonlinear mix of both)."""
    if continuous:
        return NonlinearModel(pendulum_f, pendulum_h, n=2, m=1, p=3, dt=TS, continuous=True,
                              f_jacobian=pendulum_f_jacobian, h_jacobian=pendulum_h_jacobian,
                              substeps=SUBSTEPS)
    return NonlinearModel(lambda x, u: x + TS * pendulum_f(x, u), pendulum_h, n=2, m=1, p=3,
                          dt=TS, continuous=False,
                          f_jacobian=lambda x, u: np.eye(2) + TS * pendulum_f_jacobian(x, u),
                          h_jacobian=pendulum_h_jacobian)


NL_SENSORS = (Sensor('ultrasonic', (0,), np.array([[0.01]])),
              Sensor('pressure', (1,), np.array([[0.0004]])),
              Sensor('flow', (2,), np.array([[0.004]])))


def measurements(names: tuple[str, ...], seconds: float = 5.0):
    """The rig's stamps (20, 2 and 7 Hz from 7 ms) with pendulum outputs, one true run."""
    rng = np.random.default_rng(11)
    events, inputs = simulate(seconds, names)
    model = pendulum()
    out = []
    for stamp, name, _ in events:
        sensor = next(s for s in NL_SENSORS if s.name == name)
        x_true = np.array([0.4 * np.sin(stamp / 1e9), 0.4 * np.cos(stamp / 1e9)])
        y = model.output(x_true, np.zeros(1))[list(sensor.outputs)]
        out.append((stamp, name, y + rng.normal(0.0, np.sqrt(sensor.R[0, 0]), 1)))
    return out, inputs


def rk4_with_jacobian(x: np.ndarray, u: np.ndarray, seconds: float):
    """RK4 of the pendulum over ``seconds`` with steps no longer than Ts / SUBSTEPS."""
    steps = int(np.ceil(seconds * SUBSTEPS / TS - 1e-9))
    s = seconds / steps
    F = np.eye(STATES)
    for _ in range(steps):
        k1, j1 = pendulum_f(x, u), pendulum_f_jacobian(x, u)
        d1 = j1
        k2, j2 = pendulum_f(x + s / 2 * k1, u), pendulum_f_jacobian(x + s / 2 * k1, u)
        d2 = j2 @ (np.eye(STATES) + s / 2 * d1)
        k3, j3 = pendulum_f(x + s / 2 * k2, u), pendulum_f_jacobian(x + s / 2 * k2, u)
        d3 = j3 @ (np.eye(STATES) + s / 2 * d2)
        k4, j4 = pendulum_f(x + s * k3, u), pendulum_f_jacobian(x + s * k3, u)
        d4 = j4 @ (np.eye(STATES) + s * d3)
        x = x + s / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        F = (np.eye(STATES) + s / 6 * (d1 + 2 * d2 + 2 * d3 + d4)) @ F
    return x, F


def sequential_ekf(events, inputs, sensors) -> dict[int, np.ndarray]:
    """An EKF in stamp order, the sensors of one stamp stacked; x(t|t) per stamp."""
    by_name = {s.name: s for s in sensors}
    order = [s.name for s in sensors]
    stamps = sorted({stamp for stamp, _, _ in events})
    x, P, t = X0.copy(), P0.copy(), None
    out = {}
    for stamp in stamps:
        if t is not None:
            points = sorted({t, stamp} | {s for s, _ in inputs if t < s < stamp})
            for a, b in zip(points[:-1], points[1:]):
                held = [v for s, v in inputs if s <= a]
                x, F = rk4_with_jacobian(x, np.array([held[-1] if held else 0.0]), (b - a) / 1e9)
                P = F @ P @ F.T + (b - a) / (TS * 1e9) * Q
        t = stamp
        group = sorted([(order.index(n), n, y) for s, n, y in events if s == stamp])
        rows = [r for _, n, _ in group for r in by_name[n].outputs]
        R = np.diag([by_name[n].R[0, 0] for _, n, _ in group])
        y = np.concatenate([y for _, _, y in group])
        H = pendulum_h_jacobian(x, None)[rows]
        K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
        x = x + K @ (y - pendulum_h(x, None)[rows])
        P = (np.eye(STATES) - K @ H) @ P @ (np.eye(STATES) - K @ H).T + K @ R @ K.T
        out[stamp] = x.copy()
    return out


def streams_of(events):
    streams: dict[str, tuple[list[int], list[np.ndarray]]] = {}
    for stamp, name, y in events:
        streams.setdefault(name, ([], []))
        streams[name][0].append(stamp)
        streams[name][1].append(y)
    return streams


def input_stream(inputs):
    return [s for s, _ in inputs], np.array([[v] for _, v in inputs])


@pytest.mark.parametrize('mode, make', [('ekf', ExtendedKalmanFilter),
                                        ('ukf', UnscentedKalmanFilter)])
@pytest.mark.parametrize('continuous', [True, False])
def test_one_sensor_on_the_grid_equals_the_one_topic_filter(mode, make, continuous):
    model = pendulum(continuous)
    R = np.diag([0.01, 0.0004, 0.004])
    rng = np.random.default_rng(5)
    N = 80
    u = np.sin(0.3 * np.arange(N))[:, None]
    y = rng.normal(0.0, 0.1, (N, 3)) + np.array([0.2, 0.0, 0.2])
    reference = make(model, Q, R, x0=X0, P0=P0)
    steps = [reference.step(u[k], y[k]) for k in range(N)]
    stamps = [k * 50 * MS for k in range(N)]
    run = run_fused(model, Q, [Sensor('all', (0, 1, 2), R)], {'all': (stamps, y)},
                    (stamps, u), x0=X0, P0=P0, mode=mode)
    np.testing.assert_allclose(run.x_post, [s.x_post for s in steps], rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.P_post, [s.P_post for s in steps], rtol=0, atol=1e-9)


@pytest.mark.parametrize('names', [('ultrasonic', 'pressure'), ('pressure', 'flow'),
                                   ('ultrasonic', 'pressure', 'flow')])
def test_ekf_of_several_sensors_one_late_equals_an_independent_ekf(names):
    # (pressure and flow: intervals up to 143 ms, each integrated with its own substeps)
    sensors = tuple(s for s in NL_SENSORS if s.name in names)
    events, inputs = measurements(names)
    sink = FusedSteps()
    session = FusionSession(pendulum(), Q, sensors, sink, x0=X0, P0=P0, mode='ekf',
                            history_length=1.0)
    arrive(session, events, inputs, {'ultrasonic': 0, 'pressure': 300, 'flow': 20})
    run = sink.run(session.diagnostics())
    reference = sequential_ekf(events, inputs, sensors)
    assert list(run.stamp_ns) == sorted(reference)
    np.testing.assert_allclose(run.x_post, [reference[s] for s in run.stamp_ns], rtol=0,
                               atol=1e-9)
    assert set(run.sensors[0]) == set(names)  # all of them at 7 ms: one stacked update
    if 'ultrasonic' in names:  # and the pressure with it every 0.5 s
        assert sum(len(used) > 1 for used in run.sensors[1:]) >= 9
    assert session.totals['reruns'] > 0  # the late pressure was inserted, not dropped
    assert session.diagnostics()['pressure']['late'] == 0


def arrive(session: FusionSession, events, inputs, delays_ms) -> None:
    """Feed the events in the order of their arrival (stamp + delay), inputs at once."""
    timeline = [(stamp + delays_ms[name] * MS, 1, i) for i, (stamp, name, _) in
                enumerate(events)]
    timeline += [(stamp, 0, i) for i, (stamp, _) in enumerate(inputs)]
    for _, kind, i in sorted(timeline):
        if kind == 0:
            session.add_input(inputs[i][0], [inputs[i][1]])
        else:
            stamp, name, y = events[i]
            session.add_measurement(name, stamp, y)


@pytest.mark.parametrize('mode', ['ekf', 'ukf'])
def test_shuffled_within_the_history_equals_in_order_and_older_is_late(mode):
    names = ('ultrasonic', 'pressure', 'flow')
    events, inputs = measurements(names, seconds=4.0)
    in_order = run_fused(pendulum(), Q, NL_SENSORS, streams_of(events), input_stream(inputs),
                         x0=X0, P0=P0, mode=mode, history_length=0.5)
    rng = np.random.default_rng(2)
    sink = FusedSteps()
    session = FusionSession(pendulum(), Q, NL_SENSORS, sink, x0=X0, P0=P0, mode=mode,
                            history_length=0.5)
    late_ms = rng.integers(0, 400, len(events))  # at most 0.4 s back: inside the history
    timeline = sorted([(s + int(late_ms[i]) * MS, 1, i) for i, (s, _, _) in enumerate(events)]
                      + [(s, 0, i) for i, (s, _) in enumerate(inputs)])
    for _, kind, i in timeline:
        if kind == 0:
            session.add_input(inputs[i][0], [inputs[i][1]])
        else:
            session.add_measurement(events[i][1], events[i][0], events[i][2])
    shuffled = sink.run(session.diagnostics())
    np.testing.assert_array_equal(shuffled.stamp_ns, in_order.stamp_ns)
    np.testing.assert_allclose(shuffled.x_post, in_order.x_post, rtol=0, atol=1e-9)
    np.testing.assert_allclose(shuffled.P_post, in_order.P_post, rtol=0, atol=1e-9)
    assert session.totals['reruns'] > 10
    newest = max(s for s, _, _ in events)
    session.add_measurement('flow', newest - 600 * MS - 1, [0.1])  # beyond the 0.5 s history
    assert session.diagnostics()['flow']['late'] == 1
    np.testing.assert_allclose(session.predict_to(newest)[1], in_order.x_post[-1], atol=1e-12)


def linear_rig() -> tuple[LinearModel, LinearModel]:
    continuous = LinearModel.from_matrices(A_C, B_C, C_ALL, np.zeros((3, 1)), np.eye(2))
    return continuous.discretize(TS), continuous


@pytest.mark.parametrize('mode, alpha', [('ekf', None), ('ukf', 1e-3), ('ukf', 1.0)])
def test_on_a_linear_model_ekf_and_ukf_equal_the_linear_fused_filter(mode, alpha):
    names = ('ultrasonic', 'pressure', 'flow')
    events, inputs = simulate(5.0, names)
    discrete, continuous = linear_rig()
    common = dict(continuous=continuous, x0=X0, P0=P0, history_length=1.0)
    linear = run_fused(discrete, Q, SENSORS, streams_of(events), input_stream(inputs),
                       mode='time_varying', **common)
    other = run_fused(discrete, Q, SENSORS, streams_of(events), input_stream(inputs),
                      mode=mode, ukf=None if alpha is None else (alpha, 2.0, 0.0), **common)
    np.testing.assert_array_equal(other.stamp_ns, linear.stamp_ns)
    # off the grid (stamps 7 ms + k 50, 500 and 143 ms): real intervals in both. With alpha
    # 1e-3 the UKF sums sigma points with weights of size 1e6: its round-off reaches 1.6e-10
    # here (alpha 1: 2e-16), inside 1e-9 for these fixed data
    np.testing.assert_allclose(other.x_post, linear.x_post, rtol=0, atol=1e-9)
    np.testing.assert_allclose(other.P_post, linear.P_post, rtol=0, atol=1e-9)


def test_a_discrete_nonlinear_model_rejects_stamps_off_its_grid():
    sink = FusedSteps()
    session = FusionSession(pendulum(continuous=False), Q, NL_SENSORS, sink, mode='ekf')
    session.add_measurement('ultrasonic', 0, [0.1])
    session.add_measurement('ultrasonic', 70 * MS, [0.1])  # 1.4 Ts: off the grid
    session.add_measurement('ultrasonic', 100 * MS, [0.1])
    assert session.totals['off_grid'] == 1
    assert [s.stamp_ns for s in sink.published] == [0, 100 * MS]


def test_nonlinear_models_need_ekf_or_ukf_and_no_continuous_linear_model():
    with pytest.raises(ConfigError, match='mode time_varying needs a linear model'):
        FusionSession(pendulum(), Q, NL_SENSORS, FusedSteps(), mode='time_varying')
    with pytest.raises(ConfigError, match='continuous: a nonlinear model integrates'):
        FusionSession(pendulum(), Q, NL_SENSORS, FusedSteps(), mode='ekf',
                      continuous=linear_rig()[1])


# -- the observer ---------------------------------------------------------------------------
def butterworth_z(Tr: float) -> np.ndarray:
    """Butterworth poles of order 2 with response time Tr (omega = 2 / Tr), z = exp(s Ts)."""
    omega = 2.0 / Tr
    s = omega * np.array([-1 + 1j, -1 - 1j]) / np.sqrt(2.0)
    return np.exp(s * TS)


def observer_gains(A: np.ndarray, sensors, poles: np.ndarray) -> dict:
    """M = A^-1 L of every set of sensors, L placed by Ackermann (one row) or place_poles."""
    gains = {}
    names = [s.name for s in sensors]
    for mask in range(1, 2 ** len(names)):
        used = tuple(n for k, n in enumerate(names) if mask >> k & 1)
        C = C_ALL[[r for s in sensors if s.name in used for r in s.outputs]]
        if C.shape[0] == 1:
            observability = np.vstack([C, C @ A])
            coeffs = np.real(np.poly(poles))
            pA = A @ A + coeffs[1] * A + coeffs[2] * np.eye(2)
            L = pA @ np.linalg.solve(observability, np.array([[0.0], [1.0]]))
        else:
            L = place_poles(A.T, C.T, poles, method='YT').gain_matrix.T
        gains[used] = np.linalg.solve(A, L)
    return gains


def sequential_observer(events, inputs, sensors, poles) -> dict[int, np.ndarray]:
    Ad, _ = zoh(TS)
    gains = observer_gains(Ad, sensors, poles)
    order = [s.name for s in sensors]
    x, t, out = X0.copy(), None, {}
    for stamp in sorted({s for s, _, _ in events}):
        if t is not None:
            points = sorted({t, stamp} | {s for s, _ in inputs if t < s < stamp})
            for a, b in zip(points[:-1], points[1:]):
                held = [v for s, v in inputs if s <= a]
                A, B = zoh((b - a) / 1e9)
                x = A @ x + B @ np.array([held[-1] if held else 0.0])
        t = stamp
        group = sorted([(order.index(n), n, y) for s, n, y in events if s == stamp])
        used = tuple(n for _, n, _ in group)
        rows = [r for _, n, _ in group for r in sensors[order.index(n)].outputs]
        y = np.concatenate([y for _, _, y in group])
        x = x + gains[used] @ (y - C_ALL[rows] @ x)
        out[stamp] = x.copy()
    return out


@pytest.mark.parametrize('names', [('ultrasonic', 'pressure'),
                                   ('ultrasonic', 'pressure', 'flow')])
def test_fused_observer_equals_an_observer_written_here(names):
    sensors = tuple(s for s in SENSORS if s.name in names)
    events, inputs = simulate(5.0, names)
    discrete, continuous = linear_rig()
    poles = butterworth_z(Tr=1.0)
    sink = FusedSteps()
    session = FusionSession(discrete, Q, sensors, sink, continuous=continuous, x0=X0,
                            mode='observer', poles=poles, history_length=1.0)
    arrive(session, events, inputs, {'ultrasonic': 0, 'pressure': 300, 'flow': 20})
    run = sink.run(session.diagnostics())
    reference = sequential_observer(events, inputs, sensors, poles)
    assert list(run.stamp_ns) == sorted(reference)
    np.testing.assert_allclose(run.x_post, [reference[s] for s in run.stamp_ns], rtol=0,
                               atol=1e-9)
    assert run.P_post.shape == (len(run.stamp_ns), 0, 0)  # no covariance, none made up
    assert np.isnan(sink.published[-1].nis)
    stamp, x, P = session.predict_to(int(run.stamp_ns[-1]) + 30 * MS)
    assert P.shape == (0, 0) and x.shape == (2,)


def test_observer_refuses_a_sensor_set_that_does_not_observe_every_state():
    tank = LinearModel.from_matrices([[0.0, -10.0], [0.0, 0.0]], [[0.02], [0.0]],
                                     [[1.0, 0.0], [0.0, 1.0]]).discretize(TS)
    sensors = (Sensor('level', (0,), np.array([[0.01]])),
               Sensor('leak', (1,), np.array([[0.01]])))
    with pytest.raises(ConfigError, match=r'^sensors leak: the observer cannot place its '
                                          r'poles with this set of sensors alone'):
        FusionSession(tank, np.eye(2), sensors, FusedSteps(), mode='observer',
                      poles=butterworth_z(2.0))
    # the level alone observes both states: the set {level} and {level, leak} get gains
    FusionSession(tank, np.eye(2), sensors[:1], FusedSteps(), mode='observer',
                  poles=butterworth_z(2.0))


def test_observer_takes_no_gate_and_no_message_variance():
    discrete, _ = linear_rig()
    with pytest.raises(ConfigError, match='gating.false_alarm: the observer has no'):
        FusionSession(discrete, Q, SENSORS, FusedSteps(), mode='observer',
                      poles=butterworth_z(1.0), gate_false_alarm=1e-3)
    with pytest.raises(ConfigError, match='use_message_variance needs mode time_varying'):
        FusionSession(discrete, Q, (replace(SENSORS[0], use_message_variance=True),),
                      FusedSteps(), mode='observer', poles=butterworth_z(1.0))


@pytest.mark.parametrize('mode', ['ekf', 'ukf'])
def test_gate_and_message_variance_work_in_the_nonlinear_modes(mode):
    """An outlier beyond its sensor's gate is left out and counted; a message's R is used."""
    names = ('ultrasonic', 'pressure')
    events, inputs = measurements(names, seconds=3.0)
    sensors = NL_SENSORS[:2]
    outlier = next(i for i, (s, n, _) in enumerate(events) if n == 'pressure' and s > 10**9)
    spoiled = list(events)
    spoiled[outlier] = (events[outlier][0], 'pressure', events[outlier][2] + 5.0)
    gated = run_fused(pendulum(), Q, sensors, streams_of(spoiled), input_stream(inputs),
                      x0=X0, P0=P0, mode=mode, gate_false_alarm=1e-6)
    without = [e for i, e in enumerate(events) if i != outlier]
    clean = run_fused(pendulum(), Q, sensors, streams_of(without), input_stream(inputs),
                      x0=X0, P0=P0, mode=mode, gate_false_alarm=1e-6)
    assert gated.diagnostics['pressure']['gated'] == 1
    assert gated.sensors[list(gated.stamp_ns).index(events[outlier][0])] == ('ultrasonic',)
    np.testing.assert_allclose(gated.x_post, clean.x_post, rtol=0, atol=1e-9)
    # R from each message: the same as a sensor with that R, different from the fixed one
    varying = (sensors[0], replace(sensors[1], use_message_variance=True))
    sink = FusedSteps()
    session = FusionSession(pendulum(), Q, varying, sink, x0=X0, P0=P0, mode=mode)
    timeline = sorted([(s, 0, i) for i, (s, _) in enumerate(inputs)] +
                      [(s, 1, i) for i, (s, _, _) in enumerate(events)])
    for _, kind, i in timeline:
        if kind == 0:
            session.add_input(inputs[i][0], [inputs[i][1]])
        else:
            stamp, name, y = events[i]
            session.add_measurement(name, stamp, y, R=0.01 if name == 'pressure' else None)
    from_messages = sink.run({})
    larger = run_fused(pendulum(), Q, (sensors[0], replace(sensors[1], R=np.array([[0.01]]))),
                       streams_of(events), input_stream(inputs), x0=X0, P0=P0, mode=mode)
    np.testing.assert_allclose(from_messages.x_post, larger.x_post, rtol=0, atol=1e-12)
    fixed = run_fused(pendulum(), Q, sensors, streams_of(events), input_stream(inputs),
                      x0=X0, P0=P0, mode=mode)
    assert float(np.max(np.abs(from_messages.x_post - fixed.x_post))) > 1e-4


def test_observer_takes_at_most_eight_sensors():
    discrete, _ = linear_rig()
    nine = [Sensor(f's{k}', (0,), np.array([[0.01]])) for k in range(9)]
    with pytest.raises(ConfigError, match='the observer takes at most 8 sensors'):
        FusionSession(discrete, Q, nine, FusedSteps(), mode='observer',
                      poles=butterworth_z(1.0))


TANK_PARAMS = {'Ts': 0.1, 'model.type': 'tank', 'model.parameter_names': ['k_pump', 'k_valve'],
               'model.parameter_values': [0.01, 0.02], 'noise.Q': [1e-6], 'noise.R': [1e-3],
               'sensors': ['level'], 'sensors.level.outputs': ['level']}


def test_session_from_params_builds_the_nonlinear_modes_and_refuses_linear_ones_on_a_tank():
    for mode in ('ekf', 'ukf'):
        session = session_from_params({**TANK_PARAMS, 'mode': mode, 'ukf.alpha': 0.5},
                                      FusedSteps())
        assert session.mode == mode and isinstance(session.model, NonlinearModel)
    for mode in ('steady_state', 'time_varying'):
        with pytest.raises(ConfigError, match=f'^mode {mode} needs a linear model; use the '
                                              'kalman node with mode ekf or ukf'):
            session_from_params({**TANK_PARAMS, 'mode': mode}, FusedSteps())
    with pytest.raises(ConfigError, match='^the observer needs a linear model'):
        session_from_params(TANK_PARAMS, FusedSteps(), observer=True)
    with pytest.raises(ConfigError, match='ukf.alpha must be in'):
        session_from_params({**TANK_PARAMS, 'mode': 'ukf', 'ukf.alpha': 2.0}, FusedSteps())


def test_observer_params_refuse_a_sensor_r_it_would_ignore():
    params = {'Ts': TS, 'model.type': 'state_space', 'model.continuous': True,
              'model.A': A_C.ravel().tolist(), 'model.B': B_C.ravel().tolist(),
              'model.C': C_ALL.ravel().tolist(), 'model.D': [0.0] * 3, 'Tr': 1.0,
              'sensors': ['ultrasonic', 'pressure'], 'sensors.ultrasonic.outputs': ['y0'],
              'sensors.pressure.outputs': ['y1']}
    session = session_from_params(params, FusedSteps(), observer=True)
    assert session.mode == 'observer'
    with pytest.raises(ConfigError, match=r'^sensors.pressure.R: the observer weighs no noise'):
        session_from_params({**params, 'sensors.pressure.R': [0.1]}, FusedSteps(),
                            observer=True)
