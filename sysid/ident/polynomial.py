r"""
Polynomial input-output models: ARX, ARMAX, output error (OE) and Box-Jenkins (BJ).

The general single-input single-output structure, in the backward shift q^-1, is

    A(q) y[t] = B(q) / F(q) u[t - nk] + C(q) / D(q) e[t],     e white, variance lambda

with A = 1 + a1 q^-1 + ... + a_na q^-na, B = b0 + b1 q^-1 + ... + b_(nb-1) q^-(nb-1) (nb
coefficients, the first at lag nk), C, D, F monic like A. ARX has C = D = F = 1, ARMAX
D = F = 1, OE A = C = D = 1, BJ A = 1.

ARX is linear least squares theta = Phi \ Y (:func:`sysid.lsq.least_squares`). ARMAX, OE
and BJ minimize the sum of squared one-step prediction errors
e = D/C (A y - B/F u[t - nk]) with ``scipy.optimize.least_squares``, started from ARX
(ARMAX: the Hannan-Rissanen two-stage estimate) or from instrumental variables (OE, BJ).
The prediction-error filters and the covariance sigma2 (J^T J)^-1 are written here because
scipy offers the optimizer and ``lfilter`` but not the model structure; python-control
supplies the transfer functions.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Any, Sequence

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize, stats
from scipy import signal as sps

from sysid.errors import ConfigError, IdentificationError
from sysid.ident.lsq import least_squares
from sysid.ident.validation import nrmse_fit
from sysid.models.statespace import LinearModel

__all__ = ['POLYNOMIAL_STRUCTURES', 'OrderCandidate', 'OrderSelection', 'PolynomialModel',
           'arx_delay', 'fit_armax', 'fit_arx', 'fit_bj', 'fit_oe', 'fit_polynomial',
           'select_order']

Array = NDArray[np.float64]

POLYNOMIAL_STRUCTURES = ('arx', 'armax', 'oe', 'bj')
# Which polynomials each structure estimates (the others are 1).
_FREE = {'arx': 'ab', 'armax': 'abc', 'oe': 'bf', 'bj': 'bcdf'}
# Roots this close to the unit circle count as unstable for --stable (margin for round-off).
_STABLE_RADIUS = 0.9995


class _Orders:
    """Orders (na, nb, nc, nd, nf) and delay nk of a structure."""

    def __init__(self, structure: str, na: int, nb: int, nc: int, nd: int, nf: int,
                 nk: int) -> None:
        free = _FREE[structure]
        self.structure = structure
        self.na = na if 'a' in free else 0
        self.nb = nb
        self.nc = nc if 'c' in free else 0
        self.nd = nd if 'd' in free else 0
        self.nf = nf if 'f' in free else 0
        self.nk = nk

    @property
    def count(self) -> int:
        return self.na + self.nb + self.nc + self.nd + self.nf

    @property
    def lag(self) -> int:
        """The longest lag of a regressor: samples before it are not predicted."""
        return max(self.na, self.nb + self.nk - 1, self.nc, self.nd, self.nf, 1)

    def split(self, theta: Array) -> dict[str, Array]:
        """Polynomials from the parameter vector [a, b, c, d, f] (monic ones with a 1)."""
        out: dict[str, Array] = {}
        i = 0
        for name, size in (('a', self.na), ('b', self.nb), ('c', self.nc), ('d', self.nd),
                           ('f', self.nf)):
            part = np.asarray(theta[i:i + size], dtype=float)
            out[name] = part if name == 'b' else np.concatenate([[1.0], part])
            i += size
        return out

    def join(self, polys: dict[str, Array]) -> Array:
        parts = [polys['a'][1:self.na + 1], polys['b'][:self.nb], polys['c'][1:self.nc + 1],
                 polys['d'][1:self.nd + 1], polys['f'][1:self.nf + 1]]
        return np.concatenate([np.asarray(p, dtype=float) for p in parts])

    def names(self) -> list[str]:
        return ([f'a{i}' for i in range(1, self.na + 1)]
                + [f'b{i}' for i in range(self.nb)]
                + [f'c{i}' for i in range(1, self.nc + 1)]
                + [f'd{i}' for i in range(1, self.nd + 1)]
                + [f'f{i}' for i in range(1, self.nf + 1)])


@dataclass(frozen=True)
class PolynomialModel:
    """
    An identified polynomial model A y = B/F u[t - nk] + C/D e with its uncertainty.

    Attributes
    ----------
    structure : str
        'arx', 'armax', 'oe' or 'bj'.
    A, B, C, D, F : ndarray
        Coefficients in ascending powers of q^-1 (A, C, D, F monic; B starts at lag nk).
    nk : int
        Input delay [samples].
    dt : float
        Sample period [s].
    parameters : (d,) ndarray
        The estimated coefficients, in the order of ``parameter_names``.
    parameter_names : tuple of str
        'a1'.., 'b0'.., 'c1'.., 'd1'.., 'f1'...
    covariance : (d, d) ndarray
        sigma2 (J^T J)^-1 (ARX: sigma2 (Phi^T Phi)^-1): covariance of ``parameters``.
    noise_variance : float
        lambda, the variance of the one-step prediction errors e [output units^2].
    residuals : (N,) ndarray
        One-step prediction errors on the estimation data (NaN before the first predicted
        sample).
    u0, y0 : float
        Operating point: the model describes y - y0 driven by u - u0.
    n_samples : int
        Samples whose prediction error entered the criterion.
    method : str
        How it was estimated ('least squares', 'prediction error from IV', ...).
    provenance : tuple of str
        Preprocessing steps and notes, in order.

    """

    structure: str
    A: Array
    B: Array
    C: Array
    D: Array
    F: Array
    nk: int
    dt: float
    parameters: Array
    parameter_names: tuple[str, ...]
    covariance: Array
    noise_variance: float
    residuals: Array
    u0: float = 0.0
    y0: float = 0.0
    n_samples: int = 0
    method: str = ''
    provenance: tuple[str, ...] = field(default=())

    @property
    def std(self) -> Array:
        """Standard errors of the parameters."""
        return np.sqrt(np.maximum(np.diag(self.covariance), 0.0))

    def intervals(self, level: float = 0.95) -> Array:
        """
        Return the (d, 2) confidence intervals of the parameters (t quantile).

        Parameters
        ----------
        level : float
            Coverage in (0, 1).

        """
        dof = max(self.n_samples - self.parameters.size, 1)
        q = float(stats.t.ppf(0.5 + level / 2.0, dof))
        return np.column_stack([self.parameters - q * self.std, self.parameters + q * self.std])

    @property
    def orders(self) -> dict[str, int]:
        """na, nb, nc, nd, nf, nk."""
        return {'na': self.A.size - 1, 'nb': self.B.size, 'nc': self.C.size - 1,
                'nd': self.D.size - 1, 'nf': self.F.size - 1, 'nk': self.nk}

    def _num_den(self) -> tuple[Array, Array, Array]:
        """Common-denominator coefficients (q^-1): den = A F D, G = B D q^-nk, H = C F."""
        den = np.convolve(np.convolve(self.A, self.F), self.D)
        num_g = np.concatenate([np.zeros(self.nk), np.convolve(self.B, self.D)])
        num_h = np.convolve(self.C, self.F)
        size = max(den.size, num_g.size, num_h.size)
        return (np.pad(num_g, (0, size - num_g.size)), np.pad(num_h, (0, size - num_h.size)),
                np.pad(den, (0, size - den.size)))

    def transfer_function(self) -> control.TransferFunction:
        """
        Return G(z) = B(z) z^-nk / (A(z) F(z)) as a python-control TransferFunction.

        Coefficient lists in q^-1, padded to one length, are the coefficients of the same
        rational function in z, so no root finding is needed.

        """
        num = np.concatenate([np.zeros(self.nk), self.B])
        den = np.convolve(self.A, self.F)
        size = max(num.size, den.size)
        return control.tf(np.pad(num, (0, size - num.size)), np.pad(den, (0, size - den.size)),
                          self.dt)

    def noise_transfer_function(self) -> control.TransferFunction:
        """Return H(z) = C(z) / (A(z) D(z)) (monic: H(inf) = 1)."""
        den = np.convolve(self.A, self.D)
        size = max(self.C.size, den.size)
        return control.tf(np.pad(self.C, (0, size - self.C.size)),
                          np.pad(den, (0, size - den.size)), self.dt)

    def innovation_form(self) -> tuple[LinearModel, Array]:
        """
        Return the innovation-form state space (model, K) of y = G u + H e.

        x[k+1] = A x + B u + K e, y = C x + D u + e, in observer canonical form over the
        common denominator A F D (hand-written: python-control's MIMO tf2ss needs slycot).
        This form is always observable; its order is deg(A F D) plus poles at zero for a
        delay longer than the denominator degree.

        Returns
        -------
        model : LinearModel
            Discrete model with one input (G = I, the process noise enters through K).
        K : (n, 1) ndarray
            Innovation (predictor) gain.

        """
        num_g, num_h, den = self._num_den()
        n = den.size - 1
        if n == 0:
            # A static model: one state that nothing drives keeps the matrices non-empty.
            a_mat, b, c, k = (np.zeros((1, 1)) for _ in range(4))
        else:
            a_mat = np.zeros((n, n))
            a_mat[:, 0] = -den[1:]
            a_mat[:-1, 1:] = np.eye(n - 1)
            b = (num_g[1:] - num_g[0] * den[1:]).reshape(n, 1)
            k = (num_h[1:] - num_h[0] * den[1:]).reshape(n, 1)
            c = np.zeros((1, n))
            c[0, 0] = 1.0
        model = LinearModel.from_matrices(a_mat, b, c, [[num_g[0]]], dt=self.dt)
        return model, k

    def to_state_space(self) -> tuple[LinearModel, Array, Array, Array]:
        """
        Return (model, K, Q, R) for the kalman node: Q = K lambda K^T (G = I), R = lambda.

        The innovation form has correlated noises (w = K e, v = e, cross-covariance
        S = K lambda); the nodes' model has independent w and v, so S is dropped there.

        """
        model, k = self.innovation_form()
        model = replace(model, G=np.eye(model.n))
        lam = self.noise_variance
        return model, k, lam * (k @ k.T), np.array([[lam]])

    def poles(self) -> NDArray[np.complex128]:
        """Poles of G (roots of A F in z)."""
        return _roots(np.convolve(self.A, self.F))

    def is_stable(self) -> bool:
        """Return True when every pole of G and H lies strictly inside the unit circle."""
        roots = np.concatenate([self.poles(), _roots(self.D), _roots(self.C)])
        return bool(np.all(np.abs(roots) < 1.0))

    def predict(self, u: ArrayLike, y: ArrayLike) -> Array:
        """
        One-step predictions y_hat[t|t-1] = y - e of this model on (u, y) (absolute units).

        Zero initial conditions; the first ``lag`` samples are transients.

        """
        uu, yy = _vector(u, 'u') - self.u0, _vector(y, 'y') - self.y0
        e = _prediction_errors(self.A, self.B, self.C, self.D, self.F, self.nk, uu, yy)
        return np.asarray(yy - e + self.y0, dtype=float)

    def simulate(self, u: ArrayLike) -> Array:
        """Free-run output y0 + G (u - u0) from rest (absolute units)."""
        uu = _vector(u, 'u') - self.u0
        num = np.concatenate([np.zeros(self.nk), self.B])
        return np.asarray(sps.lfilter(num, np.convolve(self.A, self.F), uu) + self.y0,
                          dtype=float)


def _roots(poly: Array) -> NDArray[np.complex128]:
    return np.asarray(np.roots(poly) if poly.size > 1 else np.zeros(0), dtype=complex)


def _vector(x: ArrayLike, name: str) -> Array:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr[:, 0]
    if arr.ndim != 1:
        raise ConfigError(f'{name} must be one signal, shape (N,); got {arr.shape}')
    return arr


def _prediction_errors(A: Array, B: Array, C: Array, D: Array, F: Array, nk: int, u: Array,
                       y: Array) -> Array:
    """E = D/C (A y - B/F u[t - nk]) with zero initial conditions."""
    num = np.concatenate([np.zeros(nk), B])
    w = sps.lfilter(num, F, u) if B.size else np.zeros_like(u)
    v = sps.lfilter(A, [1.0], y) - w
    return np.asarray(sps.lfilter(D, C, v) if C.size + D.size > 2 else v, dtype=float)


def _check_data(u: ArrayLike, y: ArrayLike, orders: _Orders) -> tuple[Array, Array]:
    uu, yy = _vector(u, 'u'), _vector(y, 'y')
    if uu.size != yy.size:
        raise IdentificationError(f'u and y must have the same number of samples; got '
                                  f'{uu.size} and {yy.size}')
    if not (np.all(np.isfinite(uu)) and np.all(np.isfinite(yy))):
        raise IdentificationError('u and y must be finite; remove NaN samples first')
    for name in ('na', 'nb', 'nc', 'nd', 'nf', 'nk'):
        value = getattr(orders, name)
        if value < 0:
            raise ConfigError(f'{name} must be >= 0; got {value}')
    if orders.nb < 1:
        raise ConfigError(f'nb must be >= 1 (the number of B coefficients); got {orders.nb}')
    need = orders.lag + 2 * orders.count + 10
    if yy.size < need:
        raise IdentificationError(f'{orders.structure} with {orders.count} parameters and '
                                  f'lags up to {orders.lag} needs at least {need} samples; '
                                  f'got {yy.size}')
    if np.ptp(uu) == 0:
        raise IdentificationError('the input is constant, so it does not excite the plant: '
                                  'use a step, PRBS, multisine or chirp input')
    return uu, yy


def _arx_regressors(u: Array, y: Array, na: int, nb: int, nk: int,
                    start: int) -> tuple[Array, Array]:
    t = np.arange(start, y.size)
    cols = [-y[t - i] for i in range(1, na + 1)] + [u[t - nk - j] for j in range(nb)]
    return np.column_stack(cols), y[t]


def _reflect(poly: Array) -> Array:
    """Mirror roots outside the unit circle into it (keeps |H| up to a gain); monic."""
    if poly.size <= 1:
        return poly
    roots = np.roots(poly)
    big = np.abs(roots) >= _STABLE_RADIUS
    if not big.any():
        return poly
    roots[big] = _STABLE_RADIUS ** 2 / np.conj(roots[big])
    return np.real(np.poly(roots))


def fit_arx(u: ArrayLike, y: ArrayLike, na: int, nb: int, nk: int = 1, *, dt: float = 1.0,
            stable: bool = False, u0: float = 0.0, y0: float = 0.0) -> PolynomialModel:
    r"""
    ARX A(q) y[t] = B(q) u[t - nk] + e[t] by linear least squares, theta = Phi \ Y.

    Rows t = lag .. N-1 of Phi are [-y[t-1] .. -y[t-na], u[t-nk] .. u[t-nk-nb+1]]. The
    covariance is sigma2 (Phi^T Phi)^-1 (:func:`sysid.lsq.least_squares`), exact for white
    e. With ``stable``, unstable roots of A are mirrored into the unit circle and B is
    re-estimated by least squares with A fixed (its covariance then covers B only).

    Parameters
    ----------
    u, y : (N,) array_like
        Input and output deviations from the operating point (u - u0, y - y0).
    na, nb, nk : int
        Order of A, number of B coefficients, delay [samples].
    dt : float
        Sample period [s].
    stable : bool
        Force the poles inside the unit circle.
    u0, y0 : float
        Operating point stored with the model.

    Returns
    -------
    PolynomialModel
        The estimate with covariance and residuals.

    """
    orders = _Orders('arx', na, nb, 0, 0, 0, nk)
    uu, yy = _check_data(u, y, orders)
    start = orders.lag
    phi, target = _arx_regressors(uu, yy, na, nb, nk, start)
    result = least_squares(phi, target)
    theta, cov = np.asarray(result.theta), np.asarray(result.covariance)
    method = 'least squares'
    polys = orders.split(theta)
    if stable and not np.all(np.abs(_roots(polys['a'])) < _STABLE_RADIUS):
        polys['a'] = _reflect(polys['a'])
        ay = sps.lfilter(polys['a'], [1.0], yy)[start:]
        fixed = least_squares(phi[:, na:], ay)
        polys['b'] = np.asarray(fixed.theta)
        theta = orders.join(polys)
        cov = np.zeros((theta.size, theta.size))
        cov[na:, na:] = fixed.covariance
        method = 'least squares, A mirrored into the unit circle (--stable), B refitted'
    return _finish(orders, polys, theta, cov, uu, yy, dt, u0, y0, method)


def _finish(orders: _Orders, polys: dict[str, Array], theta: Array, cov: Array, u: Array,
            y: Array, dt: float, u0: float, y0: float, method: str) -> PolynomialModel:
    e = _prediction_errors(polys['a'], polys['b'], polys['c'], polys['d'], polys['f'],
                           orders.nk, u, y)
    start = orders.lag
    used = e[start:]
    dof = max(used.size - theta.size, 1)
    residuals = np.full(y.size, np.nan)
    residuals[start:] = used
    return PolynomialModel(
        structure=orders.structure, A=polys['a'], B=polys['b'], C=polys['c'], D=polys['d'],
        F=polys['f'], nk=orders.nk, dt=float(dt), parameters=np.asarray(theta, dtype=float),
        parameter_names=tuple(orders.names()), covariance=np.asarray(cov, dtype=float),
        noise_variance=float(used @ used / dof), residuals=residuals, u0=float(u0),
        y0=float(y0), n_samples=int(used.size), method=method)


def _iv_start(u: Array, y: Array, na: int, nb: int, nk: int) -> tuple[Array, Array]:
    """
    Instrumental-variable estimate of (A, B), instruments from an ARX model's simulation.

    The simulated output x = B_arx/A_arx u is noise-free, so [-x[t-i], u[t-nk-j]] are
    uncorrelated with any coloured noise and the IV estimate is consistent where ARX is not.
    """
    start = max(na, nb + nk - 1, 1)
    arx = fit_arx(u, y, na, nb, nk, stable=True)
    x = sps.lfilter(np.concatenate([np.zeros(nk), arx.B]), arx.A, u)
    phi, target = _arx_regressors(u, y, na, nb, nk, start)
    zeta, _ = _arx_regressors(u, x, na, nb, nk, start)
    try:
        theta = np.linalg.solve(zeta.T @ phi, zeta.T @ target)
    except np.linalg.LinAlgError:
        return arx.A, arx.B
    a = np.concatenate([[1.0], theta[:na]])
    return _reflect(a), np.asarray(theta[na:], dtype=float)


def _hannan_rissanen(u: Array, y: Array, na: int, nb: int, nc: int,
                     nk: int) -> dict[str, Array]:
    """ARMAX start: a long ARX gives innovations, then A, B, C by linear least squares."""
    long = max(3 * (na + nc), 10)
    arx = fit_arx(u, y, long, max(nb, long), nk)
    e = np.nan_to_num(arx.residuals)
    start = max(na, nb + nk - 1, nc, long + nk + max(nb, long))
    t = np.arange(start, y.size)
    cols = ([-y[t - i] for i in range(1, na + 1)] + [u[t - nk - j] for j in range(nb)]
            + [e[t - i] for i in range(1, nc + 1)])
    theta = np.linalg.lstsq(np.column_stack(cols), y[t] - e[t], rcond=None)[0]
    return {'a': np.concatenate([[1.0], theta[:na]]), 'b': theta[na:na + nb],
            'c': _reflect(np.concatenate([[1.0], theta[na + nb:]]))}


def _pem(orders: _Orders, polys: dict[str, Array], u: Array, y: Array, dt: float, u0: float,
         y0: float, stable: bool, method: str) -> PolynomialModel:
    start = orders.lag
    denominator = 'f' if orders.nf else 'a'

    def residuals(theta: Array) -> Array:
        p = orders.split(theta)
        e = _prediction_errors(p['a'], p['b'], p['c'], p['d'], p['f'], orders.nk, u, y)[start:]
        if not np.all(np.isfinite(e)):
            return np.full(e.size, 1e10)
        return e

    def solve(theta0: Array) -> optimize.OptimizeResult:
        return optimize.least_squares(residuals, theta0, method='lm', xtol=1e-10, ftol=1e-10,
                                      max_nfev=200 * (theta0.size + 1))

    theta0 = orders.join(polys)
    best = solve(theta0)
    notes = []
    for _ in range(3):
        p = orders.split(best.x)
        # The noise filter 1/C (and 1/F for a stable fit) must be stable for the predictor
        # to forget its start: mirror such roots inside and refine again.
        bad = [name for name in ('c', 'd') if p[name].size > 1
               and np.any(np.abs(np.roots(p[name])) >= 1.0)]
        if stable and np.any(np.abs(_roots(p[denominator])) >= _STABLE_RADIUS):
            bad.append(denominator)
        if not bad:
            break
        for name in bad:
            p[name] = _reflect(p[name])
        notes.append(f'mirrored the roots of {", ".join(n.upper() for n in bad)} into the '
                     'unit circle and refined')
        best = solve(orders.join(p))
    theta = np.asarray(best.x, dtype=float)
    p = orders.split(theta)
    if stable and np.any(np.abs(_roots(p[denominator])) >= 1.0):
        p[denominator] = _reflect(p[denominator])
        theta = orders.join(p)
        notes.append(f'{denominator.upper()} still unstable after refinement: its roots were '
                     'mirrored (--stable)')
    jac = np.asarray(best.jac, dtype=float)
    e = residuals(theta)
    sigma2 = float(e @ e) / max(e.size - theta.size, 1)
    info = jac.T @ jac
    if not np.all(np.isfinite(info)) or np.linalg.cond(info) > 1e14:
        raise IdentificationError(f'{orders.structure} orders {orders.names()} are not '
                                  'identifiable from these data (singular Jacobian): lower '
                                  'the orders or use a richer input')
    cov = sigma2 * np.linalg.inv(info)
    model = _finish(orders, p, theta, cov, u, y, dt, u0, y0,
                    '; '.join([method, *notes]))
    return model


def fit_armax(u: ArrayLike, y: ArrayLike, na: int, nb: int, nc: int, nk: int = 1, *,
              dt: float = 1.0, stable: bool = False, u0: float = 0.0,
              y0: float = 0.0) -> PolynomialModel:
    """
    ARMAX A y = B u[t - nk] + C e by prediction-error minimization.

    Start: Hannan-Rissanen (innovations from a long ARX, then A, B, C by least squares);
    refinement: ``scipy.optimize.least_squares`` (Levenberg-Marquardt) on
    e = (A y - B u[t - nk]) / C. Covariance sigma2 (J^T J)^-1 at the optimum.

    Parameters
    ----------
    u, y : (N,) array_like
        Input and output deviations from the operating point.
    na, nb, nc, nk : int
        Orders of A and C, number of B coefficients, delay [samples].
    dt : float
        Sample period [s].
    stable : bool
        Force the roots of A inside the unit circle.
    u0, y0 : float
        Operating point stored with the model.

    Returns
    -------
    PolynomialModel
        The estimate.

    """
    orders = _Orders('armax', na, nb, nc, 0, 0, nk)
    uu, yy = _check_data(u, y, orders)
    start = _hannan_rissanen(uu, yy, na, nb, nc, nk)
    polys = {'a': start['a'], 'b': start['b'], 'c': start['c'], 'd': np.ones(1),
             'f': np.ones(1)}
    return _pem(orders, polys, uu, yy, dt, u0, y0, stable,
                'prediction error from Hannan-Rissanen')


def fit_oe(u: ArrayLike, y: ArrayLike, nb: int, nf: int, nk: int = 1, *, dt: float = 1.0,
           stable: bool = False, u0: float = 0.0, y0: float = 0.0) -> PolynomialModel:
    """
    Output error y = B/F u[t - nk] + e by prediction-error (here: simulation-error) fit.

    Start: instrumental variables (F from the IV denominator); refinement
    ``scipy.optimize.least_squares`` on e = y - B/F u[t - nk].

    Parameters
    ----------
    u, y : (N,) array_like
        Input and output deviations from the operating point.
    nb, nf, nk : int
        Number of B coefficients, order of F, delay [samples].
    dt : float
        Sample period [s].
    stable : bool
        Force the roots of F inside the unit circle.
    u0, y0 : float
        Operating point stored with the model.

    Returns
    -------
    PolynomialModel
        The estimate.

    """
    orders = _Orders('oe', 0, nb, 0, 0, nf, nk)
    uu, yy = _check_data(u, y, orders)
    a, b = _iv_start(uu, yy, nf, nb, nk)
    polys = {'a': np.ones(1), 'b': b, 'c': np.ones(1), 'd': np.ones(1), 'f': a}
    return _pem(orders, polys, uu, yy, dt, u0, y0, stable, 'prediction error from IV')


def fit_bj(u: ArrayLike, y: ArrayLike, nb: int, nc: int, nd: int, nf: int, nk: int = 1, *,
           dt: float = 1.0, stable: bool = False, u0: float = 0.0,
           y0: float = 0.0) -> PolynomialModel:
    """
    Box-Jenkins y = B/F u[t - nk] + C/D e by prediction-error minimization.

    Start: the OE fit (IV start), then an ARMA(nd, nc) for its output error by the
    Hannan-Rissanen regression; refinement on e = D/C (y - B/F u[t - nk]).

    Parameters
    ----------
    u, y : (N,) array_like
        Input and output deviations from the operating point.
    nb, nc, nd, nf, nk : int
        Number of B coefficients, orders of C, D, F, delay [samples].
    dt : float
        Sample period [s].
    stable : bool
        Force the roots of F inside the unit circle.
    u0, y0 : float
        Operating point stored with the model.

    Returns
    -------
    PolynomialModel
        The estimate.

    """
    orders = _Orders('bj', 0, nb, nc, nd, nf, nk)
    uu, yy = _check_data(u, y, orders)
    oe = fit_oe(uu, yy, nb, nf, nk, stable=stable)
    r = np.nan_to_num(oe.residuals)
    c, d = _arma_start(r, nc, nd)
    polys = {'a': np.ones(1), 'b': oe.B, 'c': c, 'd': d, 'f': oe.F}
    return _pem(orders, polys, uu, yy, dt, u0, y0, stable, 'prediction error from OE + IV')


def _arma_start(r: Array, nc: int, nd: int) -> tuple[Array, Array]:
    """D r = C e: innovations from a long AR, then D and C by least squares."""
    long = max(3 * (nc + nd), 10)
    t = np.arange(long, r.size)
    ar = np.linalg.lstsq(np.column_stack([-r[t - i] for i in range(1, long + 1)]), r[t],
                         rcond=None)[0]
    e = sps.lfilter(np.concatenate([[1.0], ar]), [1.0], r)
    start = long + max(nc, nd)
    t = np.arange(start, r.size)
    cols = [-r[t - i] for i in range(1, nd + 1)] + [e[t - i] for i in range(1, nc + 1)]
    if not cols:
        return np.ones(1), np.ones(1)
    theta = np.linalg.lstsq(np.column_stack(cols), r[t] - e[t], rcond=None)[0]
    d = _reflect(np.concatenate([[1.0], theta[:nd]]))
    c = _reflect(np.concatenate([[1.0], theta[nd:]]))
    return c, d


def fit_polynomial(structure: str, u: ArrayLike, y: ArrayLike, *, na: int = 0, nb: int = 1,
                   nc: int = 0, nd: int = 0, nf: int = 0, nk: int = 1, dt: float = 1.0,
                   stable: bool = False, u0: float = 0.0, y0: float = 0.0) -> PolynomialModel:
    """
    Fit one polynomial structure by name: 'arx', 'armax', 'oe' or 'bj'.

    Parameters
    ----------
    structure : str
        Model structure.
    u, y : (N,) array_like
        Input and output deviations from the operating point.
    na, nb, nc, nd, nf, nk : int
        Orders (those the structure does not use are ignored) and delay [samples].
    dt : float
        Sample period [s].
    stable : bool
        Force a stable G.
    u0, y0 : float
        Operating point stored with the model.

    Returns
    -------
    PolynomialModel
        The estimate.

    """
    common: dict[str, Any] = {'dt': dt, 'stable': stable, 'u0': u0, 'y0': y0}
    if structure == 'arx':
        return fit_arx(u, y, na, nb, nk, **common)
    if structure == 'armax':
        return fit_armax(u, y, na, nb, nc, nk, **common)
    if structure == 'oe':
        return fit_oe(u, y, nb, nf, nk, **common)
    if structure == 'bj':
        return fit_bj(u, y, nb, nc, nd, nf, nk, **common)
    raise ConfigError(f'structure must be one of {", ".join(POLYNOMIAL_STRUCTURES)}; '
                      f'got {structure!r}')


@dataclass(frozen=True)
class OrderCandidate:
    """
    One row of the order-selection table.

    Attributes
    ----------
    orders : dict of str to int
        na, nb, nc, nd, nf, nk of the candidate.
    parameters : int
        Number of estimated parameters d.
    loss : float
        V = mean squared one-step prediction error on the estimation data.
    aic : float
        N log V + 2 d.
    fpe : float
        V (1 + d/N) / (1 - d/N).
    fit_percent : float
        NRMSE fit [%] of the free-run simulation on the validation data (NaN without one).
    stable : bool
        All poles of G inside the unit circle.

    """

    orders: dict[str, int]
    parameters: int
    loss: float
    aic: float
    fpe: float
    fit_percent: float
    stable: bool


@dataclass(frozen=True)
class OrderSelection:
    """
    Outcome of :func:`select_order`: the chosen model and the table of candidates.

    Attributes
    ----------
    model : PolynomialModel
        The chosen candidate refitted (it is the same fit as in the table).
    candidates : tuple of OrderCandidate
        Every candidate tried, in the order tried.
    criterion : str
        'aic', 'fpe' or 'fit'.
    chosen : int
        Index of the chosen candidate.

    """

    model: PolynomialModel
    candidates: tuple[OrderCandidate, ...]
    criterion: str
    chosen: int


def _candidate_orders(structure: str, n: int, nk: int) -> dict[str, int]:
    if structure == 'arx':
        return {'na': n, 'nb': n, 'nk': nk}
    if structure == 'armax':
        return {'na': n, 'nb': n, 'nc': n, 'nk': nk}
    if structure == 'oe':
        return {'nb': n, 'nf': n, 'nk': nk}
    return {'nb': n, 'nc': n, 'nd': n, 'nf': n, 'nk': nk}


def select_order(structure: str, u: ArrayLike, y: ArrayLike, *, dt: float = 1.0,
                 max_order: int = 4, delays: Sequence[int] | None = None,
                 criterion: str = 'fit', validation_fraction: float = 1.0 / 3.0,
                 stable: bool = False, fit_tolerance: float = 0.5, u0: float = 0.0,
                 y0: float = 0.0) -> OrderSelection:
    """
    Choose the order n (all polynomials of degree n) and the delay nk of a structure.

    Candidates: n = 1 .. max_order and nk in ``delays`` (default 0..5), each fitted on the
    first ``1 - validation_fraction`` of the record. Criteria: 'aic' (N log V + 2 d), 'fpe'
    (Akaike's final prediction error) on the estimation data, or 'fit': the free-run
    simulation NRMSE on the validation part. With 'fit', the smallest model whose fit is
    within ``fit_tolerance`` percentage points of the best is chosen, so that an order that
    only fits noise does not win. The chosen model is the table's fit (estimation part
    only), with the operating point attached.

    Parameters
    ----------
    structure : str
        'arx', 'armax', 'oe' or 'bj'.
    u, y : (N,) array_like
        Input and output deviations from the operating point.
    dt : float
        Sample period [s].
    max_order : int
        Largest n tried.
    delays : sequence of int, optional
        Delays tried [samples].
    criterion : str
        'aic', 'fpe' or 'fit'.
    validation_fraction : float
        Share held out for 'fit' (and reported for the others), in [0, 1).
    stable : bool
        Fit stable models only.
    fit_tolerance : float
        Percentage points of validation fit traded for fewer parameters ('fit').
    u0, y0 : float
        Operating point stored with the model.

    Returns
    -------
    OrderSelection
        Chosen model and candidate table.

    """
    if criterion not in ('aic', 'fpe', 'fit'):
        raise ConfigError(f'criterion must be aic, fpe or fit; got {criterion!r}')
    if not 0.0 <= validation_fraction < 1.0:
        raise ConfigError(f'validation_fraction must be in [0, 1); got {validation_fraction!r}')
    if criterion == 'fit' and validation_fraction == 0.0:
        raise ConfigError('criterion fit needs a validation part: give validation_fraction > 0')
    uu, yy = _vector(u, 'u'), _vector(y, 'y')
    n_est = int(round(uu.size * (1.0 - validation_fraction)))
    rows: list[OrderCandidate] = []
    models: list[PolynomialModel] = []
    scores: list[float] = []
    for nk in (range(6) if delays is None else delays):
        for n in range(1, max_order + 1):
            orders = _candidate_orders(structure, n, int(nk))
            try:
                model = fit_polynomial(structure, uu[:n_est], yy[:n_est], dt=dt, stable=stable,
                                       **orders)
            except IdentificationError:
                continue
            d, big_n = model.parameters.size, model.n_samples
            loss = big_n and model.noise_variance * (big_n - d) / big_n
            fit = float('nan')
            if n_est < uu.size - 2:
                sim = _simulate_continue(model, uu, n_est)
                # An unstable candidate's simulation diverges: it gets no fit (NaN).
                if np.all(np.isfinite(sim)) and np.max(np.abs(sim)) < 1e12:
                    fit = nrmse_fit(yy[n_est:], sim)
            row = OrderCandidate(orders=dict(model.orders), parameters=d, loss=float(loss),
                                 aic=float(big_n * math.log(max(loss, 1e-300)) + 2 * d),
                                 fpe=float(loss * (1 + d / big_n) / (1 - d / big_n)),
                                 fit_percent=fit, stable=model.is_stable())
            rows.append(row)
            models.append(model)
            scores.append(row.aic if criterion == 'aic' else row.fpe if criterion == 'fpe'
                          else -fit if np.isfinite(fit) else np.inf)
    if not rows:
        raise IdentificationError(f'no {structure} candidate could be fitted; record more '
                                  'samples or lower max_order')
    if criterion == 'fit':
        best = float(np.min(scores))
        near = [i for i, s in enumerate(scores) if s <= best + fit_tolerance]
        chosen = min(near, key=lambda i: (rows[i].parameters, scores[i]))
    else:
        chosen = int(np.argmin(scores))
    model = replace(models[chosen], u0=float(u0), y0=float(y0))
    return OrderSelection(model=model, candidates=tuple(rows), criterion=criterion,
                          chosen=chosen)


def _simulate_continue(model: PolynomialModel, u: Array, start: int) -> Array:
    """Free-run simulation over u from rest, returned from sample ``start`` on."""
    num = np.concatenate([np.zeros(model.nk), model.B])
    return np.asarray(sps.lfilter(num, np.convolve(model.A, model.F), u)[start:], dtype=float)


def arx_delay(u: ArrayLike, y: ArrayLike, max_nk: int, order: int = 2) -> int:
    """
    Delay [samples] whose ARX(order, order, nk) fit leaves the smallest residual.

    Every nk in 0..max_nk is fitted on the same rows (t >= order + max_nk), so the losses
    compare like with like.

    Parameters
    ----------
    u, y : (N,) array_like
        Input and output deviations.
    max_nk : int
        Longest delay tried [samples].
    order : int
        na = nb of the ARX models.

    """
    uu, yy = _vector(u, 'u'), _vector(y, 'y')
    start = order + max_nk
    if uu.size < start + 4 * order + 10:
        raise IdentificationError(f'{uu.size} samples are too few for a delay search up to '
                                  f'{max_nk} samples')
    losses = []
    for nk in range(max_nk + 1):
        phi, target = _arx_regressors(uu, yy, order, order, nk, start)
        theta = np.linalg.lstsq(phi, target, rcond=None)[0]
        r = target - phi @ theta
        losses.append(float(r @ r))
    return int(np.argmin(losses))
