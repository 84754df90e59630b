"""
Luenberger observers: pole placement, Butterworth pole patterns, discrete current observer.

The observer error obeys e(k+1) = (A - L C) e(k) for the prior estimate, with the poles
placed by python-control (``acker`` for one output, ``place`` otherwise). The discrete
observer runs in current (filter) form, like the Kalman filter:
x(k|k) = x(k|k-1) + M (y - C x(k|k-1) - D u), x(k+1|k) = A x(k|k) + B u, L = A M.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import control
import numpy as np
from numpy.typing import NDArray
import scipy.signal

from sysid.checks import as_matrix, as_number, as_vector
from sysid.errors import ConfigError
from sysid.models import LinearModel, require_observable
from sysid.pairing import hold_missing_inputs
from sysid.simulate import input_array

__all__ = ['LuenbergerObserver', 'OBSERVER_DESIGNS', 'ObserverRun', 'ObserverStep',
           'butterworth_poles', 'butterworth_polynomial', 'discrete_poles',
           'gain_from_polynomial', 'luenberger_gain', 'observer_poles', 'run_observer']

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

    The poles are ``scipy.signal.buttap(order)`` (unit circle, left half-plane) scaled by
    omega [rad/s]. Tr = 2 s, order 2 gives s^2 + sqrt(2) s + 1.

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
    _, poles, _ = scipy.signal.buttap(int(order))
    return np.asarray(poles * omega, dtype=complex)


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


def _as_poles(name: str, poles: Any, count: int | None = None, why: str = '') -> CArray:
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


def _check_stable(name: str, poles: CArray, domain: str) -> None:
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


def luenberger_gain(A: Any, C: Any, poles: Any, *, domain: str | None = None) -> Array:
    """
    Observer gain L with eig(A - L C) = poles, by duality on (A^T, C^T).

    One output uses ``control.acker`` (handles repeated poles), more outputs
    ``control.place``. The gain is the prior/predictor form: the estimation error obeys
    e(k+1) = (A - L C) e(k) (discrete) or de/dt = (A - L C) e (continuous).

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
    pl = _as_poles('poles', poles, n, f' (one per state, n = {n})')
    if domain is not None:
        _check_stable('poles', pl, domain)
    require_observable(a, c, 'observer')
    try:
        if c.shape[0] == 1:
            gain = control.acker(a.T, c.T, pl)
        else:
            gain = control.place(a.T, c.T, pl)
    except (ValueError, np.linalg.LinAlgError) as err:
        raise ConfigError(f'poles cannot be placed for this (A, C): {err}') from err
    return np.asarray(np.real(gain), dtype=float).T.reshape(n, c.shape[0])


def gain_from_polynomial(A: Any, C: Any, coeffs: Any) -> Array:
    """
    Single-output observer gain from the characteristic polynomial (Ackermann's formula).

    L = phi(A) O^-1 [0 ... 0 1]^T with phi(s) = s^n + a1 s^(n-1) + ... + an and
    O = ``control.obsv(A, C)``. Written by hand over ``control.obsv`` because
    python-control's ``acker`` takes poles, not polynomial coefficients; this keeps the
    course's rounded coefficients (e.g. [1, 1.41, 1]) exact.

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
    poly = poly / poly[0]
    require_observable(a, c, 'observer')
    phi = np.zeros_like(a)
    for coef in poly:  # Horner: phi = (...((A + a1 I) A + a2 I) ...)
        phi = phi @ a + coef * np.eye(n)
    unit = np.zeros(n)
    unit[-1] = 1.0
    obs = np.asarray(control.obsv(a, c), dtype=float)
    return np.asarray(phi @ np.linalg.solve(obs, unit), dtype=float).reshape(n, 1)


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
    if not (np.isfinite(dt) and dt > 0):
        raise ConfigError(f'Ts must be a positive number of seconds; got {dt!r}')
    poles = _as_poles('poles', poles_s)
    _check_stable('poles', poles, 's')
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


@dataclass(frozen=True)
class ObserverStep:
    """
    Result of one :meth:`LuenbergerObserver.step`.

    Attributes
    ----------
    x_post : (n,) ndarray
        Corrected estimate x(k|k).
    x_pred : (n,) ndarray
        Prediction x(k+1|k).
    innovation : (p,) ndarray
        y_k - C x(k|k-1) - D u_k.

    """

    x_post: Array
    x_pred: Array
    innovation: Array


class LuenbergerObserver:
    """
    Discrete Luenberger observer in current (filter) form.

    Only the plant states (the first ``model.plant_order``) are corrected: M = [Mp; 0] with
    Mp = Ap^-1 Lp and Lp placing eig(Ap - Lp Cp) at the given poles. Input-delay states
    are not corrected; their error is shifted out in ``delay_states`` steps (poles at 0).
    L = A M is the equivalent predictor gain, eig(A - L C) = poles + delay_states zeros.

    Parameters
    ----------
    model : LinearModel
        Discrete model.
    poles : (plant_order,) array_like
        Discrete (z-plane) poles, |z| < 1, complex ones in conjugate pairs.
    x0 : (n,) array_like, optional
        Prior estimate x(0|-1), default zeros.

    """

    def __init__(self, model: LinearModel, poles: Any, x0: Any = None) -> None:
        if not model.is_discrete:
            raise ConfigError('the observer needs a discrete model (set its sample period Ts); '
                              'discretize the continuous model first')
        require_observable(model.A, model.C, 'observer')
        self._model = model
        self._x = np.zeros(model.n) if x0 is None else as_vector('x0', x0, model.n)
        self.set_poles(poles)

    def set_poles(self, poles: Any) -> None:
        """
        Place the observer at new discrete poles from the next step on.

        Parameters
        ----------
        poles : (plant_order,) array_like
            Discrete poles, |z| < 1.

        """
        mdl = self._model
        npl = mdl.plant_order
        why = f' (one per plant state; the {mdl.delay_states} input-delay states are not ' \
              'corrected)' if mdl.delay_states else ' (one per state)'
        pl = _as_poles('poles', poles, npl, why)
        _check_stable('poles', pl, 'z')
        Ap, Cp = mdl.A[:npl, :npl], mdl.C[:, :npl]
        if np.linalg.matrix_rank(Ap) < npl:
            raise ConfigError('the plant part of A is singular, so the current-form observer '
                              'gain M = Ap^-1 Lp does not exist; use a model sampled by ZOH')
        Lp = luenberger_gain(Ap, Cp, pl)
        M = np.zeros((mdl.n, mdl.p))
        M[:npl] = np.linalg.solve(Ap, Lp)
        self._poles, self._M, self._L = pl, M, mdl.A @ M

    @property
    def model(self) -> LinearModel:
        """The discrete model the observer runs on."""
        return self._model

    def set_prior(self, x: Any, P: Any = None) -> None:
        """
        Replace the prior x(k|k-1) used by the next step.

        Parameters
        ----------
        x : (n,) array_like
            New prior estimate.
        P : None
            Unused (an observer has no covariance); accepted for the common interface.

        """
        self._x = as_vector('x', x, self._model.n)

    @property
    def poles(self) -> CArray:
        """Discrete poles of the plant part."""
        return self._poles.copy()

    @property
    def M(self) -> Array:
        """Filter (current-form) gain, (n, p)."""
        return self._M.copy()

    @property
    def L(self) -> Array:
        """Equivalent predictor gain L = A M, (n, p)."""
        return self._L.copy()

    @property
    def x_prior(self) -> Array:
        """Current prior estimate x(k|k-1), (n,)."""
        return self._x.copy()

    def step(self, u: Any, y: Any) -> ObserverStep:
        """
        Correct with y_k, then predict with u_k.

        Parameters
        ----------
        u : (m,) array_like
            Input u_k.
        y : (p,) array_like or None
            Measurement y_k; None when it is missing: no correction, x(k|k) = x(k|k-1),
            NaN innovation.

        Returns
        -------
        ObserverStep
            x(k|k), x(k+1|k) and the innovation.

        """
        mdl = self._model
        u_k = as_vector('u', u, mdl.m)
        if y is None:
            e = np.full(mdl.p, np.nan)
            x_post = self._x.copy()
        else:
            e = as_vector('y', y, mdl.p) - mdl.C @ self._x - mdl.D @ u_k
            x_post = self._x + self._M @ e
        x_pred = mdl.A @ x_post + mdl.B @ u_k
        self._x = x_pred
        return ObserverStep(x_post=x_post, x_pred=x_pred.copy(), innovation=e)


@dataclass(frozen=True)
class ObserverRun:
    """
    Stacked results of :func:`run_observer`, time-major.

    Attributes
    ----------
    x_post : (N, n) ndarray
        x(k|k).
    x_pred : (N, n) ndarray
        x(k+1|k).
    innovation : (N, p) ndarray
        Innovations.

    """

    x_post: Array
    x_pred: Array
    innovation: Array


def run_observer(model: LinearModel, poles: Any, u: Any, y: Any, x0: Any = None) -> ObserverRun:
    """
    Run :class:`LuenbergerObserver` over recorded arrays.

    Parameters
    ----------
    model : LinearModel
        Discrete model.
    poles : (plant_order,) array_like
        Discrete poles.
    u : (N, m) array_like
        Inputs; (N,) accepted for one input. A row of NaN is a missing input: the previous
        one is held (:func:`sysid.pairing.hold_missing_inputs`), as the nodes do.
    y : (N, p) array_like
        Measurements; (N,) accepted for one output. A row of NaN is a missing
        measurement (predicted through, as the nodes do).
    x0 : (n,) array_like, optional
        Prior estimate x(0|-1).

    Returns
    -------
    ObserverRun
        Stacked estimates and innovations.

    """
    obs = LuenbergerObserver(model, poles, x0=x0)
    us = hold_missing_inputs(input_array(u, model.m, 'u', missing_rows=True))
    ys = input_array(y, model.p, 'y', missing_rows=True)
    if len(us) != len(ys):
        raise ConfigError(f'u and y must have the same number of samples; got {len(us)} '
                          f'and {len(ys)}')
    steps = [obs.step(u_k, None if np.isnan(y_k).all() else y_k) for u_k, y_k in zip(us, ys)]
    n, p = model.n, model.p
    return ObserverRun(x_post=np.array([s.x_post for s in steps]).reshape(-1, n),
                       x_pred=np.array([s.x_pred for s in steps]).reshape(-1, n),
                       innovation=np.array([s.innovation for s in steps]).reshape(-1, p))
