"""The fast fit_fopdt (sufficient-statistics delay search, analytic Jacobian) equals today's."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sysid import align_io, fit_fopdt, IOData, make_excitation, read_signal, simulate_fopdt
from sysid.ident.arx import arx_delay_costs, first_order_arx
from sysid.ident.fopdt.output_error import fopdt_oe_jacobian, OutputErrorProblem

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
# Estimates of fit_fopdt at commit dc467b0 (least_squares on the full N-row problem, SVD
# least squares refits of the ARX picks), run from an archive of that commit: all 100
# Monte Carlo records of test_montecarlo and the records of bench/bench_fopdt.py at 10^5
# and 10^6 samples; the compressed problem of today must give the same to RTOL.
BEFORE_COMPRESSION = json.loads((HERE / 'data' / 'fopdt_reference_dc467b0.json').read_text())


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


def bench_record(n: int) -> IOData:
    """The record of bench/bench_fopdt.py: PRBS-like input, T = 5 s, K = 0.4, tau = 1.25 s."""
    rng = np.random.default_rng(5)
    holds = rng.integers(5, 51, size=n // 5 + 2)
    levels = np.where(np.arange(holds.size) % 2 == 0, 1.0, -1.0)
    u = np.repeat(levels, holds)[:n]
    y = simulate_fopdt(5.0, 0.4, 1.25, 0.0, u, 0.1) + 0.05 * rng.standard_normal(n)
    return IOData.from_arrays(u, y, 0.1)


@pytest.mark.slow
def test_all_montecarlo_fits_equal_the_fits_before_compression() -> None:
    for seed in range(100):
        check(fit_fopdt(IOData.from_arrays(*montecarlo_record(seed), 0.1)),
              BEFORE_COMPRESSION[f'montecarlo:{seed}'])


@pytest.mark.slow
@pytest.mark.parametrize('n', [10 ** 5, 10 ** 6])
def test_long_record_fit_equals_the_fit_before_compression(n: int) -> None:
    check(fit_fopdt(bench_record(n), max_delay=5.0), BEFORE_COMPRESSION[f'prbs:{n}'])


@pytest.mark.parametrize('fixed', [False, True])
def test_compressed_problem_keeps_the_normal_equations(fixed: bool) -> None:
    u, y = montecarlo_record(6)
    start, stop, tau = 35, 700, 2.93
    problem = OutputErrorProblem(u, y, 0.1, start, stop, tau if fixed else None)
    params = np.array([4.2, 1.8, 0.4]) if fixed else np.array([4.2, 1.8, tau, 0.4])
    jac = fopdt_oe_jacobian(4.2, 1.8, tau, 0.4, u[:stop], 0.1, start, fixed)
    res = simulate_fopdt(4.2, 1.8, tau, 0.4, u[:stop], 0.1, start) - y[start:stop]
    small_res, small_jac = problem.residuals(params), problem.jacobian(params)
    assert small_res.shape == (params.size + 1,) and small_jac.shape == (params.size + 1,
                                                                         params.size)
    # Round-off of a Cholesky factor and of sums over 665 samples: 1e-10 of the largest
    # entry (the test fails at any error in a column or a dropped sample).
    info = jac.T @ jac
    np.testing.assert_allclose(small_jac.T @ small_jac, info, rtol=0,
                               atol=1e-10 * np.abs(info).max())
    grad = jac.T @ res
    np.testing.assert_allclose(small_jac.T @ small_res, grad, rtol=0,
                               atol=1e-10 * np.abs(info).max() ** 0.5 * np.linalg.norm(res))
    assert small_res @ small_res == pytest.approx(res @ res, rel=1e-12)


def test_first_order_arx_equals_svd_least_squares() -> None:
    u, y = montecarlo_record(8)
    for first, last, d in ((30, 659, 30), (30, 659, 0), (0, 999, 0), (12, 400, 7)):
        k = np.arange(first, last)
        phi = np.column_stack([y[k], u[k - d]])
        theta, *_ = np.linalg.lstsq(phi, y[k + 1], rcond=None)
        ssr = float(np.sum((y[k + 1] - phi @ theta) ** 2))
        a, b, cost = first_order_arx(u, y, first, last, d)
        # Both are backward-stable solves of the same problem: agreement to round-off.
        np.testing.assert_allclose([a, b], theta, rtol=1e-12)
        assert cost == pytest.approx(ssr, rel=1e-12)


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
