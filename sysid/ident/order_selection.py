"""
Order and delay selection of polynomial models by AIC, FPE or validation fit.

Every candidate is fitted and tabulated (:class:`OrderCandidate`); the chosen one is the
best by the criterion, or for 'fit' the simplest within ``fit_tolerance`` of the best.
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
from sysid.ident.polymodel import as_signal, PolynomialModel
from sysid.ident.polynomial import fit_polynomial
from sysid.ident.validation import nrmse_fit

__all__ = ['OrderCandidate', 'OrderSelection', 'arx_delay', 'select_order']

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
    if criterion not in ('aic', 'fpe', 'fit'):
        raise ConfigError(f'criterion must be aic, fpe or fit; got {criterion!r}')
    if not 0.0 <= validation_fraction < 1.0:
        raise ConfigError(f'validation_fraction must be in [0, 1); got {validation_fraction!r}')
    if criterion == 'fit' and validation_fraction == 0.0:
        raise ConfigError('criterion fit needs a validation part: give validation_fraction > 0')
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
