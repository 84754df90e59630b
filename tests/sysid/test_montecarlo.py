"""
Monte Carlo check of the default FOPDT identification (offline, no ROS).

100 records (seeds 0..99) of 1000 samples of T = 5 s, K = 2, tau = 3 s at Ts = 0.1 s, PRBS
input (+/-1, bits held 1.5 s) and white measurement noise at 20 dB SNR. The default method
(delay search + output-error refinement) must be unbiased to within 1 % on average, and its
95 % intervals must contain the truth in 90..99 % of the records: with 100 records a true
95 % coverage gives 90..99 with probability about 0.97 (binomial), and a real defect
(e.g. intervals from the wrong variance) falls far outside. The Euler least squares of the
course material, given the true tau, is run on the same records and its bias printed.
The records are simulated with sysid.ident.simulate_fopdt (scipy lfilter), which
test_ident checks against sysid.simulate sample by sample.
"""
from __future__ import annotations

import time

import numpy as np
import pytest

from sysid.ident.data import IOData
from sysid.ident.fopdt.fit import fit_fopdt
from sysid.models.fopdt import simulate_fopdt
from sysid.sim.excitation import make_excitation

DT, T_TRUE, K_TRUE, TAU_TRUE = 0.1, 5.0, 2.0, 3.0
RECORDS, N = 100, 1000


def record(seed: int) -> tuple[np.ndarray, np.ndarray]:
    u = make_excitation('prbs', dt=DT, period=1.5, seed=seed).signal(N)[:, 0]
    clean = simulate_fopdt(T_TRUE, K_TRUE, TAU_TRUE, 0.0, u, DT)
    noise = np.random.default_rng(seed).normal(0.0, np.std(clean) / 10.0, N)  # 20 dB
    return u, clean + noise


def relative_errors(fits: list) -> np.ndarray:
    return np.array([((f.T - T_TRUE) / T_TRUE, (f.K - K_TRUE) / K_TRUE) for f in fits])


def coverage(fits: list, key: str, true: float) -> float:
    return float(np.mean([f.ci[key][0] <= true <= f.ci[key][1] for f in fits]))


@pytest.mark.slow
def test_monte_carlo_bias_and_coverage(figures: list[str]) -> None:
    start = time.perf_counter()
    data = [IOData.from_arrays(*record(seed), DT) for seed in range(RECORDS)]
    oe = [fit_fopdt(d) for d in data]
    oe_time = time.perf_counter() - start
    euler = [fit_fopdt(d, method='euler-ls', tau=TAU_TRUE) for d in data]
    u0 = data[0].u
    clean = IOData.from_arrays(u0, simulate_fopdt(T_TRUE, K_TRUE, TAU_TRUE, 0.0, u0, DT), DT)
    euler_clean = fit_fopdt(clean, method='euler-ls', tau=TAU_TRUE)
    elapsed = time.perf_counter() - start

    err, err_euler = relative_errors(oe), relative_errors(euler)
    cov = {key: coverage(oe, key, true) for key, true in
           (('T', T_TRUE), ('K', K_TRUE), ('tau', TAU_TRUE), ('dc_gain', T_TRUE * K_TRUE))}
    taus = np.array([f.tau for f in oe])
    nrmse = np.array([[f.nrmse_validation for f in oe], [f.nrmse_validation for f in euler]])
    lines = [
        f'Monte Carlo: {RECORDS} records x {N} samples, 20 dB SNR, T={T_TRUE}, K={K_TRUE}, '
        f'tau={TAU_TRUE}, dt={DT}',
        f'  oe (default): mean rel. error T {100 * err[:, 0].mean():+.3f} %, '
        f'K {100 * err[:, 1].mean():+.3f} %; mean |error| T {100 * np.abs(err[:, 0]).mean():.3f}'
        f' %, K {100 * np.abs(err[:, 1]).mean():.3f} %; std T {100 * err[:, 0].std():.3f} %, '
        f'K {100 * err[:, 1].std():.3f} %',
        f'  oe tau: mean {taus.mean():.4f} s, std {taus.std():.4f} s, max |error| '
        f'{np.abs(taus - TAU_TRUE).max():.4f} s',
        '  oe 95 % interval coverage: ' + ', '.join(f'{k} {100 * v:.0f} %' for k, v in
                                                     cov.items()),
        f'  euler-ls (true tau): mean rel. error T {100 * err_euler[:, 0].mean():+.2f} %, '
        f'K {100 * err_euler[:, 1].mean():+.2f} %; coverage T '
        f'{100 * coverage(euler, "T", T_TRUE):.0f} %, K {100 * coverage(euler, "K", K_TRUE):.0f}'
        ' %',
        f'  euler-ls on noise-free data (discretization error alone): T '
        f'{100 * (euler_clean.T / T_TRUE - 1):+.2f} %, '
        f'K {100 * (euler_clean.K / K_TRUE - 1):+.2f} %',
        f'  validation NRMSE: oe mean {nrmse[0].mean():.2f} %, '
        f'euler-ls mean {nrmse[1].mean():.2f} %',
        f'  time: oe fits {oe_time:.2f} s, all {elapsed:.2f} s',
    ]
    figures.extend(lines)

    assert abs(err[:, 0].mean()) < 0.01 and abs(err[:, 1].mean()) < 0.01
    assert 0.90 <= cov['T'] <= 0.99 and 0.90 <= cov['K'] <= 0.99
    assert np.abs(taus - TAU_TRUE).max() < DT  # every record within one sample
    # The Euler LS bias is the point of comparison: it must be clearly visible at 20 dB.
    assert err_euler[:, 0].mean() < -0.1
