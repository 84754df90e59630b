r"""
Polynomial input-output models: ARX, ARMAX, output error (OE) and Box-Jenkins (BJ).

This module holds the model object (:class:`PolynomialModel`, with its conversions) and
the prediction-error filter; :mod:`sysid.ident.polynomial.fit` fits the models and
:mod:`sysid.ident.order_selection` chooses their orders.

The general single-input single-output structure, in the backward shift q^-1, is

    A(q) y[t] = B(q) / F(q) u[t - nk] + C(q) / D(q) e[t],     e white, variance lambda

with A = 1 + a1 q^-1 + ... + a_na q^-na, B = b0 + b1 q^-1 + ... + b_(nb-1) q^-(nb-1) (nb
coefficients, the first at lag nk), C, D, F monic like A. ARX has C = D = F = 1, ARMAX
D = F = 1, OE A = C = D = 1, BJ A = 1.

ARX is linear least squares theta = Phi \ Y (:func:`sysid.ident.lsq.least_squares`). ARMAX, OE
and BJ minimize the sum of squared one-step prediction errors
e = D/C (A y - B/F u[t - nk]) with ``scipy.optimize.least_squares``, started from ARX
(ARMAX: the Hannan-Rissanen two-stage estimate) or from instrumental variables (OE, BJ).
The prediction-error filters and the covariance sigma2 (J^T J)^-1 are written here because
scipy offers the optimizer and ``lfilter`` but not the model structure; python-control
supplies the transfer functions.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal as sps
from scipy import stats

from sysid.errors import ConfigError
from sysid.models.statespace import LinearModel

__all__ = ['FREE_POLYNOMIALS', 'Orders', 'POLYNOMIAL_STRUCTURES', 'PolynomialModel',
           'STABLE_RADIUS', 'as_signal', 'prediction_errors', 'roots_of']

Array = NDArray[np.float64]

POLYNOMIAL_STRUCTURES = ('arx', 'armax', 'oe', 'bj')
# Which polynomials each structure estimates (the others are 1).
FREE_POLYNOMIALS = {'arx': 'ab', 'armax': 'abc', 'oe': 'bf', 'bj': 'bcdf'}
# Roots this close to the unit circle count as unstable for --stable (margin for round-off).
STABLE_RADIUS = 0.9995


class Orders:
    """Orders (na, nb, nc, nd, nf) and delay nk of a structure."""

    def __init__(self, structure: str, na: int, nb: int, nc: int, nd: int, nf: int,
                 nk: int) -> None:
        free = FREE_POLYNOMIALS[structure]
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

    def rescaled(self, u_scale: float, y_scale: float) -> PolynomialModel:
        """
        Return the model of the signals u_scale u and y_scale y (back from normalized data).

        With y = y_scale y_n and u = u_scale u_n, A y = (y_scale / u_scale) B / F u[t - nk]
        + C / D (y_scale e): B and its parameters scale by g = y_scale / u_scale, A, C, D, F
        do not, lambda scales by y_scale^2 and the residuals by y_scale; the covariance is
        S cov S with S = diag(g on b, 1 elsewhere). u0 and y0 are kept (they are already in
        physical units).

        Parameters
        ----------
        u_scale, y_scale : float
            Positive factors the input and output were divided by.

        """
        if not (u_scale > 0 and y_scale > 0):
            raise ConfigError(f'scale factors must be > 0; got u_scale {u_scale!r}, '
                              f'y_scale {y_scale!r}')
        gain = y_scale / u_scale
        factor = np.array([gain if name.startswith('b') else 1.0
                           for name in self.parameter_names])
        return replace(self, B=self.B * gain, parameters=self.parameters * factor,
                       covariance=self.covariance * np.outer(factor, factor),
                       noise_variance=self.noise_variance * y_scale ** 2,
                       residuals=self.residuals * y_scale,
                       provenance=self.provenance + (
                           f'scaled back to physical units: u x {u_scale:.6g}, '
                           f'y x {y_scale:.6g}',))

    def poles(self) -> NDArray[np.complex128]:
        """Poles of G (roots of A F in z)."""
        return roots_of(np.convolve(self.A, self.F))

    def is_stable(self) -> bool:
        """Return True when every pole of G and H lies strictly inside the unit circle."""
        roots = np.concatenate([self.poles(), roots_of(self.D), roots_of(self.C)])
        return bool(np.all(np.abs(roots) < 1.0))

    def predict(self, u: ArrayLike, y: ArrayLike) -> Array:
        """
        One-step predictions y_hat[t|t-1] = y - e of this model on (u, y) (absolute units).

        Zero initial conditions; the first ``lag`` samples are transients.

        """
        uu, yy = as_signal(u, 'u') - self.u0, as_signal(y, 'y') - self.y0
        e = prediction_errors(self.A, self.B, self.C, self.D, self.F, self.nk, uu, yy)
        return np.asarray(yy - e + self.y0, dtype=float)

    def simulate(self, u: ArrayLike) -> Array:
        """Free-run output y0 + G (u - u0) from rest (absolute units)."""
        uu = as_signal(u, 'u') - self.u0
        num = np.concatenate([np.zeros(self.nk), self.B])
        return np.asarray(sps.lfilter(num, np.convolve(self.A, self.F), uu) + self.y0,
                          dtype=float)


def roots_of(poly: Array) -> NDArray[np.complex128]:
    """Return the roots of a polynomial in q^-1 given by its coefficients (none for a constant)."""
    return np.asarray(np.roots(poly) if poly.size > 1 else np.zeros(0), dtype=complex)


def as_signal(x: ArrayLike, name: str) -> Array:
    """Return one signal as an (N,) float array; ConfigError naming ``name`` otherwise."""
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr[:, 0]
    if arr.ndim != 1:
        raise ConfigError(f'{name} must be one signal, shape (N,); got {arr.shape}')
    return arr


def prediction_errors(A: Array, B: Array, C: Array, D: Array, F: Array, nk: int, u: Array,
                       y: Array) -> Array:
    """E = D/C (A y - B/F u[t - nk]) with zero initial conditions."""
    num = np.concatenate([np.zeros(nk), B])
    w = sps.lfilter(num, F, u) if B.size else np.zeros_like(u)
    v = sps.lfilter(A, [1.0], y) - w
    return np.asarray(sps.lfilter(D, C, v) if C.size + D.size > 2 else v, dtype=float)
