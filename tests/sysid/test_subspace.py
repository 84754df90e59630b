"""
Subspace identification on the system of test_polynomial (ARMAX form):
y = B/A u + C/A e with A = 1 - 1.5 q^-1 + 0.7 q^-2 (poles 0.75 +/- 0.3708j), B = q^-1 + 0.5
q^-2, C = 1 - 0.5 q^-1, e of std 0.1, 5000 samples of a +/-1 random binary input, seed 1.
"""
from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
from scipy import signal as sps

from sysid.ident.subspace.fit import fit_subspace, hankel_lq

A = [1.0, -1.5, 0.7]
TRUE_POLES = np.sort_complex(np.roots(A))


def record(seed: int, N: int = 5000) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = np.sign(rng.standard_normal(N))
    e = 0.1 * rng.standard_normal(N)
    return u, sps.lfilter([0.0, 1.0, 0.5], A, u) + sps.lfilter([1.0, -0.5], A, e)


@pytest.mark.parametrize('method', ['n4sid', 'moesp', 'cva'])
def test_poles_order_and_noise_are_recovered(method: str) -> None:
    u, y = record(1)
    fit = fit_subspace(u, y, dt=1.0, method=method)
    assert fit.order == 2  # the largest drop of the singular values
    poles = np.sort_complex(np.linalg.eigvals(fit.model.A))
    np.testing.assert_allclose(poles, TRUE_POLES, atol=0.01)
    assert fit.R[0, 0] == pytest.approx(0.01, rel=0.05)  # innovation variance
    # Noise model H(z) = 1 + C (zI - A)^-1 K against the truth C(z)/A(z) at 5 frequencies.
    m = fit.model
    for w in (0.1, 0.3, 0.8, 1.5, 2.5):
        z = np.exp(1j * w)
        h = 1 + (m.C @ np.linalg.solve(z * np.eye(2) - m.A, fit.K))[0, 0]
        true = (1 - 0.5 / z) / (1 - 1.5 / z + 0.7 / z ** 2)
        assert abs(h - true) <= 0.1 * abs(true), w
    # DC gain B(1)/A(1) = 1.5/0.2 = 7.5.
    dc = (m.C @ np.linalg.solve(np.eye(2) - m.A, m.B) + m.D)[0, 0]
    assert dc == pytest.approx(7.5, rel=0.02)


def test_stable_option_gives_stable_a() -> None:
    rng = np.random.default_rng(2)
    u = np.sign(rng.standard_normal(400))
    y = sps.lfilter([0.0, 0.1], [1.0, -1.005], u) + 0.02 * rng.standard_normal(400)
    fit = fit_subspace(u, y, dt=1.0, order=1, stable=True, horizon=5)
    assert np.max(np.abs(np.linalg.eigvals(fit.model.A))) < 1.0


def test_lq_factor_matches_a_direct_qr() -> None:
    u, y = record(3, N=20000)  # more than two chunks of rows
    L = hankel_lq(u[:, None], y[:, None], 4)
    i, j = 4, 20000 - 7
    rows = [u[i + r:i + r + j] for r in range(i)] + [u[r:r + j] for r in range(i)] + \
        [y[r:r + j] for r in range(i)] + [y[i + r:i + r + j] for r in range(i)]
    H = np.array(rows) / np.sqrt(j)
    np.testing.assert_allclose(L @ L.T, H @ H.T, rtol=1e-9, atol=1e-12)


def test_memory_stays_linear_in_the_samples() -> None:
    # nfoursid needs about 6 GB at 2e4 samples (its j x j projections); here 1e5 samples of
    # a SISO record stay under 100 MB of numpy allocations (tracemalloc counts them).
    u, y = record(4, N=100_000)
    tracemalloc.start()
    fit_subspace(u, y, dt=1.0, order=2)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 100e6, f'peak {peak / 1e6:.1f} MB'


def test_poles_agree_with_nfoursid() -> None:
    try:
        from nfoursid.nfoursid import NFourSID
        import pandas as pd
    except ImportError as err:  # pragma: no cover - depends on the environment
        pytest.skip(f'nfoursid is not installed ({err}); pip install -r requirements.txt')
    u, y = record(5, N=3000)
    ref = NFourSID(pd.DataFrame({'u': u, 'y': y}), output_columns=['y'], input_columns=['u'],
                   num_block_rows=10)
    ref.subspace_identification()
    ss, _ = ref.system_identification(rank=2)
    theirs = np.sort_complex(np.linalg.eigvals(ss.a))
    mine = np.sort_complex(np.linalg.eigvals(fit_subspace(u, y, dt=1.0, order=2,
                                                          horizon=10).model.A))
    np.testing.assert_allclose(mine, theirs, atol=0.005)
