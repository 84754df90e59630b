"""Offline filters: run_kalman / run_observer against filterpy's KalmanFilter loop (tank)."""
from __future__ import annotations

import sys
import time
from typing import Any, Callable

from common import figure, save_results
from filterpy.kalman import KalmanFilter as FilterpyKF
import numpy as np

from sysid import (
    butterworth_poles,
    discrete_poles,
    first_order_plus_dead_time,
    KalmanFilter,
    LinearModel,
    LuenbergerObserver,
    make_excitation,
    run_kalman,
    run_observer,
    simulate,
)

REPS = 3
TANK_Q = np.diag([1e-4, 1e-7])
TANK_R = np.array([[0.01]])


def tank() -> LinearModel:
    return LinearModel.from_matrices([[0.0, -10.0], [0.0, 0.0]], [[0.02], [0.0]],
                                     [[1.0, 0.0]]).discretize(0.1)


def data(model: LinearModel, n: int, Q: Any, R: Any) -> tuple[np.ndarray, np.ndarray]:
    u = make_excitation('updown', dt=0.1, level=-5.0, amplitude=10.0, period=10.0).signal(n)
    sim = simulate(model, u, Q, R, seed=3)
    return np.asarray(u, dtype=float).reshape(n, -1), np.asarray(sim.y, dtype=float)


def rate(fn: Callable[[], Any], n: int, reps: int = REPS) -> list[float]:
    out = []
    for _ in range(reps):
        start = time.perf_counter()
        fn()
        out.append(n / (time.perf_counter() - start))
    return out


def filterpy_loop(model: LinearModel, u: np.ndarray, y: np.ndarray) -> None:
    kf = FilterpyKF(dim_x=model.n, dim_z=model.p, dim_u=model.m)
    kf.F, kf.B, kf.H = model.A.copy(), model.B.copy(), model.C.copy()
    kf.Q, kf.R, kf.P = TANK_Q.copy(), TANK_R.copy(), np.eye(model.n)
    out = np.empty((len(y), model.n))
    for k in range(len(y)):
        kf.update(y[k])
        out[k] = kf.x[:, 0] if kf.x.ndim == 2 else kf.x
        kf.predict(u[k])


def step_loop(model: LinearModel, u: np.ndarray, y: np.ndarray, mode: str) -> None:
    kf = KalmanFilter(model, TANK_Q, TANK_R, mode=mode)
    for k in range(len(y)):
        kf.step(u[k], y[k])


def observer_loop(model: LinearModel, poles: Any, u: np.ndarray, y: np.ndarray) -> None:
    obs = LuenbergerObserver(model, poles)
    for k in range(len(y)):
        obs.step(u[k], y[k])


def main() -> int:
    model = tank()
    n_big = 10 ** 6
    u, y = data(model, n_big, TANK_Q, TANK_R)
    poles = discrete_poles(butterworth_poles(2, 2.0), 0.1)
    n_fp, n_step = 10 ** 5, 2 * 10 ** 4
    res: dict[str, Any] = {}
    res['filterpy'] = figure(rate(lambda: filterpy_loop(model, u[:n_fp], y[:n_fp]), n_fp),
                             'samples/s', samples=n_fp)
    for mode in ('time_varying', 'steady_state'):
        res[f'step_{mode}'] = figure(
            rate(lambda: step_loop(model, u[:n_step], y[:n_step], mode), n_step, 2),
            'samples/s', samples=n_step)
        # run_kalman at 10^6 when it is fast (the schedule of a time-varying filter is a fixed
        # cost that 2*10^4 samples do not amortize); a step-by-step path is timed on 2*10^4.
        t0 = time.perf_counter()
        run_kalman(model, TANK_Q, TANK_R, u[:n_step], y[:n_step], mode=mode)
        n_run = n_big if time.perf_counter() - t0 < 0.2 else n_step  # > 10^5 samples/s
        res[f'run_kalman_{mode}'] = figure(
            rate(lambda: run_kalman(model, TANK_Q, TANK_R, u[:n_run], y[:n_run], mode=mode),
                 n_run), 'samples/s', samples=n_run)
    res['step_observer'] = figure(rate(lambda: observer_loop(model, poles, u[:n_step],
                                                             y[:n_step]), n_step, 2),
                                  'samples/s', samples=n_step)
    t0 = time.perf_counter()
    run_observer(model, poles, u[:n_step], y[:n_step])
    n_run = n_big if time.perf_counter() - t0 < 0.2 else n_step
    res['run_observer'] = figure(rate(lambda: run_observer(model, poles, u[:n_run],
                                                           y[:n_run]), n_run),
                                 'samples/s', samples=n_run)
    # The 31-state FOPDT model (30 delay states), steady state and time varying.
    fop = first_order_plus_dead_time(5.0, 2.0, 3.0, 0.1)
    n_f = 10 ** 5
    uf = make_excitation('updown', dt=0.1, level=0.0, amplitude=1.0, period=20.0).signal(n_f)
    yf = simulate(fop, uf, [[1e-4]], [[0.16]], seed=4).y
    for mode in ('time_varying', 'steady_state'):
        t0 = time.perf_counter()
        run_kalman(fop, [[1e-4]], [[0.16]], uf[:5000], yf[:5000], mode=mode)
        n_run = n_f if time.perf_counter() - t0 < 0.04 else 5000
        res[f'run_kalman_fopdt31_{mode}'] = figure(
            rate(lambda: run_kalman(fop, [[1e-4]], [[0.16]], uf[:n_run], yf[:n_run],
                                    mode=mode), n_run), 'samples/s', samples=n_run)
    save_results('offline', res)
    for key, fig in res.items():
        print(f'{key:32s} {fig["median"]:12.0f} {fig["unit"]} (N={fig["samples"]})',
              file=sys.stderr)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
