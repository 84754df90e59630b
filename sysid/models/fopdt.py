"""
The first-order-plus-dead-time (FOPDT) model dx/dt = -x/T + K u(t - tau), y = x.

Its DC gain is K*T and its transfer function K*T/(T s + 1) e^(-tau s). It is sampled
exactly with a zero-order hold, fractional delays included:
x[k+1] = a x[k] + b1 u[k-d] + b2 u[k-d-1].
"""
from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sysid.checks import as_number, as_positive
from sysid.errors import ConfigError
from sysid.models.statespace import LinearModel
from sysid.timebase import split_samples

__all__ = ['first_order_plus_dead_time', 'fopdt_coefficients', 'simulate_fopdt']

Array = NDArray[np.float64]


def fopdt_coefficients(T: float, K: float, tau: float, dt: float,
                       prefix: str = '') -> tuple[float, float, float, int]:
    """
    Exact ZOH sampling of dx/dt = -x/T + K u(t - tau), fractional delays included.

    Returns (a, b1, b2, d) of x[k+1] = a x[k] + b1 u[k-d] + b2 u[k-d-1], where d and the
    fractional part tau - d*dt come from :func:`sysid.timebase.split_samples`, and b2 is
    the share of the input held over that fraction (b2 = 0 when tau is a whole number of
    samples). ``prefix`` is put before T, K and tau in error messages (e.g. 'model.').

    """
    T, K, tau = (as_number(f'{prefix}{name}', value)
                 for name, value in (('T', T), ('K', K), ('tau', tau)))
    dt = as_positive('dt', dt, 's (the sample period)')
    if T <= 0:
        raise ConfigError(f'{prefix}T must be a positive time constant in seconds; got {T!r}')
    if tau < 0:
        raise ConfigError(f'{prefix}tau must be a non-negative delay in seconds; got {tau!r}')
    d, frac = split_samples(tau, dt)
    a = float(np.exp(-dt / T))
    b1 = K * T * (1.0 - np.exp(-(dt - frac) / T))
    b2 = K * T * np.exp(-(dt - frac) / T) * (1.0 - np.exp(-frac / T))
    return a, float(b1), float(b2), d


def first_order_plus_dead_time(T: float, K: float, tau: float, dt: float,
                               input_name: str = 'u', output_name: str = 'y',
                               prefix: str = '') -> LinearModel:
    """
    Discrete model of dx/dt = -x/T + K u(t - tau), y = x, sampled exactly with ZOH at dt.

    The DC gain is K*T and the transfer function K*T/(T s + 1) e^(-tau s). The delay becomes
    shift states holding past inputs: tau = 3 s at dt = 0.1 s gives 30 delay states. A delay
    that is not a whole number of samples takes one more delay state, and the input held
    over the fractional part enters through it (see :func:`fopdt_coefficients`).

    Parameters
    ----------
    T : float
        Time constant [s], > 0.
    K : float
        Input gain [output units per input unit per s]; the DC gain is K*T.
    tau : float
        Input delay [s], >= 0.
    dt : float
        Sample period [s], > 0.
    input_name, output_name : str
        Signal names.
    prefix : str
        Put before T, K and tau in error messages, e.g. 'model.'.

    """
    a, b1, b2, d = fopdt_coefficients(T, K, tau, dt, prefix)
    base = LinearModel.from_matrices([[a]], [[1.0]], [[1.0]], dt=dt, state_names=[output_name],
                                     input_names=[input_name], output_names=[output_name])
    taps = d + (1 if b2 else 0)
    if taps == 0:
        return replace(base, B=np.array([[b1]]))
    model = base.with_input_delay(taps)
    a_aug = np.array(model.A)
    b_aug = np.array(model.B)
    a_aug[0, 1:] = 0.0
    if d == 0:
        b_aug[0, 0] = b1
    else:
        a_aug[0, d] = b1
    if b2:
        a_aug[0, d + 1] = b2
    return replace(model, A=a_aug, B=b_aug)


def simulate_fopdt(T: float, K: float, tau: float, x0: float, u: ArrayLike, dt: float,
                   start: int = 0) -> Array:
    """
    Simulate the exactly sampled FOPDT model from sample ``start`` on.

    x[start] = x0 and x[k+1] = a x[k] + b1 u[k-d] + b2 u[k-d-1]; inputs before sample 0
    are taken as zero (a plant at rest), which matters only while k - d - 1 < 0.

    Parameters
    ----------
    T, K, tau : float
        Time constant [s], input gain, delay [s].
    x0 : float
        State (= noise-free output) at sample ``start``.
    u : (N,) array_like
        Input, held over each sample.
    dt : float
        Sample period [s].
    start : int
        First simulated sample.

    Returns
    -------
    (N - start,) ndarray
        Simulated output y_sim[start:].

    """
    inp = np.asarray(u, dtype=float).reshape(-1)
    a, b1, b2, d = fopdt_coefficients(T, K, tau, dt)
    padded = np.concatenate([np.zeros(d + 1), inp])
    # u[k-d], u[k-d-1] for k = start..N-2, as slices of the padded input (no gather).
    forcing = b1 * padded[start + 1:inp.size] + b2 * padded[start:inp.size - 1]
    # a^s as exp(s log a): the vectorized exp, far faster than a float power over 10^6
    # samples, equal to round-off.
    if a > 0.0:
        out = np.exp(np.arange(inp.size - start) * math.log(a))
    else:  # exp(-dt/T) underflowed (T below dt/745): a^0 = 1, every later power 0
        out = np.zeros(inp.size - start)
        out[:1] = 1.0
    out *= x0
    if forcing.size:
        from scipy import signal as sps  # here: building a model needs no scipy.signal
        out[1:] += sps.lfilter([1.0], [1.0, -a], forcing)
    return np.asarray(out, dtype=float)
