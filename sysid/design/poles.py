"""
Pole patterns for observer design: Butterworth poles (course convention) and the s -> z map.

The course's convention: order-n Butterworth poles with cut-off omega = 1/T, T = Tr/n, for
a response time Tr. Continuous poles map to the z-plane as z = exp(s Ts).

The Butterworth prototype is written out with numpy (the expression of
``scipy.signal.buttap``, compared with it in tests/sysid/test_placement.py) because the
observer node computes its poles at start-up, and importing scipy.signal there costs
about 0.8 s and 72 MB (it loads scipy.stats and scipy.optimize; bench/NOTES.md).
"""
from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_number, as_positive, as_vector
from sysid.errors import ConfigError

__all__ = ['OBSERVER_DESIGNS', 'as_poles', 'butterworth_poles', 'butterworth_polynomial',
           'check_stable', 'discrete_poles', 'observer_poles']

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]

OBSERVER_DESIGNS = ('butterworth', 'poles')


def _check_order_tr(order: int, Tr: float) -> None:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise ConfigError(f'order must be an integer >= 1 (the number of poles); got {order!r}')
    if as_number('Tr', Tr) <= 0:
        raise ConfigError(f'Tr must be a positive response time in seconds; got {Tr!r}')


def butterworth_poles(order: int, Tr: float) -> CArray:
    """
    Butterworth poles with cut-off omega = 1/T, T = Tr/order (course convention).

    The poles are those of ``scipy.signal.buttap(order)``, -exp(j pi m / (2 order)) for
    m = 1 - order, 3 - order, ..., order - 1 (unit circle, left half-plane, the middle one
    exactly real), scaled by omega [rad/s]. Tr = 2 s, order 2 gives s^2 + sqrt(2) s + 1.

    Parameters
    ----------
    order : int
        Number of poles, >= 1.
    Tr : float
        Response time [s], > 0.

    Returns
    -------
    (order,) complex ndarray
        Continuous-time poles [1/s], in conjugate pairs.

    """
    _check_order_tr(order, Tr)
    omega = order / float(Tr)
    steps = np.arange(1 - int(order), int(order), 2, dtype=float)
    prototype = -np.exp(1j * np.pi * steps / (2 * int(order)))
    return np.asarray(prototype * omega, dtype=complex)


def butterworth_polynomial(order: int, Tr: float) -> Array:
    """
    Monic Butterworth characteristic polynomial, descending powers of s.

    Parameters
    ----------
    order : int
        Degree, >= 1.
    Tr : float
        Response time [s], > 0; cut-off omega = order / Tr [rad/s].

    Returns
    -------
    (order+1,) ndarray
        Coefficients [1, a1, ..., a_order].

    """
    return np.asarray(np.real(np.poly(butterworth_poles(order, Tr))), dtype=float)


def as_poles(name: str, poles: Any, count: int | None = None, why: str = '') -> CArray:
    """Return poles as a complex vector; ConfigError unless finite and in conjugate pairs."""
    try:
        arr = np.atleast_1d(np.asarray(poles, dtype=complex)).reshape(-1)
    except (TypeError, ValueError) as err:
        raise ConfigError(f'{name} must be a list of numbers; got {poles!r}') from err
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f'{name} must be finite numbers; got {arr.tolist()!r}')
    if count is not None and arr.size != count:
        raise ConfigError(f'{name} must list exactly {count} pole{"s" if count != 1 else ""}'
                          f'{why}; got {arr.size}')
    tol = 1e-9 * max(1.0, float(np.max(np.abs(arr)))) if arr.size else 0.0
    unmatched = list(arr[np.abs(arr.imag) > tol])
    for pole in list(unmatched):
        if pole not in unmatched:
            continue
        unmatched.remove(pole)
        mates = [q for q in unmatched if abs(q - np.conj(pole)) <= tol]
        if not mates:
            raise ConfigError(f'{name} must come in complex-conjugate pairs; {pole} has no '
                              'partner')
        unmatched.remove(mates[0])
    return arr


def check_stable(name: str, poles: CArray, domain: str) -> None:
    """Raise ConfigError unless the poles are stable in ``domain`` ('s' or 'z')."""
    if domain == 's':
        bad = poles[poles.real >= 0]
        if bad.size:
            raise ConfigError(f'{name} must be stable continuous-time poles (Re(s) < 0); got '
                              f'{bad.tolist()!r}')
    elif domain == 'z':
        bad = poles[np.abs(poles) >= 1]
        if bad.size:
            raise ConfigError(f'{name} must be stable discrete-time poles (|z| < 1); got '
                              f'{bad.tolist()!r}')



def discrete_poles(poles_s: Any, dt: float) -> CArray:
    """
    Map stable continuous poles to the z-plane: z = exp(s dt).

    Parameters
    ----------
    poles_s : array_like
        Continuous-time poles [1/s], Re(s) < 0, complex ones in conjugate pairs.
    dt : float
        Sample period [s], > 0.

    Returns
    -------
    complex ndarray
        Discrete poles, same order.

    """
    dt = as_positive('dt', dt, 's (the sample period)')
    poles = as_poles('poles', poles_s)
    check_stable('poles', poles, 's')
    return np.asarray(np.exp(poles * dt), dtype=complex)


def observer_poles(*, design: str, dt: float, order: int | None = None, Tr: float | None = None,
                   poles_real: Any = (), poles_imag: Any = ()) -> CArray:
    """
    Discrete observer poles from a continuous design, mapped with :func:`discrete_poles`.

    Parameters
    ----------
    design : {'butterworth', 'poles'}
        'butterworth': :func:`butterworth_poles` (order, Tr); 'poles': the s-plane poles
        poles_real + j poles_imag.
    dt : float
        Sample period [s].
    order : int, optional
        Butterworth order (the model's plant order).
    Tr : float, optional
        Butterworth response time [s].
    poles_real, poles_imag : float or sequence of float
        Real and imaginary parts [1/s]; an empty poles_imag means all poles are real.

    Returns
    -------
    complex ndarray
        Discrete (z-plane) poles.

    """
    if design == 'butterworth':
        if order is None or Tr is None:
            raise ConfigError("design 'butterworth' needs order and Tr")
        return discrete_poles(butterworth_poles(order, Tr), dt)
    if design == 'poles':
        real = as_vector('poles_real', poles_real)
        imag = np.zeros(real.size) if np.size(poles_imag) == 0 else \
            as_vector('poles_imag', poles_imag, real.size)
        if real.size == 0:
            raise ConfigError("poles_real must list the observer poles for design 'poles'")
        return discrete_poles(real + 1j * imag, dt)
    raise ConfigError(f'design must be one of {", ".join(OBSERVER_DESIGNS)}; got {design!r}')

