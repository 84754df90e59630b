r"""
Fitting the polynomial models ARX, ARMAX, output error (OE) and Box-Jenkins (BJ).

The model structure A y = B/F u[t - nk] + C/D e and its polynomials are described in
:mod:`sysid.ident.polynomial.model`.

ARX is linear least squares theta = Phi \ Y (:func:`sysid.ident.lsq.least_squares`). ARMAX, OE
and BJ minimize the sum of squared one-step prediction errors
e = D/C (A y - B/F u[t - nk]) with ``scipy.optimize.least_squares``, started from ARX
(ARMAX: the Hannan-Rissanen two-stage estimate) or from instrumental variables (OE, BJ).
The prediction-error filters and the covariance sigma2 (J^T J)^-1 are written here because
scipy offers the optimizer and ``lfilter`` but not the model structure; python-control
supplies the transfer functions.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize
from scipy import signal as sps

from sysid.errors import ConfigError, IdentificationError
from sysid.ident.arx import arx_regressors
from sysid.ident.lsq import least_squares
from sysid.ident.polynomial.model import (
    as_signal,
    Orders,
    POLYNOMIAL_STRUCTURES,
    PolynomialModel,
    prediction_errors,
    roots_of,
    STABLE_RADIUS,
)

__all__ = ['fit_armax', 'fit_arx', 'fit_bj', 'fit_oe', 'fit_polynomial']

Array = NDArray[np.float64]

def _check_data(u: ArrayLike, y: ArrayLike, orders: Orders) -> tuple[Array, Array]:
    uu, yy = as_signal(u, 'u'), as_signal(y, 'y')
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


def _reflect(poly: Array) -> Array:
    """Mirror roots outside the unit circle into it (keeps |H| up to a gain); monic."""
    if poly.size <= 1:
        return poly
    roots = np.roots(poly)
    big = np.abs(roots) >= STABLE_RADIUS
    if not big.any():
        return poly
    roots[big] = STABLE_RADIUS ** 2 / np.conj(roots[big])
    return np.real(np.poly(roots))


def fit_arx(u: ArrayLike, y: ArrayLike, na: int, nb: int, nk: int = 1, *, dt: float = 1.0,
            stable: bool = False, u0: float = 0.0, y0: float = 0.0) -> PolynomialModel:
    r"""
    ARX A(q) y[t] = B(q) u[t - nk] + e[t] by linear least squares, theta = Phi \ Y.

    Rows t = lag .. N-1 of Phi are [-y[t-1] .. -y[t-na], u[t-nk] .. u[t-nk-nb+1]]. The
    covariance is sigma2 (Phi^T Phi)^-1 (:func:`sysid.ident.lsq.least_squares`), exact for white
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
    orders = Orders('arx', na, nb, 0, 0, 0, nk)
    uu, yy = _check_data(u, y, orders)
    start = orders.lag
    phi, target = arx_regressors(uu, yy, na, nb, nk, start)
    result = least_squares(phi, target)
    theta, cov = np.asarray(result.theta), np.asarray(result.covariance)
    method = 'least squares'
    polys = orders.split(theta)
    if stable and not np.all(np.abs(roots_of(polys['a'])) < STABLE_RADIUS):
        polys['a'] = _reflect(polys['a'])
        ay = sps.lfilter(polys['a'], [1.0], yy)[start:]
        fixed = least_squares(phi[:, na:], ay)
        polys['b'] = np.asarray(fixed.theta)
        theta = orders.join(polys)
        cov = np.zeros((theta.size, theta.size))
        cov[na:, na:] = fixed.covariance
        method = 'least squares, A mirrored into the unit circle (--stable), B refitted'
    return _finish(orders, polys, theta, cov, uu, yy, dt, u0, y0, method)


def _finish(orders: Orders, polys: dict[str, Array], theta: Array, cov: Array, u: Array,
            y: Array, dt: float, u0: float, y0: float, method: str) -> PolynomialModel:
    e = prediction_errors(polys['a'], polys['b'], polys['c'], polys['d'], polys['f'],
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
    phi, target = arx_regressors(u, y, na, nb, nk, start)
    zeta, _ = arx_regressors(u, x, na, nb, nk, start)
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


def _pem(orders: Orders, polys: dict[str, Array], u: Array, y: Array, dt: float, u0: float,
         y0: float, stable: bool, method: str) -> PolynomialModel:
    start = orders.lag
    denominator = 'f' if orders.nf else 'a'

    def residuals(theta: Array) -> Array:
        p = orders.split(theta)
        e = prediction_errors(p['a'], p['b'], p['c'], p['d'], p['f'], orders.nk, u, y)[start:]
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
        if stable and np.any(np.abs(roots_of(p[denominator])) >= STABLE_RADIUS):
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
    if stable and np.any(np.abs(roots_of(p[denominator])) >= 1.0):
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
    orders = Orders('armax', na, nb, nc, 0, 0, nk)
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
    orders = Orders('oe', 0, nb, 0, 0, nf, nk)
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
    orders = Orders('bj', 0, nb, nc, nd, nf, nk)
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
