"""
Order and delay selection of polynomial and subspace models by AIC, FPE or validation fit.

Every candidate is fitted and tabulated (:class:`OrderCandidate`); the chosen one is the
best by the criterion, or for 'fit' the simplest within ``fit_tolerance`` of the best.
Subspace models (:func:`select_subspace_order`) get the same table and rules, with the
loss of their innovations (the one-step prediction errors of the identified predictor):
the singular values alone miss a resonance of small gain next to a large one, which
both criteria see in what the model predicts and simulates.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal as sps

from sysid.errors import ConfigError, IdentificationError
from sysid.ident.arx import arx_regressors
from sysid.ident.polynomial.fit import fit_polynomial
from sysid.ident.polynomial.model import as_signal, PolynomialModel
from sysid.ident.subspace.fit import fit_subspace
from sysid.ident.subspace.model import SubspaceModel
from sysid.ident.validation.measures import nrmse_fit

__all__ = ['OrderCandidate', 'OrderSelection', 'SubspaceSelection', 'arx_delay', 'select_order',
           'select_subspace_order']

Array = NDArray[np.float64]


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
    _check_criterion(criterion, validation_fraction)
    uu, yy = as_signal(u, 'u'), as_signal(y, 'y')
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
    chosen = _choose(rows, scores, criterion, fit_tolerance)
    model = replace(models[chosen], u0=float(u0), y0=float(y0))
    return OrderSelection(model=model, candidates=tuple(rows), criterion=criterion,
                          chosen=chosen)


def _check_criterion(criterion: str, validation_fraction: float) -> None:
    if criterion not in ('aic', 'fpe', 'fit'):
        raise ConfigError(f'criterion must be aic, fpe or fit; got {criterion!r}')
    if not 0.0 <= validation_fraction < 1.0:
        raise ConfigError(f'validation_fraction must be in [0, 1); got {validation_fraction!r}')
    if criterion == 'fit' and validation_fraction == 0.0:
        raise ConfigError('criterion fit needs a validation part: give validation_fraction > 0')


def _choose(rows: list[OrderCandidate], scores: list[float], criterion: str,
            fit_tolerance: float) -> int:
    """Index of the best score; for 'fit' the fewest parameters within the tolerance."""
    if criterion == 'fit':
        best = float(np.min(scores))
        near = [i for i, s in enumerate(scores) if s <= best + fit_tolerance]
        return min(near, key=lambda i: (rows[i].parameters, scores[i]))
    return int(np.argmin(scores))


@dataclass(frozen=True)
class SubspaceSelection:
    """
    Outcome of :func:`select_subspace_order`: the chosen model and the candidate table.

    Attributes
    ----------
    model : SubspaceModel
        The chosen candidate (fitted on the estimation part).
    candidates : tuple of OrderCandidate
        One row per order n = 1..max_order (orders ``{'n': n}``); loss is det of the
        innovation covariance R.
    criterion : str
        'aic', 'fpe' or 'fit'.
    chosen : int
        Index of the chosen candidate.
    by_singular_values : int
        The order the largest drop of the singular values alone would give.

    """

    model: SubspaceModel
    candidates: tuple[OrderCandidate, ...]
    criterion: str
    chosen: int
    by_singular_values: int


def select_subspace_order(u: ArrayLike, y: ArrayLike, *, dt: float, max_order: int = 10,
                          method: str = 'n4sid', horizon: int | None = None,
                          criterion: str = 'fit', validation_fraction: float = 1.0 / 3.0,
                          stable: bool = False, feedthrough: bool = True,
                          fit_tolerance: float = 0.5, u0: ArrayLike | None = None,
                          y0: ArrayLike | None = None) -> SubspaceSelection:
    """
    Choose the order of a subspace model as :func:`select_order` chooses polynomial orders.

    Candidates n = 1 .. max_order (at most horizon p - 1), each fitted by
    :func:`sysid.ident.subspace.fit.fit_subspace` on the first ``1 - validation_fraction`` of
    the record with one common horizon. Loss V = det R, R the covariance of the
    innovations; d = n (m + 2 p) + p m (feedthrough) + n (x0) parameters. 'aic': N log V +
    2 d; 'fpe': V (1 + d/N) / (1 - d/N); 'fit': the free-run NRMSE on the validation part
    (simulated from the estimated x0 through the whole record), the smallest model within
    ``fit_tolerance`` points of the best. A candidate whose simulation diverges gets no fit.

    Parameters
    ----------
    u, y : (N,) or (N, k) array_like
        Input and output deviations from the operating point.
    dt : float
        Sample period [s].
    max_order : int
        Largest n tried.
    method, horizon, stable, feedthrough
        As for :func:`sysid.ident.subspace.fit.fit_subspace` (horizon default from max_order).
    criterion : str
        'aic', 'fpe' or 'fit'.
    validation_fraction : float
        Share held out, in [0, 1); 'fit' needs it above 0.
    fit_tolerance : float
        Percentage points of validation fit traded for fewer parameters ('fit').
    u0, y0 : array_like, optional
        Operating point stored with the model.

    Returns
    -------
    SubspaceSelection
        Chosen model, candidate table and the singular values' own pick.

    """
    _check_criterion(criterion, validation_fraction)
    if max_order < 1:
        raise ConfigError(f'max_order must be >= 1; got {max_order}')
    uu, yy = np.asarray(u, dtype=float), np.asarray(y, dtype=float)
    uu = uu[:, None] if uu.ndim == 1 else uu
    yy = yy[:, None] if yy.ndim == 1 else yy
    n_est = int(round(uu.shape[0] * (1.0 - validation_fraction)))
    p = yy.shape[1]
    rows_i = horizon if horizon is not None else max(2 * max_order, 10) // p

    def fit(order: int | None) -> SubspaceModel:
        return fit_subspace(uu[:n_est], yy[:n_est], dt=dt, order=order, method=method,
                            horizon=rows_i, max_order=max_order, stable=stable,
                            feedthrough=feedthrough, u0=u0, y0=y0)

    first = fit(None)
    top = min(max_order, first.horizon * p - 1)
    if top < 1:  # a horizon of one block row (one output) leaves no order to compare
        raise ConfigError(f'horizon {first.horizon} leaves no model order to choose from '
                          f'(orders up to horizon x outputs - 1 = {first.horizon * p - 1}); '
                          'give a longer --horizon or a fixed --order')
    rows: list[OrderCandidate] = []
    models: list[SubspaceModel] = []
    scores: list[float] = []
    for n in range(1, top + 1):
        model = first if n == first.order else fit(n)
        row = _subspace_row(model, uu, yy, n_est, feedthrough)
        rows.append(row)
        models.append(model)
        scores.append(row.aic if criterion == 'aic' else row.fpe if criterion == 'fpe'
                      else -row.fit_percent if np.isfinite(row.fit_percent) else np.inf)
    chosen = _choose(rows, scores, criterion, fit_tolerance)
    return SubspaceSelection(model=models[chosen], candidates=tuple(rows), criterion=criterion,
                             chosen=chosen, by_singular_values=first.order)


def _subspace_row(model: SubspaceModel, u: Array, y: Array, n_est: int,
                  feedthrough: bool) -> OrderCandidate:
    """Return the table row of one subspace candidate (u, y: deviations, whole record)."""
    n, m, p = model.order, u.shape[1], y.shape[1]
    d = n * (m + 2 * p) + (p * m if feedthrough else 0) + n
    big_n = n_est
    loss = float(max(np.linalg.det(np.atleast_2d(model.R)), 1e-300))
    fit = float('nan')
    if n_est < u.shape[0] - 2:
        with np.errstate(all='ignore'):
            sim = model.simulate(u + model.u0)[n_est:] - model.y0
        if np.all(np.isfinite(sim)) and np.max(np.abs(sim)) < 1e12:
            fit = float(np.mean([nrmse_fit(y[n_est:, q], sim[:, q]) for q in range(p)]))
    stable = bool(np.max(np.abs(np.linalg.eigvals(model.model.A))) < 1.0)
    return OrderCandidate(orders={'n': n}, parameters=d, loss=loss,
                          aic=float(big_n * math.log(loss) + 2 * d),
                          fpe=float(loss * (1 + d / big_n) / max(1 - d / big_n, 1e-12)),
                          fit_percent=fit, stable=stable)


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
    uu, yy = as_signal(u, 'u'), as_signal(y, 'y')
    start = order + max_nk
    if uu.size < start + 4 * order + 10:
        raise IdentificationError(f'{uu.size} samples are too few for a delay search up to '
                                  f'{max_nk} samples')
    losses = []
    for nk in range(max_nk + 1):
        phi, target = arx_regressors(uu, yy, order, order, nk, start)
        theta = np.linalg.lstsq(phi, target, rcond=None)[0]
        r = target - phi @ theta
        losses.append(float(r @ r))
    return int(np.argmin(losses))
