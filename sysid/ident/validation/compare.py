"""
Validation of identified models on a record: simulation, prediction and residual tests.

Free-run simulation starts from an initial state estimated by least squares; k-step-ahead
predictions use the innovation-form predictor.

The model is the innovation form x[k+1] = A x + B (u - u0) + K e, y = y0 + C x + D (u - u0)
+ e of :class:`sysid.ident.identified_model.IdentifiedModel`. Simulations use
:func:`sysid.ident.subspace.model.filter_state_space` (compiled ``lfilter``); the fit figures
are :func:`sysid.ident.validation.measures.nrmse_fit` (MATLAB ``compare``'s definition); the
residual tests :func:`sysid.ident.validation.measures.whiteness_test` and
:func:`sysid.ident.validation.measures.input_correlation`.
"""
from __future__ import annotations

from collections.abc import Iterator
import contextlib
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from sysid.errors import IdentificationError
from sysid.ident.identified_model import IdentifiedModel
from sysid.ident.subspace.model import filter_state_space
from sysid.ident.validation.measures import (
    input_correlation,
    nrmse_fit,
    whiteness_test,
    WhitenessResult,
)
from sysid.models.statespace import LinearModel

__all__ = ['Comparison', 'ResidualAnalysis', 'compare_model', 'estimate_initial_state',
           'predict_k_step', 'residual_analysis', 'simulate_from']

Array = NDArray[np.float64]
DEFAULT_HORIZONS = (1, 5, 10)
#: Beyond this magnitude a simulated or predicted output has diverged (the estimators'
#: value bound, sysid.estimators.guard.VALUE_BOUND) ...
DIVERGED = 1e100
#: ... and beyond this many times the largest |y - y0| of the data: a fit below -1e8 %
#: says nothing a stable model's fit would not, and its digits break the table.
DIVERGED_DATA_FACTOR = 1e6


class _Diverged(Exception):
    """A simulation or prediction left the finite range or its bound."""


def _limit(im: IdentifiedModel, y: Array) -> float:
    """Return the magnitude of y - y0 beyond which a simulation of y has diverged."""
    scale = float(np.max(np.abs(y - im.y0), initial=0.0)) or 1.0
    return min(DIVERGED, DIVERGED_DATA_FACTOR * scale)


def _bounded(values: Array, im: IdentifiedModel, limit: float = DIVERGED) -> Array:
    if values.size and not (np.isfinite(values).all() and
                            np.abs(values - im.y0).max() <= limit):
        raise _Diverged
    return values


@contextlib.contextmanager
def _divergence(im: IdentifiedModel, what: str, name: str, matrix: Array,
                samples: int) -> Iterator[None]:
    """
    Turn an overflow in the block into one line naming the model, its largest pole and what.

    An overflow is a value beyond DIVERGED, not finite, or the LinAlgError it causes.
    """
    try:
        with np.errstate(all='ignore'):
            yield
    except (_Diverged, np.linalg.LinAlgError) as err:
        radius = float(np.max(np.abs(np.linalg.eigvals(matrix)), initial=0.0))
        cause = f'{name} is unstable (largest |pole| {radius:.6g} > 1)' if radius > 1 else \
            f'its values are too large (largest |pole| of {name}: {radius:.6g})'
        raise IdentificationError(
            f'model {im.name}: its {what} over {samples} samples diverged (beyond '
            f'{DIVERGED_DATA_FACTOR:.0e} times the data or overflowed): {cause}; refit the '
            'model or check the model file') from err


def _signals(model: LinearModel, u: ArrayLike, y: ArrayLike) -> tuple[Array, Array]:
    uu = np.asarray(u, dtype=float).reshape(len(np.asarray(u)), -1)
    yy = np.asarray(y, dtype=float).reshape(len(np.asarray(y)), -1)
    if uu.shape[1] != model.m or yy.shape[1] != model.p or uu.shape[0] != yy.shape[0]:
        raise IdentificationError(f'the model has {model.m} input(s) and {model.p} output(s); '
                                  f'the data give u {uu.shape} and y {yy.shape}')
    return uu, yy


def _free(model: LinearModel, x0: Array, N: int) -> Array:
    impulse = np.zeros((N, 1))
    impulse[0, 0] = 1.0
    return filter_state_space(model.A, (model.A @ x0).reshape(-1, 1), model.C,
                              (model.C @ x0).reshape(-1, 1), impulse)


def estimate_initial_state(im: IdentifiedModel, u: ArrayLike, y: ArrayLike) -> Array:
    """
    x0 minimizing the free-run simulation error over the whole record (least squares).

    y - y0 - G(u - u0) = C A^k x0 is linear in x0; each column is the free response to one
    unit initial state.

    Parameters
    ----------
    im : IdentifiedModel
        The model.
    u, y : (N,) or (N, m), (N, p) array_like
        Raw (absolute) input and output.

    Returns
    -------
    (n,) ndarray
        Initial state (deviation coordinates).

    """
    m = im.model
    uu, yy = _signals(m, u, y)
    forced = filter_state_space(m.A, m.B, m.C, m.D, uu - im.u0)
    target = (yy - im.y0 - forced).reshape(-1)
    eye = np.eye(m.n)
    phi = np.column_stack([_free(m, eye[i], uu.shape[0]).reshape(-1) for i in range(m.n)])
    return np.asarray(np.linalg.lstsq(phi, target, rcond=None)[0], dtype=float)


def simulate_from(im: IdentifiedModel, u: ArrayLike, x0: ArrayLike) -> Array:
    """Free-run output (N, p) in absolute units from the initial state x0."""
    m = im.model
    uu = np.asarray(u, dtype=float).reshape(len(np.asarray(u)), -1)
    start = np.asarray(x0, dtype=float).reshape(m.n)
    return np.asarray(filter_state_space(m.A, m.B, m.C, m.D, uu - im.u0)
                      + _free(m, start, uu.shape[0]) + im.y0, dtype=float)


def predict_k_step(im: IdentifiedModel, u: ArrayLike, y: ArrayLike, k: int,
                   x0: ArrayLike | None = None) -> Array:
    """
    k-step-ahead predictions y_hat(t | t - k) (N, p), absolute units (NaN for t < k).

    The one-step predictor x(t+1|t) = (A - K C) x + (B - K D)(u - u0) + K (y - y0) runs from
    x0 (default: :func:`estimate_initial_state`); from x(t-k+1|t-k) the model runs k - 1
    steps on the known inputs without measurements.

    Parameters
    ----------
    im : IdentifiedModel
        The model (its K is the predictor gain).
    u, y : array_like
        Raw input (N, m) and output (N, p).
    k : int
        Horizon >= 1.
    x0 : array_like, optional
        Predictor start state.

    """
    if k < 1:
        raise IdentificationError(f'the prediction horizon k must be >= 1; got {k}')
    m = im.model
    uu, yy = _signals(m, u, y)
    du, dy = uu - im.u0, yy - im.y0
    start = estimate_initial_state(im, u, y) if x0 is None else np.asarray(x0, dtype=float)
    N = uu.shape[0]
    a_p = m.A - im.K @ m.C
    inputs = np.hstack([du, dy])
    b_p = np.hstack([m.B - im.K @ m.D, im.K])
    # x_pred[t] = x(t|t-1): the state response to (u, y) plus the free response from x0.
    x_pred = filter_state_space(a_p, b_p, np.eye(m.n), np.zeros((m.n, b_p.shape[1])), inputs)
    x_pred += filter_state_space(a_p, (a_p @ start).reshape(-1, 1), np.eye(m.n),
                                 start.reshape(-1, 1), _unit(N))
    out = np.full((N, m.p), np.nan)
    if k > N:
        return out
    t = np.arange(k - 1, N)  # x(t|t-k) starts from x_pred[t - k + 1]
    x = x_pred[t - k + 1]
    for j in range(1, k):
        x = x @ m.A.T + du[t - k + j] @ m.B.T
    out[t] = x @ m.C.T + du[t] @ m.D.T + im.y0
    return out


def _unit(N: int) -> Array:
    impulse = np.zeros((N, 1))
    impulse[0, 0] = 1.0
    return impulse


@dataclass(frozen=True)
class Comparison:
    """
    How one model reproduces a record.

    Attributes
    ----------
    model : str
        Model label.
    sim_rms : float
        RMS of y - y_sim over the record [output units] (first output).
    sim_fit_percent : float
        NRMSE fit [%] of the free-run simulation.
    pred_fit_percent : dict of int to float
        NRMSE fit [%] of the k-step-ahead predictions, by k (samples t >= k).
    x0 : (n,) ndarray
        Estimated initial state.
    y_sim : (N, p) ndarray
        Simulated output.

    """

    model: str
    sim_rms: float
    sim_fit_percent: float
    pred_fit_percent: dict[int, float]
    x0: Array
    y_sim: Array

    def as_json(self) -> dict[str, object]:
        """Return the JSON object of ``sysid compare --json``."""
        return {'model': self.model, 'sim_rms': self.sim_rms,
                'sim_fit_percent': self.sim_fit_percent,
                'pred_fit_percent': {str(k): v for k, v in self.pred_fit_percent.items()}}


def compare_model(im: IdentifiedModel, u: ArrayLike, y: ArrayLike,
                  horizons: tuple[int, ...] = DEFAULT_HORIZONS) -> Comparison:
    """
    Simulate from an estimated initial state and predict k steps ahead; score both.

    Parameters
    ----------
    im : IdentifiedModel
        The model.
    u, y : array_like
        Raw input (N, m) and output (N, p).
    horizons : tuple of int
        Prediction horizons k.

    Returns
    -------
    Comparison
        RMS, NRMSE fits and the simulated output.

    """
    uu, yy = _signals(im.model, u, y)
    m, N, limit = im.model, uu.shape[0], _limit(im, yy)
    with _divergence(im, 'free-run simulation', 'A', m.A, N):
        x0 = estimate_initial_state(im, uu, yy)
        y_sim = _bounded(simulate_from(im, uu, x0), im, limit)
    err = yy[:, 0] - y_sim[:, 0]
    pred = {}
    for k in horizons:
        with _divergence(im, f'{k}-step prediction', 'A - K C', m.A - im.K @ m.C, N):
            y_hat = predict_k_step(im, uu, yy, k, x0)
            _bounded(y_hat[k:], im, limit)  # NaN before sample k: nothing predicted there
        pred[int(k)] = nrmse_fit(yy[k:, 0], y_hat[k:, 0])
    return Comparison(model=im.name, sim_rms=float(np.sqrt(np.mean(err ** 2))),
                      sim_fit_percent=nrmse_fit(yy[:, 0], y_sim[:, 0]), pred_fit_percent=pred,
                      x0=x0, y_sim=y_sim)


@dataclass(frozen=True)
class ResidualAnalysis:
    """
    Residual tests of a model on a record.

    Attributes
    ----------
    residuals : (N,) ndarray
        One-step prediction errors e = y - y_hat(t|t-1) (first output).
    whiteness : WhitenessResult
        Autocorrelation at lags 1..L with the 99 % bound and the Ljung-Box test.
    cross_correlation : (L,) ndarray
        Normalized cross-correlation of e and u at lags 0..L-1.
    cross_bound : float
        99 % bound z_0.995 / sqrt(N) of the cross-correlation.

    """

    residuals: Array
    whiteness: WhitenessResult
    cross_correlation: Array
    cross_bound: float

    @property
    def cross_outside(self) -> int:
        """Lags whose cross-correlation leaves the bound."""
        return int(np.sum(np.abs(self.cross_correlation) > self.cross_bound))


def residual_analysis(im: IdentifiedModel, u: ArrayLike, y: ArrayLike,
                      lags: int = 25) -> ResidualAnalysis:
    """
    Autocorrelation of the one-step prediction errors and their correlation with the input.

    Parameters
    ----------
    im : IdentifiedModel
        The model.
    u, y : array_like
        Raw input (N, m) and output (N, p).
    lags : int
        Lags tested.

    Returns
    -------
    ResidualAnalysis
        Residuals, whiteness test (alpha 0.01) and cross-correlation with its 99 % bound.

    """
    uu, yy = _signals(im.model, u, y)
    m = im.model
    with _divergence(im, 'one-step prediction', 'A - K C', m.A - im.K @ m.C, uu.shape[0]):
        y_hat = predict_k_step(im, uu, yy, 1)
        _bounded(y_hat[1:], im, _limit(im, yy))
    e = yy[:, 0] - y_hat[:, 0]
    white = whiteness_test(e, lags, alpha=0.01)
    cross = input_correlation(e, uu[:, 0], lags)
    bound = float(stats.norm.ppf(0.995) / np.sqrt(e.size))
    return ResidualAnalysis(residuals=e, whiteness=white, cross_correlation=cross,
                            cross_bound=bound)
