"""
Chi-square quantiles for integer degrees of freedom, for the innovation gate and NIS monitor.

Written with the math module instead of calling ``scipy.stats.chi2`` (or scipy.special's
``chdtri`` and ``gammaincinv``, which it calls) because a node computes its gate threshold
at start-up, and importing scipy.special costs it about 0.18 s and 23 MB there (most of it
scipy's own start-up; bench/NOTES.md). For k degrees of freedom (an integer: the NIS of p
outputs, or the sum of N of them) the tail has a closed form,

    P(X > x) = erfc(sqrt(x/2)) [k odd] + sum_i exp(-x/2) (x/2)^(i + s) / Gamma(i + s + 1),

i = 0 .. floor(k/2) - 1, with s = 0 for even k and 1/2 for odd k; below the mean the
lower tail P(X <= x) comes from its own series (no cancellation in 1 - tail). The quantile
is found by safeguarded Newton steps on the logarithm of the tail.
tests/sysid/test_startup_numerics.py compares it with scipy.stats.chi2.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sysid.errors import ConfigError

__all__ = ['chi2_cdf', 'chi2_isf', 'chi2_ppf', 'chi2_sf']

#: Newton steps before the bisection bracket alone decides (it halves every step).
_MAX_STEPS = 200


def chi2_sf(x: float, dof: int) -> float:
    """P(X > x) for X chi-square with ``dof`` (integer >= 1) degrees of freedom."""
    if x <= 0.0:
        return 1.0
    half = 0.5 * x
    log_half = math.log(half)
    if dof % 2:
        total, shift = math.erfc(math.sqrt(half)), 0.5
        terms = (dof - 1) // 2
    else:
        total, shift = 0.0, 0.0
        terms = dof // 2
    if terms:
        # Summed relative to the largest term: for tails near 1e-300 single terms would
        # fall below the smallest normal float and lose their digits.
        logs = [-half + (i + shift) * log_half - math.lgamma(i + shift + 1.0)
                for i in range(terms)]
        top = max(logs)
        total += math.exp(top) * math.fsum(math.exp(value - top) for value in logs)
    return min(total, 1.0)


def chi2_cdf(x: float, dof: int) -> float:
    """P(X <= x) for X chi-square with ``dof`` (integer >= 1) degrees of freedom."""
    if x <= 0.0:
        return 0.0
    half, shape = 0.5 * x, 0.5 * dof
    if half >= shape + 1.0:
        return 1.0 - chi2_sf(x, dof)
    # P(a, z) = z^a e^-z / Gamma(a + 1) * sum_j z^j / ((a + 1) ... (a + j)), a = k/2, z = x/2:
    # every term positive, and for z < a + 1 they shrink at least geometrically.
    term, total, j = 1.0, 1.0, 0
    while term > np.finfo(float).eps * total:
        j += 1
        term *= half / (shape + j)
        total += term
    return min(total * math.exp(shape * math.log(half) - half - math.lgamma(shape + 1.0)), 1.0)


def _log_pdf(x: float, dof: int) -> float:
    k2 = 0.5 * dof
    return (k2 - 1.0) * math.log(x) - 0.5 * x - k2 * math.log(2.0) - math.lgamma(k2)


def _quantile(tail: float, dof: int, lower: bool) -> float:
    """Return x with P(X > x) = tail (lower False) or P(X <= x) = tail (lower True)."""
    def probability(x: float) -> float:
        return chi2_cdf(x, dof) if lower else chi2_sf(x, dof)

    def too_low(x: float) -> bool:  # the quantile lies above x
        return probability(x) < tail if lower else probability(x) > tail

    low, high = 0.0, max(1.0, float(dof))
    if lower:
        # P(X <= x) <= (x/2)^(k/2) / Gamma(k/2 + 1) (the series' first term, e^-z times a
        # sum below e^z), so this x is at most the quantile: a lower end of the bracket
        # close to it for small probabilities, where bisection from 0 would take long.
        shape = 0.5 * dof
        guess = 2.0 * math.exp((math.log(tail) + math.lgamma(shape + 1.0)) / shape)
        if guess < np.finfo(float).tiny:
            return 0.0  # the quantile is below the smallest normal float
        if guess < high:
            low, high = guess, 2.0 * guess
    while too_low(high):
        low, high = high, 2.0 * high
    x = 0.5 * (low + high)
    for _ in range(_MAX_STEPS):
        prob = probability(x)
        if prob == tail:
            return x
        if (prob < tail) == lower:
            low = x
        else:
            high = x
        # Newton on log P (nearly linear in x in either tail, where P itself is not);
        # bisect where the step would leave the bracket or P or the density underflows.
        density = math.exp(_log_pdf(x, dof))
        candidate = 0.5 * (low + high)
        if prob > 0.0 and density > 0.0:
            newton = x + (math.log(tail) - math.log(prob)) * prob / density * (1 if lower else -1)
            if low < newton < high:
                candidate = newton
        if abs(candidate - x) <= 4.0 * np.finfo(float).eps * x:
            return candidate
        x = candidate
    return x


def _check(prob: float, dof: int, what: str) -> None:
    if isinstance(dof, bool) or int(dof) != dof or dof < 1:
        raise ConfigError(f'chi-square degrees of freedom must be an integer >= 1; got {dof!r}')
    if not 0.0 < prob < 1.0:
        raise ConfigError(f'the chi-square {what} probability must be in (0, 1); got {prob!r}')


def chi2_isf(tail: float, dof: int) -> float:
    """
    Chi-square quantile x with P(X > x) = tail (``scipy.stats.chi2.isf``).

    Parameters
    ----------
    tail : float
        Upper-tail probability, 0 < tail < 1.
    dof : int
        Degrees of freedom, an integer >= 1.

    Returns
    -------
    float
        The quantile; 23.93 for tail 1e-6 and one degree of freedom.

    """
    _check(tail, dof, 'tail')
    if tail > 0.5:  # below the median: the lower tail 1 - tail has its own series
        return _quantile(1.0 - float(tail), int(dof), lower=True)
    return _quantile(float(tail), int(dof), lower=False)


def chi2_ppf(prob: Any, dof: int) -> NDArray[np.float64]:
    """
    Chi-square quantiles x with P(X <= x) = prob (``scipy.stats.chi2.ppf``).

    Parameters
    ----------
    prob : float or array_like
        Lower-tail probabilities, each in (0, 1).
    dof : int
        Degrees of freedom, an integer >= 1.

    Returns
    -------
    ndarray
        The quantiles, shaped like ``prob``.

    """
    probs = np.asarray(prob, dtype=float)
    out = np.empty(probs.shape)
    for index, value in np.ndenumerate(probs):
        _check(float(value), dof, 'lower-tail')
        out[index] = _quantile(float(value), int(dof), lower=True)
    return out
