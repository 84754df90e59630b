"""Nonparametric estimates against the known response of G = (q^-1 + 0.5 q^-2) / A."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps

from sysid.ident.nonparametric import etfe, impulse_correlation, welch_tf
from sysid.sim.excitation import make_excitation

NUM, DEN = [0.0, 1.0, 0.5], [1.0, -1.5, 0.7]


def true_g(f: np.ndarray, dt: float = 1.0) -> np.ndarray:
    _, h = sps.freqz(NUM, DEN, worN=2 * np.pi * f * dt)
    return np.asarray(h)


def test_impulse_response_inside_its_band() -> None:
    rng = np.random.default_rng(0)
    # Coloured input (AR(1), pole 0.6): prewhitening has work to do.
    u = sps.lfilter([1.0], [1.0, -0.6], rng.standard_normal(4000))
    y = sps.lfilter(NUM, DEN, u) + 0.2 * rng.standard_normal(4000)
    imp = impulse_correlation(u, y, lags=30, level=0.99)
    truth = sps.lfilter(NUM, DEN, np.eye(1, 30)[0])
    inside = np.mean((imp.lower <= truth) & (truth <= imp.upper))
    assert inside >= 0.9  # 99 % band: at most a few of 30 lags outside
    assert np.max(np.abs(imp.g - truth)) < 4 * np.max(imp.std)  # std about 0.04
    assert np.argmax(imp.g) == np.argmax(truth)  # the peak (2.35 at lag 3)


def test_etfe_of_a_multisine_is_exact_at_its_lines() -> None:
    # Noise-free, 8 whole periods of 256 samples: the ETFE at the 40 lines equals G.
    exc = make_excitation('multisine', dt=1.0, period=256.0, harmonics=range(1, 41))
    u = exc.signal(256 * 9)[:, 0]
    y = sps.lfilter(NUM, DEN, u)[256:]  # drop the first period: transient
    est = etfe(u[256:], y)
    assert est.f.size == 40
    np.testing.assert_allclose(est.G, true_g(est.f), rtol=1e-6)


def test_welch_estimate_and_coherence() -> None:
    rng = np.random.default_rng(1)
    u = rng.standard_normal(20000)
    y = sps.lfilter(NUM, DEN, u) + 0.1 * rng.standard_normal(20000)
    est = welch_tf(u, y, segment=512)
    assert est.coherence is not None
    low = est.f < 0.15
    np.testing.assert_allclose(np.abs(est.G[low]), np.abs(true_g(est.f[low])), rtol=0.1)
    assert np.min(est.coherence[low]) > 0.9
    assert est.magnitude_db.shape == est.phase_deg.shape == est.f.shape


def test_constant_input_is_refused() -> None:
    from sysid.errors import IdentificationError
    with pytest.raises(IdentificationError, match='constant'):
        welch_tf(np.ones(100), np.arange(100.0))
