"""Tests of sysid.validation: NRMSE fit percentage and residual whiteness."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps

from sysid.errors import DimensionError
from sysid.ident.validation.measures import input_correlation, nrmse_fit, whiteness_test


def test_nrmse_perfect_mean_and_known_value() -> None:
    y = np.array([1.0, 2.0, 3.0, 4.0])
    assert nrmse_fit(y, y) == pytest.approx(100.0)
    assert nrmse_fit(y, np.full(4, 2.5)) == pytest.approx(0.0)
    # ||y - y_hat|| = 1 (one sample off by 1), ||y - mean|| = sqrt(5): 100 (1 - 1/sqrt(5)).
    assert nrmse_fit(y, [1.0, 2.0, 3.0, 5.0]) == pytest.approx(100 * (1 - 1 / np.sqrt(5)))


def test_nrmse_can_be_negative_and_checks_sizes() -> None:
    y = np.array([1.0, 2.0, 3.0])
    assert nrmse_fit(y, -y) < 0
    with pytest.raises(DimensionError, match='y_hat must have 3 entries'):
        nrmse_fit(y, [1.0, 2.0])
    assert np.isnan(nrmse_fit(np.ones(3), np.ones(3)))


def test_white_noise_passes_and_ljung_box_matches_formula() -> None:
    e = np.random.default_rng(3).standard_normal(2000)
    res = whiteness_test(e, lags=20, alpha=0.01)
    centred = e - e.mean()
    r = np.array([centred[k:] @ centred[:-k] for k in range(1, 21)]) / (centred @ centred)
    q = 2000 * 2002 * np.sum(r ** 2 / (2000 - np.arange(1, 21)))
    assert res.ljung_box_q == pytest.approx(q)
    np.testing.assert_allclose(res.autocorr, r)
    assert res.bound == pytest.approx(2.5758 / np.sqrt(2000), rel=1e-4)
    # Seeded white noise: p-value is far from the 1 % level here (p > 0.05 for this seed).
    assert res.white and res.p_value > 0.05


def test_correlated_residuals_fail() -> None:
    e = np.random.default_rng(4).standard_normal(2000)
    ar1 = sps.lfilter([1.0], [1.0, -0.5], e)  # lag-1 correlation 0.5, bound is 0.058
    res = whiteness_test(ar1, lags=10)
    assert not res.white
    assert res.p_value < 1e-10
    assert res.autocorr[0] == pytest.approx(0.5, abs=0.05)
    assert res.outside >= 1


def test_whiteness_rejects_bad_lags() -> None:
    with pytest.raises(DimensionError, match='lags must be between 1 and N-1'):
        whiteness_test(np.ones(5), lags=5)


def test_input_correlation_finds_a_delayed_input() -> None:
    rng = np.random.default_rng(5)
    u = rng.standard_normal(3000)
    e = np.concatenate([np.zeros(3), u[:-3]]) + 0.1 * rng.standard_normal(3000)
    r = input_correlation(e, u, lags=6)
    assert int(np.argmax(np.abs(r))) == 3 and r[3] > 0.9
    assert np.all(np.abs(np.delete(r, 3)) < 4 / np.sqrt(3000))
