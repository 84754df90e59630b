"""Excitation design: PRBS period and autocorrelation, chirp frequency, multisine spectrum."""
from __future__ import annotations

import numpy as np
import pytest

from sysid.errors import ConfigError
from sysid.sim.excitation import crest_factor, make_excitation, prbs_design, schroeder_phases


@pytest.mark.parametrize('bits', [5, 7, 10])
def test_prbs_period_and_two_valued_autocorrelation(bits: int) -> None:
    L = 2 ** bits - 1
    exc = make_excitation('prbs', dt=0.1, period=0.3, prbs_bits=bits, amplitude=1.0)
    u = exc.signal(3 * L * 2)[::3, 0]  # one value per bit (clock 3 samples)
    assert set(np.unique(u)) == {-1.0, 1.0}
    np.testing.assert_array_equal(u[:L], u[L:2 * L])  # period 2^n - 1 bits
    seq = u[:L]
    assert not any(np.array_equal(np.roll(seq, p), seq) for p in range(1, L) if L % p == 0)
    # Circular autocorrelation of a maximum-length sequence: 1 at lag 0, -1/L elsewhere.
    seq = u[:L]
    r = np.array([seq @ np.roll(seq, k) for k in range(L)]) / L
    assert r[0] == 1.0
    np.testing.assert_allclose(r[1:], -1.0 / L, atol=1e-12)


@pytest.mark.parametrize('method', ['linear', 'logarithmic'])
def test_chirp_instantaneous_frequency(method: str) -> None:
    # Zero-crossing intervals of the sweep give its frequency; within 1 % of the law.
    dt, T, f0, f1 = 1e-3, 20.0, 0.5, 10.0
    exc = make_excitation('chirp', dt=dt, f0=f0, f1=f1, sweep_time=T, chirp_method=method)
    u = exc.signal(int(T / dt))[:, 0]
    t = np.arange(u.size) * dt
    up = np.flatnonzero((u[:-1] < 0) & (u[1:] >= 0))
    tc = t[up] - u[up] * dt / (u[up + 1] - u[up])  # interpolated crossings
    mid, f_meas = 0.5 * (tc[1:] + tc[:-1]), 1.0 / np.diff(tc)
    law = f0 + (f1 - f0) * mid / T if method == 'linear' else f0 * (f1 / f0) ** (mid / T)
    np.testing.assert_allclose(f_meas, law, rtol=0.01)


def test_multisine_crest_factor_and_line_spectrum() -> None:
    N, lines = 512, list(range(3, 43, 2))  # 20 odd lines
    exc = make_excitation('multisine', dt=0.01, period=N * 0.01, harmonics=lines,
                          amplitude=2.0, level=1.0)
    u = exc.signal(N)[:, 0]
    assert np.max(np.abs(u - 1.0)) == pytest.approx(2.0, rel=1e-12)  # peak = amplitude
    cf = crest_factor(u)
    # Schroeder's phases are designed for consecutive lines; for these odd lines they still
    # keep the crest factor under 2 (1.91), against sqrt(2 * 20) = 6.3 for equal phases.
    assert cf < 2.0
    zero_phase = np.sum([np.cos(2 * np.pi * h * np.arange(N) / N) for h in lines], axis=0)
    assert crest_factor(zero_phase) == pytest.approx(np.sqrt(40), rel=1e-9)
    spec = np.abs(np.fft.rfft(u - 1.0)) / N
    others = np.setdiff1d(np.arange(spec.size), lines)
    assert np.max(spec[others]) < 1e-12 * np.max(spec)  # only the chosen lines
    np.testing.assert_allclose(spec[lines], spec[lines[0]], rtol=1e-9)  # flat amplitudes
    assert schroeder_phases(4)[1] == pytest.approx(-np.pi * 2 / 4)


def test_prbs_design_rule() -> None:
    T, tau, dt = 5.0, 3.0, 0.1
    d = prbs_design(T, dt, delay=tau)
    assert d.bandwidth_hz >= 3 * d.plant_corner_hz  # covers 3x the corner 1/(2 pi T)
    assert d.bits * d.bit_time >= 2.2 * T + tau  # longest pulse outlasts the rise
    assert d.clock_samples == int(0.443 * 2 * np.pi * T / 3 / dt)
    assert d.period_time == pytest.approx((2 ** d.bits - 1) * d.bit_time)


def test_random_binary_signal_is_balanced_and_seeded() -> None:
    a = make_excitation('rbs', dt=0.1, period=0.2, seed=1).signal(20000)[:, 0]
    b = make_excitation('rbs', dt=0.1, period=0.2, seed=1).signal(20000)[:, 0]
    np.testing.assert_array_equal(a, b)
    assert abs(a.mean()) < 0.05  # 10^4 fair bits: std of the mean 0.01
    assert set(np.unique(a)) == {-1.0, 1.0}


def test_bad_multisine_and_log_chirp_are_refused() -> None:
    with pytest.raises(ConfigError, match='Nyquist'):
        make_excitation('multisine', dt=0.1, period=1.0, harmonics=[1, 9])
    with pytest.raises(ConfigError, match='f0 > 0'):
        make_excitation('chirp', dt=0.1, f0=0.0, chirp_method='logarithmic')
