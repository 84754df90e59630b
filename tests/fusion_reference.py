"""
A reference for the fusion tests (issue 23): the rig (model, three sensors at 20, 2 and 7 Hz,
one of them 0.3 s late), a simulation, and a sequential Kalman filter written with numpy
alone (no sysid), the independent check of sysid.estimators.fusion and the fusion node.
"""
from __future__ import annotations

import numpy as np

from sysid.estimators.fusion import Sensor

TS = 0.05
A_C = np.array([[0.0, 1.0], [-1.0, -1.0]])
B_C = np.array([[0.0], [1.0]])
C_ALL = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
Q = 0.01 * np.eye(2)
P0 = np.diag([2.0, 0.5])
X0 = np.array([0.3, -0.2])
MS = 1_000_000
SENSORS = (Sensor('ultrasonic', (0,), np.array([[0.04]])),
           Sensor('pressure', (1,), np.array([[0.0004]])),
           Sensor('flow', (2,), np.array([[0.01]])))
RATES_MS = {'ultrasonic': 50, 'pressure': 500, 'flow': 143}  # 20, 2 and 7 Hz
DELAY_MS = {'ultrasonic': 0, 'pressure': 300, 'flow': 20}  # the pressure comes 0.3 s late


def expm(M: np.ndarray) -> np.ndarray:
    """exp(M) by scaling and squaring of the Taylor series (numpy only)."""
    squarings = max(0, int(np.ceil(np.log2(max(np.abs(M).sum(axis=1).max(), 1e-300) / 0.25))))
    scaled = M / 2.0 ** squarings
    term, out = np.eye(len(M)), np.eye(len(M))
    for k in range(1, 25):
        term = term @ scaled / k
        out = out + term
    for _ in range(squarings):
        out = out @ out
    return out


def zoh(interval: float) -> tuple[np.ndarray, np.ndarray]:
    block = np.zeros((3, 3))
    block[:2, :2], block[:2, 2:] = A_C, B_C
    E = expm(block * interval)
    return E[:2, :2], E[:2, 2:]


def sequential_filter(events: list[tuple[int, str, np.ndarray]], inputs: list[tuple[int, float]],
                      sensors: tuple[Sensor, ...]) -> dict[int, np.ndarray]:
    """An independent Kalman filter: one sensor at a time, in stamp order; x(t|t) per stamp."""
    by_name = {s.name: s for s in sensors}
    x, P, t = X0.copy(), P0.copy(), None
    out: dict[int, np.ndarray] = {}
    for stamp, name, y in sorted(events, key=lambda e: (e[0], [s.name for s in sensors]
                                                         .index(e[1]))):
        if t is not None and stamp > t:
            points = sorted({t, stamp} | {s for s, _ in inputs if t < s < stamp})
            for a, b in zip(points[:-1], points[1:]):
                u = [v for s, v in inputs if s <= a]
                u_now = np.array([u[-1] if u else 0.0])
                Ad, Bd = zoh((b - a) / 1e9)
                x = Ad @ x + Bd @ u_now
                P = Ad @ P @ Ad.T + (b - a) / (TS * 1e9) * Q
        t = stamp
        sensor = by_name[name]
        C = C_ALL[list(sensor.outputs)]
        K = P @ C.T @ np.linalg.inv(C @ P @ C.T + sensor.R)
        x = x + K @ (y - C @ x)
        P = (np.eye(2) - K @ C) @ P
        out[stamp] = x.copy()
    return out


def simulate(seconds: float, names: tuple[str, ...], seed: int = 3):
    """Stamped measurements of each sensor and inputs held at 10 Hz, from one true run."""
    rng = np.random.default_rng(seed)
    inputs = [(k * 100 * MS, float(np.sin(0.7 * k))) for k in range(int(seconds * 10))]
    fine_ms = 1
    x, truth = np.zeros(2), {}
    Ad, Bd = zoh(fine_ms / 1000)
    for k in range(int(seconds * 1000)):
        truth[k] = x.copy()
        u = inputs[min(k // 100, len(inputs) - 1)][1]
        x = Ad @ x + Bd[:, 0] * u + rng.normal(0, 0.002, 2)
    events = []
    for name in names:
        sensor = next(s for s in SENSORS if s.name == name)
        for t_ms in range(7, int(seconds * 1000), RATES_MS[name]):
            C = C_ALL[list(sensor.outputs)]
            y = C @ truth[t_ms] + rng.normal(0, np.sqrt(sensor.R[0, 0]), 1)
            events.append((t_ms * MS, name, y))
    return events, inputs


