"""
Model validation: fit percentage (NRMSE) and residual whiteness tests.

Hand-written because scipy offers neither: the NRMSE fit percentage is MATLAB ``compare``'s
definition, and the Ljung-Box statistic is a few lines on top of the sample autocorrelation
(``scipy.stats.chi2`` gives its p-value; statsmodels, which has it, is not a dependency).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from sysid.checks import as_vector
from sysid.errors import DimensionError

__all__ = ['WhitenessResult', 'input_correlation', 'nrmse_fit', 'whiteness_test']

Array = NDArray[np.float64]


def nrmse_fit(y: ArrayLike, y_hat: ArrayLike) -> float:
    """
    Return the normalized-RMSE fit in percent, MATLAB ``compare``'s definition.

    fit = 100 (1 - ||y - y_hat|| / ||y - mean(y)||): 100 % is a perfect fit, 0 % is no better
    than the constant mean(y), and it is negative for a model worse than that.

    Parameters
    ----------
    y : (N,) array_like
        Measured output.
    y_hat : (N,) array_like
        Simulated (or predicted) output of the model, same units and samples as y.

    Returns
    -------
    float
        Fit [%]; NaN if y is constant (the denominator is zero).

    """
    meas = as_vector('y', y)
    model = as_vector('y_hat', y_hat, size=meas.size)
    spread = float(np.linalg.norm(meas - meas.mean()))
    if spread == 0.0:
        return float('nan')
    return 100.0 * (1.0 - float(np.linalg.norm(meas - model)) / spread)


@dataclass(frozen=True)
class WhitenessResult:
    """
    Outcome of :func:`whiteness_test`.

    Attributes
    ----------
    lags : int
        Number of lags h tested (lags 1..h).
    autocorr : (h,) ndarray
        Normalized autocorrelation r_k = c_k / c_0 of the residuals at lags 1..h.
    bound : float
        Two-sided bound z_(1-alpha/2) / sqrt(N) that white residuals stay inside.
    ljung_box_q : float
        Ljung-Box statistic Q = N (N+2) sum_k r_k^2 / (N-k).
    p_value : float
        P(chi2_h > Q): small means the residuals are correlated.
    white : bool
        True when p_value >= alpha (whiteness not rejected at level alpha).
    alpha : float
        Significance level used.

    """

    lags: int
    autocorr: Array
    bound: float
    ljung_box_q: float
    p_value: float
    white: bool
    alpha: float = 0.01

    @property
    def outside(self) -> int:
        """Number of lags whose autocorrelation leaves the bound."""
        return int(np.sum(np.abs(self.autocorr) > self.bound))


def _autocorr(x: Array, lags: int) -> Array:
    centred = x - x.mean()
    c0 = float(centred @ centred)
    if c0 == 0.0:
        return np.zeros(lags)
    return np.array([float(centred[k:] @ centred[:-k]) / c0 for k in range(1, lags + 1)])


def whiteness_test(residuals: ArrayLike, lags: int = 25, alpha: float = 0.01) -> WhitenessResult:
    """
    Test residuals for whiteness: autocorrelation bounds and the Ljung-Box test.

    Parameters
    ----------
    residuals : (N,) array_like
        Model residuals (e.g. the output error y - y_sim of the estimation data).
    lags : int
        Largest lag h tested; must be below N.
    alpha : float
        Significance level in (0, 1); the bound is z_(1-alpha/2)/sqrt(N).

    Returns
    -------
    WhitenessResult
        The chi-square reference has h degrees of freedom (no reduction for fitted
        parameters: those are input-dynamics parameters, not noise-model ones).

    """
    res = as_vector('residuals', residuals)
    n = res.size
    if not 0 < lags < n:
        raise DimensionError(f'lags must be between 1 and N-1 = {n - 1}; got {lags}')
    if not 0.0 < alpha < 1.0:
        raise DimensionError(f'alpha must be in (0, 1); got {alpha!r}')
    r = _autocorr(res, lags)
    k = np.arange(1, lags + 1)
    q = float(n * (n + 2) * np.sum(r ** 2 / (n - k)))
    p_value = float(stats.chi2.sf(q, lags))
    bound = float(stats.norm.ppf(1.0 - alpha / 2.0) / np.sqrt(n))
    return WhitenessResult(lags, r, bound, q, p_value, bool(p_value >= alpha), alpha)


def input_correlation(residuals: ArrayLike, u: ArrayLike, lags: int = 25) -> Array:
    """
    Return the normalized cross-correlation of residuals e and input u at lags 0..lags-1.

    r_eu(k) = sum_t e[t] u[t-k] / sqrt(sum e^2 sum u^2) (both centred). A model that
    explains all input-driven dynamics leaves |r_eu(k)| within about 2/sqrt(N).

    Parameters
    ----------
    residuals : (N,) array_like
        Residuals e.
    u : (N,) array_like
        Input on the same samples.
    lags : int
        Number of lags (0..lags-1), below N.

    Returns
    -------
    (lags,) ndarray
        Cross-correlation coefficients.

    """
    e = as_vector('residuals', residuals)
    inp = as_vector('u', u, size=e.size)
    if not 0 < lags < e.size:
        raise DimensionError(f'lags must be between 1 and N-1 = {e.size - 1}; got {lags}')
    e = e - e.mean()
    inp = inp - inp.mean()
    scale = float(np.sqrt((e @ e) * (inp @ inp)))
    if scale == 0.0:
        return np.zeros(lags)
    return np.array([float(e[k:] @ inp[:e.size - k]) / scale for k in range(lags)])
