"""The fast fit_fopdt (sufficient-statistics delay search, analytic Jacobian) equals today's."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sysid import align_io, fit_fopdt, IOData, make_excitation, read_signal, simulate_fopdt
from sysid.ident.fastfit import arx_delay_costs, fopdt_oe_jacobian

HERE = Path(__file__).resolve().parent
BAGS = HERE.parents[1] / 'bags'
# Estimates of fit_fopdt before the fast path (commit 99d3424: one least squares per delay,
# finite-difference Jacobian), on the sample bag and on Monte Carlo records 0, 10, ..., 90
# of test_montecarlo (T = 5 s, K = 2, tau = 3 s, 1000 samples, 20 dB).
REFERENCE = json.loads((HERE / 'data' / 'fopdt_reference.json').read_text())
# Both optimizers stop within xtol = ftol = 1e-10 of the same optimum; 1e-6 relative is the
# agreement asked for. The standard errors come from the Jacobian at the optimum, analytic
# now and forward differences (error ~ sqrt(eps) ~ 1e-8 relative per column) before.
RTOL = 1e-6


def montecarlo_record(seed: int) -> tuple[np.ndarray, np.ndarray]:
    u = make_excitation('prbs', dt=0.1, period=1.5, seed=seed).signal(1000)[:, 0]
    clean = simulate_fopdt(5.0, 2.0, 3.0, 0.0, u, 0.1)
    noise = np.random.default_rng(seed).normal(0.0, np.std(clean) / 10.0, 1000)
    return u, clean + noise


def check(fit: Any, ref: dict[str, Any]) -> None:
    for key in ('T', 'K', 'tau', 'x0', 'dc_gain', 'sigma2', 'Q', 'R', 'nrmse_validation'):
        assert getattr(fit, key) == pytest.approx(ref[key], rel=RTOL), key
    for key, value in ref['std'].items():
        assert fit.std[key] == pytest.approx(value, rel=RTOL, abs=1e-15), key
    assert fit.fit_start == ref['fit_start'] and fit.delay_start == ref['delay_start']


def test_sample_bag_fit_equals_reference() -> None:
    u = read_signal(BAGS / 'fopdt_prbs', 'plant/input')
    y = read_signal(BAGS / 'fopdt_prbs', 'plant/measurement')
    check(fit_fopdt(align_io(u, y)), REFERENCE['bag:fopdt_prbs'])
    check(fit_fopdt(align_io(u, y), tau=3.0), REFERENCE['bag:fopdt_prbs:tau=3'])


@pytest.mark.parametrize('seed', range(0, 100, 10))
def test_montecarlo_fits_equal_reference(seed: int) -> None:
    check(fit_fopdt(IOData.from_arrays(*montecarlo_record(seed), 0.1)),
          REFERENCE[f'montecarlo:{seed}'])


def test_delay_costs_equal_per_delay_least_squares() -> None:
    u, y = montecarlo_record(3)
    n_est, d_max = 660, 50
    costs, theta = arx_delay_costs(u, y, n_est, d_max)
    k = np.arange(d_max, n_est - 1)
    for d in range(d_max + 1):
        phi = np.column_stack([y[k], u[k - d]])
        th, *_ = np.linalg.lstsq(phi, y[k + 1], rcond=None)
        ssr = float(np.sum((y[k + 1] - phi @ th) ** 2))
        np.testing.assert_allclose(theta[d], th, rtol=1e-9)
        # The normal equations lose digits to cancellation: 1e-6 of the SSR; the best
        # delays are refitted exactly by fit_fopdt.
        assert costs[d] == pytest.approx(ssr, rel=1e-6)


@pytest.mark.parametrize('tau', [0.0, 0.1, 0.25, 1.37])
def test_jacobian_equals_finite_differences(tau: float) -> None:
    u, _ = montecarlo_record(4)
    params = np.array([4.0, 1.5, tau, 0.7])

    def sim(p: np.ndarray) -> np.ndarray:
        return simulate_fopdt(p[0], p[1], p[2], p[3], u, 0.1, 20)

    jac = fopdt_oe_jacobian(*params, u=u, dt=0.1, start=20, fixed_tau=False)
    for col in range(4):
        # Central differences inside one whole-sample delay (h well below the fraction).
        h = 1e-6 * max(1.0, abs(params[col]))
        # At a whole-sample tau the delay's derivative is the right-hand one: forward there.
        forward = col == 2 and abs(tau / 0.1 - round(tau / 0.1)) < 1e-9
        up, down = params.copy(), params.copy()
        up[col] += h
        down[col] -= 0.0 if forward else h
        span = h if forward else 2 * h
        numeric = (sim(up) - sim(down)) / span
        scale = float(np.max(np.abs(numeric))) + 1e-12
        np.testing.assert_allclose(jac[:, col], numeric, rtol=0, atol=1e-5 * scale)
