"""
Polynomial models on simulated systems with stated coefficients, noise and seeds.

System (all tests): A = 1 - 1.5 q^-1 + 0.7 q^-2 (poles 0.75 +/- 0.37j), B = q^-1 (1 + 0.5 q^-1)
(nk = 1), input a +/-1 random binary sequence, e white Gaussian with std 0.1. Tolerances are
absolute errors on the coefficients, set at 4 or more of the standard errors the fits report
for these records (so they do not fail by chance, yet catch a bias or a wrong structure).
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy import signal as sps

from sysid.ident.order_selection import arx_delay, select_order
from sysid.ident.polynomial.fit import fit_armax, fit_arx, fit_bj, fit_oe

A = np.array([1.0, -1.5, 0.7])
B = np.array([1.0, 0.5])
NUM = np.concatenate([[0.0], B])  # B q^-nk with nk = 1


def record(seed: int, N: int = 2000, noise: tuple[list[float], list[float]] = ([1.0], [1.0]),
           arx: bool = False, std: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = np.sign(rng.standard_normal(N))
    e = std * rng.standard_normal(N)
    c, d = noise
    # ARX/ARMAX: the noise enters through C/A; OE/BJ: through C/D after G.
    v = sps.lfilter(c, A if arx else d, e)
    return u, sps.lfilter(NUM, A, u) + v


def test_arx_recovers_coefficients_and_matches_phi_backslash_y() -> None:
    u, y = record(0, arx=True)
    m = fit_arx(u, y, 2, 2, 1)
    np.testing.assert_allclose(m.parameters, [-1.5, 0.7, 1.0, 0.5], atol=0.01)  # std <= 0.003
    assert m.noise_variance == pytest.approx(0.01, rel=0.1)
    t = np.arange(2, y.size)
    phi = np.column_stack([-y[t - 1], -y[t - 2], u[t - 1], u[t - 2]])
    np.testing.assert_allclose(m.parameters, np.linalg.lstsq(phi, y[t], rcond=None)[0],
                               rtol=1e-10)


def test_armax_recovers_c() -> None:
    u, y = record(1, noise=([1.0, -0.5], [1.0]), arx=True)
    m = fit_armax(u, y, 2, 2, 1, 1)
    np.testing.assert_allclose(m.parameters[:4], [-1.5, 0.7, 1.0, 0.5], atol=0.01)
    assert m.parameters[4] == pytest.approx(-0.5, abs=0.06)  # std 0.019
    assert 'prediction error' in m.method


def test_oe_is_unbiased_where_arx_is_not() -> None:
    # White noise of std 0.5 added to the output: the equation error of ARX is coloured and
    # correlated with its regressors. OE std errors here: b 0.01, f 0.002.
    u, y = record(2, std=0.5)
    oe = fit_oe(u, y, 2, 2, 1)
    np.testing.assert_allclose(oe.parameters, [1.0, 0.5, -1.5, 0.7], atol=0.04)
    np.testing.assert_allclose(oe.parameters[2:], [-1.5, 0.7], atol=0.01)
    arx = fit_arx(u, y, 2, 2, 1)
    assert abs(arx.parameters[0] + 1.5) > 0.05  # equation error: a1 pulled away


def test_bj_recovers_noise_model() -> None:
    u, y = record(3, noise=([1.0, 0.3], [1.0, -0.8]))
    m = fit_bj(u, y, 2, 1, 1, 2, 1)
    names = list(m.parameter_names)
    values = dict(zip(names, m.parameters))
    for name, true, tol in (('b0', 1.0, 0.02), ('b1', 0.5, 0.02), ('f1', -1.5, 0.01),
                            ('f2', 0.7, 0.01), ('c1', 0.3, 0.1), ('d1', -0.8, 0.07)):
        assert values[name] == pytest.approx(true, abs=tol), name


def test_conversions_transfer_function_and_innovation_form() -> None:
    u, y = record(4, noise=([1.0, -0.5], [1.0]), arx=True)
    m = fit_armax(u, y, 2, 2, 1, 1)
    tf = m.transfer_function()
    np.testing.assert_allclose(np.sort_complex(tf.poles()), np.sort_complex(np.roots(m.A)),
                               atol=1e-9)
    assert float(np.real(tf.dcgain())) == pytest.approx(m.B.sum() / m.A.sum(), rel=1e-9)
    ss, K = m.innovation_form()
    # The innovation form driven by (u, e) reproduces y = B/A u + C/A e sample by sample.
    e = np.nan_to_num(m.residuals)
    x = np.zeros(ss.n)
    out = np.empty(u.size)
    for k in range(u.size):
        out[k] = (ss.C @ x + ss.D @ [u[k]])[0] + e[k]
        x = ss.A @ x + ss.B[:, 0] * u[k] + K[:, 0] * e[k]
    direct = sps.lfilter(np.concatenate([[0.0], m.B]), m.A, u) + sps.lfilter(m.C, m.A, e)
    np.testing.assert_allclose(out, direct, atol=1e-9)
    assert ss.is_observable()


def test_stable_option_mirrors_an_unstable_pole() -> None:
    rng = np.random.default_rng(5)
    u = np.sign(rng.standard_normal(300))
    y = sps.lfilter([0.0, 0.1], [1.0, -1.01], u) + 0.01 * rng.standard_normal(300)
    assert not fit_arx(u, y, 1, 1, 1).is_stable()
    stable = fit_arx(u, y, 1, 1, 1, stable=True)
    assert stable.is_stable() and 'mirrored' in stable.method
    oe = fit_oe(u, y, 1, 1, 1, stable=True)
    assert np.all(np.abs(oe.poles()) < 1.0)


@pytest.mark.parametrize('criterion', ['fit', 'aic', 'fpe'])
def test_order_selection_finds_the_true_orders(criterion: str) -> None:
    u, y = record(6, arx=True)
    sel = select_order('arx', u, y, max_order=4, delays=range(4), criterion=criterion)
    assert len(sel.candidates) == 16
    assert sel.candidates[sel.chosen].orders == sel.model.orders
    assert sel.model.orders['nk'] == 1
    if criterion == 'fpe':
        # FPE, like AIC asymptotically, is not consistent: it may pick a larger order (here
        # na = 4 by 0.6 %), never a smaller one than the truth.
        assert sel.model.orders['na'] >= 2
    else:
        assert sel.model.orders['na'] == 2


def test_arx_delay_search() -> None:
    rng = np.random.default_rng(7)
    u = np.sign(rng.standard_normal(2000))
    y = sps.lfilter(np.concatenate([np.zeros(6), B]), A, u) + 0.05 * rng.standard_normal(2000)
    assert arx_delay(u, y, 12) == 6


def _coverage(intervals: list[np.ndarray], truth: np.ndarray) -> np.ndarray:
    inside = [(iv[:, 0] <= truth) & (truth <= iv[:, 1]) for iv in intervals]
    return np.mean(inside, axis=0)


def test_arx_95_percent_intervals_cover_in_monte_carlo() -> None:
    # 200 records of 500 samples (seeds 100..299): coverage per parameter must lie within
    # 3 binomial standard errors of 0.95 (sqrt(0.95 * 0.05 / 200) = 0.015): [0.904, 0.996].
    truth = np.array([-1.5, 0.7, 1.0, 0.5])
    intervals = []
    for seed in range(100, 300):
        u, y = record(seed, N=500, arx=True)
        intervals.append(fit_arx(u, y, 2, 2, 1).intervals(0.95))
    cover = _coverage(intervals, truth)
    assert np.all((cover >= 0.904) & (cover <= 0.996)), cover


def test_oe_95_percent_intervals_cover_in_monte_carlo() -> None:
    # 100 records of 500 samples (seeds 400..499; under 1 s), output error: 3 binomial standard
    # errors of 0.95 with 100 records give [0.885, 1.0].
    truth = np.array([1.0, 0.5, -1.5, 0.7])
    intervals = []
    for seed in range(400, 500):
        u, y = record(seed, N=500)
        intervals.append(fit_oe(u, y, 2, 2, 1).intervals(0.95))
    cover = _coverage(intervals, truth)
    assert np.all(cover >= 0.885), cover


def _sippy() -> object:
    try:
        import sippy_unipi
    except ImportError as err:  # pragma: no cover - depends on the environment
        pytest.skip(f'sippy-unipi is not installed ({err}); pip install -r requirements.txt')
    return sippy_unipi


def test_arx_equals_sippy() -> None:
    sippy = _sippy()
    u, y = record(8, arx=True)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        ref = sippy.system_identification(y, u, 'ARX', ARX_orders=[2, 2, 0])  # type: ignore
    mine = fit_arx(u, y, 2, 2, 1)  # SIPPY's theta = nk - 1
    np.testing.assert_allclose(mine.A, np.asarray(ref.DENOMINATOR[0][0])[:3], atol=1e-9)
    np.testing.assert_allclose(mine.B, np.asarray(ref.NUMERATOR[0][0])[:2], atol=1e-9)


def test_armax_agrees_with_sippy() -> None:
    # SIPPY's ILLS (iterative linear least squares) and this prediction-error fit minimize
    # nearly the same criterion: the coefficients agree to a fraction of their std errors.
    sippy = _sippy()
    u, y = record(9, noise=([1.0, -0.5], [1.0]), arx=True)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        ref = sippy.system_identification(y, u, 'ARMAX', ARMAX_orders=[2, 2, 1, 0],  # type: ignore
                                          ARMAX_mod='ILLS')
    mine = fit_armax(u, y, 2, 2, 1, 1)
    np.testing.assert_allclose(mine.A, np.asarray(ref.DENOMINATOR[0][0])[:3], atol=0.005)
    np.testing.assert_allclose(mine.B, np.asarray(ref.NUMERATOR[0][0])[:2], atol=0.005)
    c_ref = np.asarray(ref.NUMERATOR_H[0][0])[:2]
    assert mine.C[1] == pytest.approx(c_ref[1], abs=0.03)
