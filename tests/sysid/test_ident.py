"""
Tests of sysid.ident: alignment of bag signals and FOPDT identification on simulated data.

The plant is the seed's FOPDT example, T = 5 s, K = 2, tau = 3 s at Ts = 0.1 s, driven by a
seeded PRBS (+/-1, bits held 1.5 s) and simulated by sysid.simulate.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal as sps

from sysid.bag.datatypes import Signal
from sysid.errors import ConfigError, IdentificationError
from sysid.ident.data import align_io, IOData
from sysid.ident.fopdt.fit import fit_fopdt
from sysid.ident.fopdt.noise import fopdt_noise_from_residuals
from sysid.models.fopdt import first_order_plus_dead_time, simulate_fopdt
from sysid.sim.excitation import make_excitation
from sysid.sim.plant import simulate

DT, T_TRUE, K_TRUE, TAU_TRUE = 0.1, 5.0, 2.0, 3.0


def prbs(N: int, seed: int) -> np.ndarray:
    """Seeded PRBS +/-1 with bits held 1.5 s, (N,)."""
    return make_excitation('prbs', dt=DT, period=1.5, seed=seed).signal(N)[:, 0]


def noisy_record(N: int, seed: int, tau: float = TAU_TRUE, snr_db: float = 20.0
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Input and output with white measurement noise at the given SNR (power ratio)."""
    u = prbs(N, seed)
    model = first_order_plus_dead_time(T_TRUE, K_TRUE, tau, DT)
    clean = simulate(model, u, [[0.0]], [[0.0]]).y[:, 0]
    noise_std = np.std(clean) / 10 ** (snr_db / 20)
    return u, clean + np.random.default_rng(1000 + seed).normal(0.0, noise_std, N)


def signal(topic: str, name: str, t: np.ndarray, values: np.ndarray) -> Signal:
    return Signal(topic, 'sensor_msgs/msg/JointState', (name,), np.asarray(t, float),
                  np.asarray(values, float).reshape(-1, 1), 'header', ())


# ---------------------------------------------------------------- alignment

def test_align_holds_the_input_and_reports_gaps_and_nans() -> None:
    t_y = np.array([0.0, 0.1, 0.2, 0.3, 0.6, 0.7, 0.8])
    y = np.array([0.0, 1.0, np.nan, 3.0, 6.0, 7.0, 8.0])
    t_u = np.array([0.0, 0.1, 0.25, 0.6])  # u is held: 0.2 and 0.3 get u(0.1), 0.7 u(0.6)
    u = np.array([10.0, 11.0, 12.0, 16.0])
    data = align_io(signal('/plant/input', 'u', t_u, u), signal('/plant/measurement', 'y',
                                                                t_y, y))
    assert data.dt == pytest.approx(0.1)
    np.testing.assert_array_equal(data.t, [0.0, 0.1, 0.3, 0.6, 0.7, 0.8])
    np.testing.assert_array_equal(data.u, [10.0, 11.0, 12.0, 16.0, 16.0, 16.0])
    np.testing.assert_array_equal(data.y, [0.0, 1.0, 3.0, 6.0, 7.0, 8.0])
    # 0.1 -> 0.3 (the NaN sample dropped) and 0.3 -> 0.6 are gaps of more than 1.5 dt.
    assert data.gaps == ((0.1, 0.3), (0.3, 0.6))
    assert any('1 /plant/measurement sample(s) with NaN' in p for p in data.problems)
    assert data.longest_stretch().N == 3 and data.longest_stretch().t[0] == 0.6
    assert (data.input_name, data.output_name) == ('u', 'y')


def test_align_drops_outputs_before_the_first_input() -> None:
    t = np.arange(10) * 0.1
    data = align_io(signal('u_topic', 'u', t[3:], np.arange(7.0)),
                    signal('y_topic', 'y', t, np.arange(10.0)))
    assert data.N == 7 and data.t[0] == pytest.approx(0.3)
    assert any('3 y_topic sample(s) stamped before the first input' in p
               for p in data.problems)


def test_align_asks_for_one_column() -> None:
    two = Signal('/plant/input', 'sensor_msgs/msg/JointState', ('a', 'b'), np.arange(3.0),
                 np.zeros((3, 2)), 'header', ())
    with pytest.raises(IdentificationError, match=r'carries 2 signals.*TOPIC:NAME'):
        align_io(two, signal('/y', 'y', np.arange(3.0), np.zeros(3)))


def test_from_arrays_turns_nan_into_a_gap() -> None:
    y = np.arange(10.0)
    y[4] = np.nan
    data = IOData.from_arrays(np.ones(10), y, 0.5)
    assert data.N == 9 and data.gaps == ((1.5, 2.5),)
    assert [(s.start, s.stop) for s in data.stretches()] == [(0, 4), (4, 9)]


def test_simulate_fopdt_matches_the_state_space_model() -> None:
    u = prbs(400, 2)
    for tau in (0.0, 3.0, 2.95):  # whole and fractional delays
        model = first_order_plus_dead_time(T_TRUE, K_TRUE, tau, DT)
        ref = simulate(model, u, [[0.0]], [[0.0]]).y[:, 0]
        np.testing.assert_allclose(simulate_fopdt(T_TRUE, K_TRUE, tau, 0.0, u, DT), ref,
                                   atol=1e-12)


# ---------------------------------------------------------------- identification

def test_oe_fit_of_3000_samples_at_20_db(figures: list[str]) -> None:
    u, y = noisy_record(3000, seed=1)
    fit = fit_fopdt(IOData.from_arrays(u, y, DT))
    figures.append(f'3000 samples, 20 dB: T = {fit.T:.4f} {fit.ci["T"]}, K = {fit.K:.4f} '
                   f'{fit.ci["K"]}, tau = {fit.tau:.4f} {fit.ci["tau"]}, K*T = '
                   f'{fit.dc_gain:.4f} {fit.ci["dc_gain"]}, validation NRMSE '
                   f'{fit.nrmse_validation:.2f} %, Ljung-Box p {fit.whiteness.p_value:.3f}')
    # The Jacobian standard errors here are about 0.5 % for T and 0.4 % for K, so 2 % is
    # four standard errors; the delay is resolved to a few hundredths of a sample period.
    assert fit.T == pytest.approx(T_TRUE, rel=0.02)
    assert fit.K == pytest.approx(K_TRUE, rel=0.02)
    assert abs(fit.tau - TAU_TRUE) < DT
    for key, true in (('T', T_TRUE), ('K', K_TRUE), ('tau', TAU_TRUE),
                      ('dc_gain', K_TRUE * T_TRUE)):
        lo, hi = fit.ci[key]
        assert lo < true < hi, key
    assert fit.dc_gain == pytest.approx(fit.K * fit.T)
    assert fit.delay_start in (29, 30, 31)
    # 20 dB SNR caps the achievable fit at 100 (1 - 0.1) = 90 %.
    assert 85.0 < fit.nrmse_validation < 95.0
    assert fit.whiteness.white
    assert fit.n_estimation == 2000 and fit.n_validation == 1000
    model = fit.model()
    # tau near 3 s: 30 delay states, or 31 when the estimate is a fraction above 3.0 s.
    assert model.dt == DT and model.delay_states in (30, 31) and model.plant_order == 1


def test_fractional_delay_is_estimated_continuously() -> None:
    u, y = noisy_record(3000, seed=2, tau=2.95, snr_db=30.0)
    fit = fit_fopdt(IOData.from_arrays(u, y, DT))
    # Half a sample off the grid: an integer-delay fit could only say 2.9 or 3.0.
    assert abs(fit.tau - 2.95) < 0.2 * DT
    assert fit.ci['tau'][0] < 2.95 < fit.ci['tau'][1]


def test_oe_with_a_given_tau_keeps_it() -> None:
    u, y = noisy_record(1500, seed=3)
    fit = fit_fopdt(IOData.from_arrays(u, y, DT), tau=3.0)
    assert fit.tau == 3.0 and fit.ci['tau'] == (3.0, 3.0) and fit.std['tau'] == 0.0
    assert fit.T == pytest.approx(T_TRUE, rel=0.03)  # ~1 % standard error at 1000 samples


def test_fit_uses_the_longest_gap_free_stretch() -> None:
    u, y = noisy_record(3000, seed=4)
    t = np.arange(3000) * DT
    keep = np.ones(3000, bool)
    keep[500:510] = False  # a 1 s gap: stretches of 500 and 2490 samples
    data = IOData.from_arrays(u[keep], y[keep], DT, t=t[keep])
    fit = fit_fopdt(data)
    assert fit.data.N == 2490 and fit.data.t[0] == pytest.approx(51.0)
    assert any('fitted the longest gap-free stretch' in note for note in fit.notes)
    assert fit.T == pytest.approx(T_TRUE, rel=0.03)


def test_euler_ls_on_noise_free_data_has_the_euler_error() -> None:
    u = prbs(2000, 5)
    y = simulate_fopdt(T_TRUE, K_TRUE, TAU_TRUE, 0.0, u, DT)
    fit = fit_fopdt(IOData.from_arrays(u, y, DT), method='euler-ls', tau=TAU_TRUE)
    # Noise-free ZOH data satisfy y[k+1] = a y[k] + b u[k-d] exactly with a = exp(-dt/T),
    # b = K T (1 - a); reading a as 1 - dt/T and b as K dt gives these T and K.
    a = np.exp(-DT / T_TRUE)
    assert fit.T == pytest.approx(DT / (1 - a), rel=1e-6)  # 5.0502: +1.0 %
    assert fit.K == pytest.approx(K_TRUE * T_TRUE * (1 - a) / DT, rel=1e-6)  # 1.9801
    assert fit.method == 'euler-ls' and fit.ci['tau'] == (3.0, 3.0)


def test_euler_ls_is_biased_by_measurement_noise() -> None:
    u, y = noisy_record(3000, seed=6)
    euler = fit_fopdt(IOData.from_arrays(u, y, DT), method='euler-ls', tau=TAU_TRUE)
    oe = fit_fopdt(IOData.from_arrays(u, y, DT))
    # At 20 dB the noise in the regressor y[k] pulls a = 1 - dt/T towards 0: T comes out
    # about a third too small (the Monte Carlo test prints the average).
    assert euler.T < 0.8 * T_TRUE
    assert abs(oe.T - T_TRUE) < 0.02 * T_TRUE
    assert oe.nrmse_validation > euler.nrmse_validation


def test_noise_estimates_recover_known_q_and_r() -> None:
    q, r, N = 1e-3, 0.01, 20000
    u = make_excitation('prbs', dt=DT, period=1.5, seed=0, prbs_bits=15).signal(N)
    model = first_order_plus_dead_time(T_TRUE, K_TRUE, TAU_TRUE, DT)
    y = simulate(model, u, [[q]], [[r]], seed=0).y[:, 0]
    fit = fit_fopdt(IOData.from_arrays(u[:, 0], y, DT), validation_fraction=0.0, max_delay=6.0)
    # Over seeds 0..4 the ratios were q: 0.93..1.03, R: 0.98..1.00; 3x that spread.
    assert fit.Q == pytest.approx(q, rel=0.25)
    assert fit.R == pytest.approx(r, rel=0.06)


def test_noise_estimate_on_white_residuals_and_weak_process_noise() -> None:
    rng = np.random.default_rng(8)
    white = rng.normal(0.0, 0.1, 50000)
    q, r, _, notes = fopdt_noise_from_residuals(white, 0.98)
    assert q < 1e-6 and r == pytest.approx(0.01, rel=0.05)  # white: all of it is R
    # Weak process noise: q = 1e-5 against R = 0.16 (q/R = 6e-5), 2600 residuals,
    # as in the sample bag. q/R is barely identifiable from 2600 samples (over seeds 0..19
    # half the estimates are 0 and the rest up to 3.6 q), so only R is held to a tolerance:
    # its estimate has a relative standard error of sqrt(2/2600) = 2.8 %; 10 % is 3.6 of it.
    a, ratios = math.exp(-0.1 / 5.0), []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        x_w = sps.lfilter([0.0, 1.0], [1.0, -a], rng.normal(0.0, math.sqrt(1e-5), 2600))
        q, r, _, _ = fopdt_noise_from_residuals(x_w + rng.normal(0.0, 0.4, 2600), a)
        assert r == pytest.approx(0.16, rel=0.1)
        ratios.append(q / 1e-5)
    assert max(ratios) < 10.0  # never the 10x overestimate of a lag-1 moment estimate


# ---------------------------------------------------------------- refusals

def test_constant_input_is_refused() -> None:
    data = IOData.from_arrays(np.full(1000, 0.7), np.random.default_rng(0).normal(size=1000), DT)
    with pytest.raises(IdentificationError, match=r'input .* is constant .* use a step, PRBS '
                                                  r'or chirp'):
        fit_fopdt(data)


def test_too_few_samples_for_the_delay_range_is_refused() -> None:
    u, y = noisy_record(300, seed=9)
    with pytest.raises(IdentificationError,
                       match=r'300 samples cannot support delays up to 10 s: record at least '
                             r'\d+ samples .* or lower --max-delay'):
        fit_fopdt(IOData.from_arrays(u, y, DT), max_delay=10.0)


def test_euler_ls_needs_tau() -> None:
    u, y = noisy_record(300, seed=9)
    with pytest.raises(IdentificationError, match='euler-ls needs the delay: give --tau'):
        fit_fopdt(IOData.from_arrays(u, y, DT), method='euler-ls')


def test_bad_options_are_refused() -> None:
    data = IOData.from_arrays(prbs(300, 1), prbs(300, 2), DT)
    with pytest.raises(ConfigError, match='method must be one of oe, euler-ls'):
        fit_fopdt(data, method='arx')
    with pytest.raises(ConfigError, match=r'validation_fraction must be in \[0, 1\)'):
        fit_fopdt(data, validation_fraction=1.0)


def test_delay_at_the_end_of_the_range_is_refused() -> None:
    u, y = noisy_record(2000, seed=10)
    with pytest.raises(IdentificationError, match='delay estimate reached the end of the '
                                                  'range searched'):
        fit_fopdt(IOData.from_arrays(u, y, DT), max_delay=1.0)


def test_progress_is_reported() -> None:
    u, y = noisy_record(1000, seed=11)
    calls: list[tuple[float, str]] = []
    fit_fopdt(IOData.from_arrays(u, y, DT), progress=lambda f, text: calls.append((f, text)))
    fractions = [f for f, _ in calls]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert any('delay search' in text for _, text in calls)


def test_degenerate_optimum_is_refused_with_t_message() -> None:
    # At -6 dB SNR (noise twice the signal's std) this seeded record's best output-error
    # optimum is a static gain (T = 0.0066 s, K = 349): refused, not reported as a model.
    u = prbs(1000, 6)
    clean = simulate_fopdt(T_TRUE, K_TRUE, TAU_TRUE, 0.0, u, DT)
    y = clean + np.random.default_rng(6).normal(0.0, 2.0 * np.std(clean), u.size)
    with pytest.raises(IdentificationError, match='time constant T = .* far below the sample '
                                                  'period'):
        fit_fopdt(IOData.from_arrays(u, y, DT))
