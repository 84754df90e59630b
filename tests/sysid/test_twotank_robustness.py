"""
Robustness on simulated two-tank data, the kind of real process the toolbox will face.

Plant: upper tank level h1, lower tank level h2 [cm], area 15 cm^2, pump inflow 0.57 u
(u the pump voltage), square-root outflows 0.9 sqrt(h1) and 0.75 sqrt(h2), the upper tank
overflowing at 15 cm (saturation); integrated with 40 Euler steps per sample, Ts = 4 s.
Sensor: y = 1 V + 0.2 V/cm h2 plus white noise of 0.02 V. Input: a random binary signal
5 +/- 1.5 V with 60 s bits (seed 3). Estimation on samples 0..999, validation on
1000..1999 (noise seed 1). Score: RMS of the free-run simulation error over the validation
record, initial state estimated, as the real data will be judged. The validation output
has a standard deviation of 0.35 V; a linear model cannot follow the square roots and the
overflow exactly, so the bounds are those a good linear fit reaches (about 0.07-0.08 V)
with a margin of 25 %; ARX, whose equation error is biased here, gets a looser one.
"""
from __future__ import annotations

import numpy as np
import pytest

from sysid.ident.order_selection import select_order
from sysid.ident.subspace.fit import fit_subspace
from sysid.ident.validation.compare import compare_model
from sysid.io.modelfile import IdentifiedModel
from sysid.sim.excitation import make_excitation

DT = 4.0
BOUNDS = {'arx': 0.30, 'armax': 0.10, 'oe': 0.10, 'bj': 0.10, 'n4sid': 0.10, 'moesp': 0.10,
          'cva': 0.10}


def two_tank(u: np.ndarray, seed: int) -> np.ndarray:
    k, a1, a2, area, top, sub = 0.57, 0.9, 0.75, 15.0, 15.0, 40
    h = np.array([10.0, 10.0])
    level = np.empty(u.size)
    for i, uk in enumerate(u):
        level[i] = h[1]
        for _ in range(sub):
            q1, q2 = a1 * np.sqrt(max(h[0], 0.0)), a2 * np.sqrt(max(h[1], 0.0))
            h = h + DT / sub * np.array([(k * uk - q1) / area, (q1 - q2) / area])
            h[0] = min(max(h[0], 0.0), top)
            h[1] = max(h[1], 0.0)
    noise = 0.02 * np.random.default_rng(seed).standard_normal(u.size)
    return 1.0 + 0.2 * level + noise


@pytest.fixture(scope='module')
def records() -> tuple[np.ndarray, np.ndarray]:
    u = make_excitation('rbs', dt=DT, level=5.0, amplitude=1.5, period=60.0,
                        seed=3).signal(2000)[:, 0]
    return u, two_tank(u, 1)


def _identified(model: object, K: np.ndarray, Q: np.ndarray, R: np.ndarray, u0: float,
                y0: float) -> IdentifiedModel:
    return IdentifiedModel(model=model, Q=Q, R=R, u0=np.array([u0]), y0=np.array([y0]),  # type: ignore
                           K=K, info={}, path='')


@pytest.mark.parametrize('structure', ['arx', 'armax', 'oe', 'bj'])
def test_polynomial_free_run_rms_on_validation(records: tuple[np.ndarray, np.ndarray],
                                               structure: str) -> None:
    u, y = records
    ue, ye = u[:1000], y[:1000]
    u0, y0 = float(ue.mean()), float(ye.mean())
    sel = select_order(structure, ue - u0, ye - y0, dt=DT, max_order=3, delays=range(3),
                       criterion='fit', stable=True, u0=u0, y0=y0)
    assert sel.model.is_stable()
    ss, K, Q, R = sel.model.to_state_space()
    result = compare_model(_identified(ss, K, Q, R, u0, y0), u[1000:], y[1000:])
    assert result.sim_rms < BOUNDS[structure], (sel.model.orders, result.sim_rms)


@pytest.mark.parametrize('method', ['n4sid', 'moesp', 'cva'])
def test_subspace_free_run_rms_on_validation(records: tuple[np.ndarray, np.ndarray],
                                             method: str) -> None:
    u, y = records
    ue, ye = u[:1000], y[:1000]
    u0, y0 = float(ue.mean()), float(ye.mean())
    fit = fit_subspace(ue - u0, ye - y0, dt=DT, method=method, max_order=6, stable=True)
    assert np.max(np.abs(np.linalg.eigvals(fit.model.A))) < 1.0
    result = compare_model(_identified(fit.model, fit.K, fit.Q, fit.R, u0, y0), u[1000:],
                           y[1000:])
    assert result.sim_rms < BOUNDS[method], (fit.order, result.sim_rms)
