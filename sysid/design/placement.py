"""
Observer gains by pole placement: Ackermann's formula (one output), scipy's place_poles (more).

The gain is the prior/predictor form: the estimation error obeys e(k+1) = (A - L C) e(k)
(discrete) or de/dt = (A - L C) e (continuous), by duality on (A^T, C^T).

Ackermann's formula is written here with numpy instead of calling ``control.acker``: the
observer node places its poles at start-up, and importing python-control there loads
scipy.signal and matplotlib: about 1 s and 107 MB on top of a bare rclpy node, 0.4 s and
37 MB even after scipy.stats (bench/NOTES.md).
It is the formula ``control.acker`` evaluates (tests/sysid/test_placement.py compares
them). More outputs use ``scipy.signal.place_poles`` (method 'YT'), which is what
``control.place`` calls, imported only then.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_matrix, as_vector
from sysid.design.poles import as_poles, check_stable
from sysid.errors import ConfigError
from sysid.models.statespace import observability_matrix, require_observable

__all__ = ['gain_from_polynomial', 'luenberger_gain']

Array = NDArray[np.float64]


def luenberger_gain(A: Any, C: Any, poles: Any, *, domain: str | None = None) -> Array:
    """
    Observer gain L with eig(A - L C) = poles, by duality on (A^T, C^T).

    One output uses Ackermann's formula (:func:`gain_from_polynomial` on the polynomial
    with these roots, as ``control.acker`` does; handles repeated poles), more outputs
    ``scipy.signal.place_poles`` with method 'YT' (what ``control.place`` runs). The gain
    is the prior/predictor form: the estimation error obeys e(k+1) = (A - L C) e(k)
    (discrete) or de/dt = (A - L C) e (continuous).

    Parameters
    ----------
    A : (n, n) array_like
        State matrix.
    C : (p, n) array_like
        Output matrix.
    poles : (n,) array_like
        Desired observer poles, complex ones in conjugate pairs.
    domain : {'s', 'z', None}
        If 's' (continuous) or 'z' (discrete), also check the poles are stable.

    Returns
    -------
    L : (n, p) ndarray
        Observer gain.

    """
    a = as_matrix('A', A)
    n = a.shape[0]
    c = as_matrix('C', C, cols=n)
    pl = as_poles('poles', poles, n, f' (one per state, n = {n})')
    if domain is not None:
        check_stable('poles', pl, domain)
    require_observable(a, c, 'observer')
    if c.shape[0] == 1:
        return _ackermann(a, c, np.real(np.poly(pl)))
    # Here, not at the top: a single-output observer starts without scipy.signal.
    from scipy.signal import place_poles
    try:
        gain = place_poles(a.T, c.T, pl, method='YT').gain_matrix
    except (ValueError, np.linalg.LinAlgError) as err:
        raise ConfigError(f'poles cannot be placed for this (A, C): {err}') from err
    return np.asarray(np.real(gain), dtype=float).T.reshape(n, c.shape[0])


def gain_from_polynomial(A: Any, C: Any, coeffs: Any) -> Array:
    """
    Single-output observer gain from the characteristic polynomial (Ackermann's formula).

    L = phi(A) O^-1 [0 ... 0 1]^T with phi(s) = s^n + a1 s^(n-1) + ... + an and O the
    observability matrix [C; C A; ...; C A^(n-1)]. python-control's ``acker`` takes poles,
    not polynomial coefficients; this keeps the course's rounded coefficients (e.g.
    [1, 1.41, 1]) exact. :func:`luenberger_gain` uses the same formula for one output.

    Parameters
    ----------
    A : (n, n) array_like
        State matrix.
    C : (1, n) array_like
        Output matrix of the single output.
    coeffs : (n+1,) array_like
        Characteristic polynomial of A - L C, descending powers (normalised to monic).

    Returns
    -------
    L : (n, 1) ndarray
        Observer gain.

    """
    a = as_matrix('A', A)
    n = a.shape[0]
    c = as_matrix('C', C, cols=n)
    if c.shape[0] != 1:
        raise ConfigError(f'gain_from_polynomial needs one output; C has {c.shape[0]} rows '
                          '(use luenberger_gain with poles instead)')
    poly = as_vector('coeffs', coeffs, n + 1)
    if poly[0] == 0:
        raise ConfigError('coeffs must start with a non-zero leading coefficient')
    require_observable(a, c, 'observer')
    return _ackermann(a, c, poly / poly[0])


def _ackermann(a: Array, c: Array, poly: Array) -> Array:
    """L = phi(A) O^-1 e_n for the monic polynomial ``poly`` of an observable (A, c), p = 1."""
    n = a.shape[0]
    phi = np.zeros_like(a)
    for coef in poly:  # Horner: phi = (...((A + a1 I) A + a2 I) ...)
        phi = phi @ a + coef * np.eye(n)
    unit = np.zeros(n)
    unit[-1] = 1.0
    try:
        weights = np.linalg.solve(observability_matrix(a, c), unit)
    except np.linalg.LinAlgError as err:
        raise ConfigError(f'poles cannot be placed for this (A, C): {err}') from err
    return np.asarray(phi @ weights, dtype=float).reshape(n, 1)

