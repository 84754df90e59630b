"""
Recursive identification of ARX models: least squares with forgetting, random-walk Kalman.

The two estimators are recursive least squares with a forgetting factor and a Kalman filter
whose parameters follow a random walk.

ARX model (A(q) y = B(q) u + e, ``na`` poles, ``nb`` input taps, ``delay`` whole samples
beyond the one of the zero-order hold):

    y_k = -a_1 y_{k-1} - ... - a_na y_{k-na} + b_1 u_{k-1-d} + ... + b_nb u_{k-nb-d} + e_k,

theta = [a_1 .. a_na, b_1 .. b_nb], phi_k the regressor. Both estimators implement the
estimator contract with the parameters as the state: ``step(u, y)`` returns a
:class:`RlsStep` whose ``x_post`` (= ``x_pred``, parameters are constant between samples)
is theta, ``P_post`` its covariance and ``innovation`` the prediction error
y_k - phi_k^T theta_{k-1}.

For first order (na = nb = 1) the ARX model is the sampled dx/dt = -x/T + K u(t - tau) with
tau = delay * Ts: -a_1 = exp(-Ts/T), T = -Ts / ln(-a_1), DC gain K*T = b_1 / (1 + a_1),
K = DC / T, with standard deviations by the delta method (:func:`first_order_from_arx`).
Written by hand: neither scipy nor python-control has recursive estimators.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_count, as_number, as_positive, as_vector
from sysid.errors import ConfigError

__all__ = ['AdaptationGate', 'FirstOrder', 'KalmanParameterTracker', 'RecursiveLeastSquares',
           'RlsStep', 'arx_parameter_names', 'first_order_from_arx']

Array = NDArray[np.float64]


def arx_parameter_names(na: int, nb: int) -> tuple[str, ...]:
    """Names a1.., b1.. of theta."""
    return tuple(f'a{i}' for i in range(1, na + 1)) + tuple(f'b{i}' for i in range(1, nb + 1))


@dataclass(frozen=True)
class FirstOrder:
    """
    First-order model dx/dt = -x/T + K u(t - tau) from a first-order ARX estimate.

    Attributes
    ----------
    T, K, dc_gain : float
        Time constant [s], input gain, DC gain K*T.
    T_std, K_std, dc_gain_std : float
        Their standard deviations (delta method).
    tau : float
        The delay [s] the ARX model was given.

    """

    T: float
    K: float
    dc_gain: float
    T_std: float
    K_std: float
    dc_gain_std: float
    tau: float


def first_order_from_arx(theta: Array, cov: Array, dt: float, delay: int) -> FirstOrder | None:
    """
    T, K and the DC gain of a first-order ARX estimate; None unless 0 < -a_1 < 1.

    Parameters
    ----------
    theta : (2,) ndarray
        [a_1, b_1].
    cov : (2, 2) ndarray
        Their covariance.
    dt : float
        Sample period [s].
    delay : int
        Input delay [samples] beyond the hold.

    """
    a1, b1 = float(theta[0]), float(theta[1])
    pole = -a1
    if not 0.0 < pole < 1.0:
        return None
    T = -dt / math.log(pole)
    dc = b1 / (1.0 - pole)
    K = dc / T
    # Gradients with respect to (a1, b1).
    dT = np.array([-dt / (pole * math.log(pole) ** 2), 0.0])
    ddc = np.array([-b1 / (1.0 - pole) ** 2, 1.0 / (1.0 - pole)])
    dK = ddc / T - dc * dT / T ** 2
    var = [float(g @ cov @ g) for g in (dT, dK, ddc)]
    T_std, K_std, dc_std = (math.sqrt(max(v, 0.0)) for v in var)
    return FirstOrder(T=T, K=K, dc_gain=dc, T_std=T_std, K_std=K_std, dc_gain_std=dc_std,
                      tau=delay * dt)


@dataclass(frozen=True)
class RlsStep:
    """
    Result of one recursive step (the estimator contract, parameters as the state).

    Attributes
    ----------
    x_post, x_pred : (d,) ndarray
        theta after the update (the same vector: parameters are constant between samples).
    P_post : (d, d) ndarray
        Covariance of theta.
    innovation : (1,) ndarray
        Prediction error y_k - phi_k^T theta_{k-1} (NaN before the regressor is full or
        without a measurement).
    std : (d,) ndarray
        Standard deviations of theta.
    sigma2 : float
        Equation-error variance estimate.
    updated : bool
        False while the regressor still lacks past samples, or without a measurement.

    """

    x_post: Array
    x_pred: Array
    P_post: Array
    innovation: Array
    std: Array
    sigma2: float
    updated: bool


class _ArxRecursion:
    """Regressor bookkeeping shared by both recursive estimators."""

    def __init__(self, na: Any, nb: Any, delay: Any, dt: Any, theta0: Any) -> None:
        self.na = as_count('order.na', na, low=1)
        self.nb = as_count('order.nb', nb, low=1)
        self.delay = as_count('delay', delay)
        self.dt = as_positive('Ts', dt, 's')
        self.names = arx_parameter_names(self.na, self.nb)
        d = self.na + self.nb
        self.theta = np.zeros(d) if theta0 is None else as_vector('theta0', theta0, d)
        self.updates = 0
        self._ys: deque[float] = deque(maxlen=self.na)
        self._us: deque[float] = deque(maxlen=self.nb + self.delay)

    def regressor(self) -> Array | None:
        if len(self._ys) < self.na or len(self._us) < self.nb + self.delay:
            return None
        ys = list(self._ys)[::-1]                        # y_{k-1}, y_{k-2}, ...
        us = list(self._us)[::-1][self.delay:self.delay + self.nb]   # u_{k-1-d}, ...
        return np.array([-v for v in ys] + us)

    def remember(self, u: float, y: float | None) -> None:
        # A missing y breaks the regressor: start filling it again.
        if y is None:
            self._ys.clear()
        else:
            self._ys.append(y)
        self._us.append(u)

    def first_order(self, cov: Array) -> FirstOrder | None:
        """T, K, DC gain for a first-order model, else None."""
        if self.na != 1 or self.nb != 1:
            return None
        return first_order_from_arx(self.theta, cov, self.dt, self.delay)


class RecursiveLeastSquares(_ArxRecursion):
    """
    Recursive least squares with exponential forgetting.

    theta_k = theta_{k-1} + L_k e_k,  L_k = P phi / (lambda + phi^T P phi),
    P_k = (P - L_k phi^T P) / lambda,  e_k = y_k - phi_k^T theta_{k-1}.

    The reported covariance is sigma2 * C_k with C_k = (I - L phi^T) C (I - L phi^T)^T + L L^T
    (C_0 = P0): the covariance of theta if theta were constant and the equation errors white
    with variance sigma2; with lambda = 1 it equals sigma2 P. sigma2 is the lambda-weighted
    mean of e_k^2 / (1 + phi^T C_{k-1} phi).

    Parameters
    ----------
    na, nb : int
        Numbers of a and b parameters (>= 1).
    delay : int
        Input delay [samples] beyond the hold.
    dt : float
        Sample period [s].
    forgetting : float
        lambda in (0, 1]; memory about 1 / (1 - lambda) samples.
    P0 : float
        Initial P = P0 I (large: little trust in theta0).
    theta0 : (na + nb,) array_like, optional
        Initial parameters, default zeros.

    """

    def __init__(self, na: Any = 1, nb: Any = 1, delay: Any = 0, dt: Any = 1.0,
                 forgetting: Any = 0.99, P0: Any = 1e4, theta0: Any = None) -> None:
        super().__init__(na, nb, delay, dt, theta0)
        self.set_forgetting(forgetting)
        d = self.theta.size
        p0 = as_positive('P0', P0)
        self._P = p0 * np.eye(d)
        self._C = p0 * np.eye(d)
        self._s, self._w = 0.0, 0.0

    @property
    def forgetting(self) -> float:
        """The forgetting factor lambda."""
        return self._lam

    def set_forgetting(self, forgetting: Any) -> None:
        """Change lambda from the next step on."""
        lam = as_number('forgetting', forgetting)
        if not 0.0 < lam <= 1.0:
            raise ConfigError(f'forgetting must be in (0, 1]; got {forgetting!r}')
        self._lam = lam

    @property
    def sigma2(self) -> float:
        """Equation-error variance estimate (NaN before the first update)."""
        return self._s / self._w if self._w > 0 else math.nan

    def covariance(self) -> Array:
        """Covariance of theta, (d, d)."""
        s2 = self.sigma2
        return (s2 if np.isfinite(s2) else 1.0) * self._C

    def step(self, u: Any, y: Any) -> RlsStep:
        """
        Update with sample k (u_k, y_k); y None skips the update.

        Parameters
        ----------
        u : (1,) array_like or float
            Input u_k.
        y : (1,) array_like, float or None
            Output y_k.

        """
        u_k = float(as_vector('u', u, 1)[0]) if np.ndim(u) else as_number('u', u)
        y_k = None if y is None else (float(as_vector('y', y, 1)[0]) if np.ndim(y)
                                      else as_number('y', y))
        phi = self.regressor() if y_k is not None else None
        e = math.nan
        if phi is not None and y_k is not None:
            lam, P, C = self._lam, self._P, self._C
            e = y_k - float(phi @ self.theta)
            Pphi = P @ phi
            gain = Pphi / (lam + float(phi @ Pphi))
            scale = 1.0 + float(phi @ C @ phi)
            self.theta = self.theta + gain * e
            P = (P - np.outer(gain, Pphi)) / lam
            self._P = 0.5 * (P + P.T)
            Imk = np.eye(phi.size) - np.outer(gain, phi)
            C = Imk @ C @ Imk.T + np.outer(gain, gain)
            self._C = 0.5 * (C + C.T)
            self._s = lam * self._s + e * e / scale
            self._w = lam * self._w + 1.0
            self.updates += 1
        self.remember(u_k, y_k)
        cov = self.covariance()
        return RlsStep(x_post=self.theta.copy(), x_pred=self.theta.copy(), P_post=cov,
                       innovation=np.array([e]), std=np.sqrt(np.clip(np.diag(cov), 0, None)),
                       sigma2=self.sigma2, updated=phi is not None)


class KalmanParameterTracker(_ArxRecursion):
    """
    Kalman filter for ARX parameters that follow a random walk.

    theta_k = theta_{k-1} + w_k, w ~ N(0, q I) per sample; y_k = phi_k^T theta_k + e_k,
    e ~ N(0, r). P is the covariance of theta directly.

    Parameters
    ----------
    na, nb, delay, dt, theta0
        As for :class:`RecursiveLeastSquares`.
    q : float
        Random-walk variance per sample of each parameter, >= 0.
    r : float
        Equation-error variance, > 0.
    P0 : float
        Initial covariance P0 I.

    """

    def __init__(self, na: Any = 1, nb: Any = 1, delay: Any = 0, dt: Any = 1.0,
                 q: Any = 1e-6, r: Any = 1e-2, P0: Any = 1e2, theta0: Any = None) -> None:
        super().__init__(na, nb, delay, dt, theta0)
        self.q = as_number('q', q)
        if self.q < 0:
            raise ConfigError(f'q must be >= 0; got {q!r}')
        self.r = as_positive('r', r)
        self._P = as_positive('P0', P0) * np.eye(self.theta.size)

    def covariance(self) -> Array:
        """Covariance of theta, (d, d)."""
        return self._P.copy()

    def step(self, u: Any, y: Any) -> RlsStep:
        """Update with sample k (u_k, y_k); y None only lets the covariance grow."""
        u_k = float(as_vector('u', u, 1)[0]) if np.ndim(u) else as_number('u', u)
        y_k = None if y is None else (float(as_vector('y', y, 1)[0]) if np.ndim(y)
                                      else as_number('y', y))
        phi = self.regressor() if y_k is not None else None
        P = self._P + self.q * np.eye(self.theta.size)
        e = math.nan
        if phi is not None and y_k is not None:
            e = y_k - float(phi @ self.theta)
            S = float(phi @ P @ phi) + self.r
            gain = P @ phi / S
            self.theta = self.theta + gain * e
            Imk = np.eye(phi.size) - np.outer(gain, phi)
            P = Imk @ P @ Imk.T + self.r * np.outer(gain, gain)
            self.updates += 1
        self._P = 0.5 * (P + P.T)
        self.remember(u_k, y_k)
        return RlsStep(x_post=self.theta.copy(), x_pred=self.theta.copy(), P_post=self._P.copy(),
                       innovation=np.array([e]), std=np.sqrt(np.diag(self._P)), sigma2=self.r,
                       updated=phi is not None)


class AdaptationGate:
    """
    When a recursive first-order estimate may retune a running filter.

    A model passes when (1) it is a valid first-order model (0 < -a_1 < 1), (2) the
    estimator has made at least ``min_updates`` updates since it (re)started, (3) it is
    confident: the relative standard deviations of T and K are below ``max_rel_std``,
    (4) at least ``min_interval`` seconds of sample time have passed since the last model
    passed (rate limit), and (5) T or K differs from the last model passed by more than
    ``min_change`` (relative), so the filter is not rebuilt for noise.

    Parameters
    ----------
    max_rel_std : float
        Largest relative standard deviation of T and K, > 0.
    min_interval : float
        Shortest time between two models [s of sample time], >= 0.
    min_change : float
        Smallest relative change of T or K worth sending, >= 0.
    min_updates : int
        Updates needed before the first model, >= 0.

    """

    def __init__(self, max_rel_std: Any = 0.02, min_interval: Any = 5.0,
                 min_change: Any = 0.02, min_updates: Any = 100) -> None:
        self.max_rel_std = as_positive('adapt.max_rel_std', max_rel_std)
        self.min_interval = as_number('adapt.min_interval', min_interval)
        self.min_change = as_number('adapt.min_change', min_change)
        self.min_updates = as_count('adapt.min_updates', min_updates)
        if self.min_interval < 0 or self.min_change < 0:
            raise ConfigError('adapt.min_interval and adapt.min_change must be >= 0; got '
                              f'{min_interval!r}, {min_change!r}')
        self.last: FirstOrder | None = None
        self._last_time = -math.inf

    def offer(self, model: FirstOrder | None, updates: int, time: float) -> FirstOrder | None:
        """
        Return the model if it passes the gate (and remember it), else None.

        Parameters
        ----------
        model : FirstOrder or None
            The current estimate.
        updates : int
            Updates since the estimator (re)started.
        time : float
            Sample time of the estimate [s].

        """
        if model is None or updates < self.min_updates:
            return None
        if model.T_std > self.max_rel_std * model.T or \
                model.K_std > self.max_rel_std * abs(model.K):
            return None
        if time - self._last_time < self.min_interval:
            return None
        if self.last is not None and \
                abs(model.T / self.last.T - 1.0) <= self.min_change and \
                abs(model.K / self.last.K - 1.0) <= self.min_change:
            return None
        self.last, self._last_time = model, time
        return model
