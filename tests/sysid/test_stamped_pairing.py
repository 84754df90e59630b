"""
Estimators on real stamps, on arrays: jitter, gaps, event-driven inputs, the replay clock.

The references are written out independently (scipy.linalg.expm of the augmented matrix
for the exact ZOH at each interval, the Kalman equations by hand), so a mistake in the
pairing or in the interval models shows up as a difference well above round-off (1e-9).
"""
from __future__ import annotations

import struct
from typing import Any

import numpy as np
import pytest
import scipy.linalg

from sysid import (
    continuous_model_from_params,
    KalmanFilter,
    LinearModel,
    load_params,
    run_stamped,
    StampPairer,
    Timing,
)
from sysid.timebase import clock_for_replay, header_stamp_ns
from sysid.timebase import to_ns as s_to_ns

TS = 0.1
START = 1_765_000_000_123_456_789  # a ROS time [ns]
A = [[0.0, -10.0], [0.0, 0.0]]
B = [[0.02], [0.0]]
C = [[1.0, 0.0]]
Q = np.diag([1e-4, 1e-7])
R = np.array([[0.01]])


def _jittered_stamps(n: int, seed: int, gap: tuple[int, int] | None = None) -> list[int]:
    rng = np.random.default_rng(seed)
    stamps = [START + s_to_ns(k * TS + rng.uniform(-0.25, 0.25) * TS) for k in range(n)]
    if gap:
        del stamps[gap[0]:gap[1]]
    return stamps


def _zoh(h: float) -> tuple[np.ndarray, np.ndarray]:
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[:2, 2:] = A, B
    e = scipy.linalg.expm(aug * h)
    return e[:2, :2], e[:2, 2:]


def _reference(y_stamps: list[int], y: np.ndarray, u_stamps: list[int],
               u: np.ndarray) -> np.ndarray:
    """Kalman filter by hand: exact ZOH over each interval, Q scaled by interval / Ts."""
    Ad, Bd = _zoh(TS)
    x, P = np.zeros(2), np.eye(2)
    out = []
    prev = None
    for t, yk in zip(y_stamps, y):
        applied = [k for k, s in enumerate(u_stamps) if s <= t + s_to_ns(0.1 * TS)]
        uk = u[applied[-1]] if applied else np.zeros(1)
        if prev is not None:
            h = (t - prev[0]) * 1e-9
            Ah, Bh = _zoh(h)
            x = Ah @ prev[1] + Bh @ prev[3]
            P = Ah @ prev[2] @ Ah.T + Q * h / TS
        S = C @ P @ np.array(C).T + R
        K = P @ np.array(C).T @ np.linalg.inv(S)
        x_post = x + K @ (yk - C @ x)
        Imk = np.eye(2) - K @ C
        P_post = Imk @ P @ Imk.T + K @ R @ K.T
        out.append(x_post)
        prev = (t, x_post, P_post, uk)
    return np.array(out)


def _make() -> KalmanFilter:
    model = LinearModel.from_matrices(A, B, C).discretize(TS)
    return KalmanFilter(model, Q, R)


def test_jitter_gap_and_event_driven_input_equal_exact_discretization_per_interval() -> None:
    y_stamps = _jittered_stamps(60, seed=1, gap=(20, 23))   # one 3-sample gap
    rng = np.random.default_rng(2)
    y = rng.normal(1.0, 0.1, (len(y_stamps), 1))
    # Event-driven input: published only when it changes, at its own times.
    u_stamps = [START + s_to_ns(t) for t in (0.0, 1.234, 2.5, 4.05)]
    u = np.array([[5.0], [-5.0], [2.0], [0.0]])
    run = run_stamped(_make, Timing(TS, grid=False, input_mode='on_change'),
                      LinearModel.from_matrices(A, B, C), u_stamps, u, y_stamps, y)
    # The last measurement waits for a later input or measurement, as in the node (which
    # uses it after input_wait); offline the end of the data releases it.
    assert list(run.stamp_ns) == y_stamps
    expected = _reference(y_stamps, y, u_stamps, u)
    np.testing.assert_allclose(run.fields['x_post'], expected, rtol=0, atol=1e-9)
    assert list(run.prediction_ns) == [t + s_to_ns(TS) for t in y_stamps]


def test_regular_stamps_from_ros_time_equal_plain_steps() -> None:
    stamps = [START + s_to_ns(k * TS) for k in range(50)]
    rng = np.random.default_rng(3)
    u, y = rng.normal(0, 5, (50, 1)), rng.normal(1, 0.1, (50, 1))
    run = run_stamped(_make, Timing(TS, grid=False), LinearModel.from_matrices(A, B, C),
                      stamps, u, stamps, y)
    kf = _make()
    expected = np.array([kf.step(u[k], y[k]).x_post for k in range(50)])
    np.testing.assert_array_equal(run.fields['x_post'], expected)


def test_measurement_before_its_input_waits_for_it() -> None:
    pairer = StampPairer(Timing(TS, grid=False), inputs=1)
    assert pairer.add_measurement(START, np.array([1.0])) == []
    ready = pairer.add_input(START, np.array([3.0]))
    assert len(ready) == 1 and ready[0].u.tolist() == [3.0] and not ready[0].u_held


def _fopdt_params() -> dict[str, Any]:
    return {'Ts': TS, 'model.type': 'fopdt', 'model.T': 5.0, 'model.K': 2.0,
            'model.tau': 0.3}


def test_grid_mode_anchors_at_the_first_measurement_and_predicts_through_gaps() -> None:
    assert continuous_model_from_params(_fopdt_params()) is None
    pairer = StampPairer(Timing(TS, grid=True), inputs=1)
    stamps = _jittered_stamps(10, seed=4, gap=(4, 7))
    samples = []
    for k, t in enumerate(stamps):
        samples += pairer.add_input(t, np.array([float(k)]))
        samples += pairer.add_measurement(t, np.array([0.5]))
    assert len(samples) == 10  # the 3 missing grid samples are predicted through
    missing = [s for s in samples if s.y is None]
    assert [s.stamp_ns for s in missing] == [stamps[0] + s_to_ns(k * TS) for k in (4, 5, 6)]
    measured = [s.stamp_ns for s in samples if s.y is not None]
    assert measured == stamps  # x(k|k) keeps the measurement's own stamp
    assert samples[1].prediction_ns == stamps[0] + s_to_ns(2 * TS)


def test_grid_mode_drops_off_grid_and_late_measurements_and_restarts_on_a_jump_back() -> None:
    pairer = StampPairer(Timing(TS, grid=True, grid_tolerance=0.3), inputs=1)
    one = np.array([1.0])
    for k in range(3):
        pairer.add_input(START + s_to_ns(k * TS), one)
        pairer.add_measurement(START + s_to_ns(k * TS), one)
    assert pairer.add_measurement(START + s_to_ns(3.45 * TS), one) == []
    assert pairer.off_grid == 1
    assert pairer.add_measurement(START + s_to_ns(1 * TS), one) == []
    assert pairer.late == 1
    back = START - s_to_ns(100.0)  # the source restarted 100 s back: five samples show it
    ready = []
    for k in range(5):
        ready += pairer.add_input(back + s_to_ns(k * TS), one)
        ready += pairer.add_measurement(back + s_to_ns(k * TS), one)
    assert pairer.restarts == 1 and len(ready) == 5 and ready[0].restart
    assert [s.stamp_ns for s in ready] == [back + s_to_ns(k * TS) for k in range(5)]


def test_config_model_is_the_same_as_the_nodes(tmp_path: Any) -> None:
    path = tmp_path / 'k.yaml'
    path.write_text('kalman:\n  ros__parameters:\n    Ts: 0.1\n    model:\n'
                    '      A: [0.0, -10.0, 0.0, 0.0]\n      B: [0.02, 0.0]\n'
                    '      C: [1.0, 0.0]\n')
    model = continuous_model_from_params(load_params(path, 'kalman'))
    assert model is not None and not model.is_discrete


def test_bad_tolerance_is_refused() -> None:
    with pytest.raises(ValueError, match='input_tolerance must be in'):
        Timing(TS, grid=False, input_tolerance=0.7)


def test_replay_clock_follows_header_stamps_and_never_goes_back() -> None:
    assert clock_for_replay([5, None, 4, 9], [100, 101, 102, 103]) == [5, 5, 5, 9]
    assert clock_for_replay([None, None], [100, 101]) == [100, 101]  # no headers: log time
    cdr = bytes([0, 1, 0, 0]) + struct.pack('<iI', 1765, 5) + b'\0' * 8
    assert header_stamp_ns(cdr) == 1765 * 10**9 + 5
    big = bytes([0, 0, 0, 0]) + struct.pack('>iI', 7, 9)
    assert header_stamp_ns(big) == 7 * 10**9 + 9


def test_fit_is_the_same_for_sample_index_and_ros_time_stamps(tmp_path: Any) -> None:
    """Offline: bags from before ROS-time stamps (k*Ts from 0) and after give one fit."""
    from sysid import align_io, fit_fopdt, read_signal, simulate_fopdt, write_joint_state_bag
    rng = np.random.default_rng(5)
    n = 1500
    u = np.repeat(rng.choice([-1.0, 1.0], n // 20), 20)[:, None]
    y = simulate_fopdt(5.0, 2.0, 1.0, 0.0, u[:, 0], TS) + rng.normal(0, 0.1, n)
    fits = []
    for offset in (0.0, 1_765_432_100.0):
        t = offset + np.arange(n) * TS
        bag = write_joint_state_bag(tmp_path / f'bag{int(offset)}', {
            'plant/input': (t, ['u'], u), 'plant/measurement': (t, ['y'], y[:, None])})
        fits.append(fit_fopdt(align_io(read_signal(bag, 'plant/input'),
                                       read_signal(bag, 'plant/measurement'))))
    # Bag times are float seconds: at 1.8e9 s they resolve 2.4e-7 s, 2.4e-6 of Ts, so the
    # median dt differs in the 6th digit; the fits agree to 1e-5 relative, against a
    # standard error of about 0.4 % of T (the statistical spread is 400 times larger).
    for key in ('T', 'K', 'tau'):
        a, b = getattr(fits[0], key), getattr(fits[1], key)
        assert abs(a - b) <= 1e-5 * abs(a), (key, a, b)


def test_reset_keeping_inputs_holds_an_input_published_only_on_change() -> None:
    pairer = StampPairer(Timing(TS, grid=False, input_mode='on_change'), inputs=1)
    pairer.add_input(START, np.array([4.0]))
    pairer.add_measurement(START, np.array([1.0]))
    pairer.reset(keep_inputs=True)
    pairer.add_measurement(START + s_to_ns(TS), np.array([1.0]))
    ready = pairer.add_measurement(START + s_to_ns(2 * TS), np.array([1.0]))
    assert ready[0].u.tolist() == [4.0] and ready[0].interval_ns is None
    pairer.reset()
    pairer.add_measurement(START + s_to_ns(3 * TS), np.array([1.0]))
    ready = pairer.add_measurement(START + s_to_ns(4 * TS), np.array([1.0]))
    assert ready[0].u.tolist() == [0.0]  # inputs forgotten: zeros
