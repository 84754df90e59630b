"""
Subspace identification of models with several inputs and outputs, from recorded signals.

The pipeline of ``sysid fit --model ss`` for m inputs and p outputs: :func:`align_mimo` puts
the signals on the output's sample grid exactly as :func:`sysid.ident.data.align_io` does
for one pair (it runs align_io on the row numbers, so the pairing, the dropped samples and
the gaps are the same), :func:`fit_subspace_mimo` removes each channel's mean (the
operating point), optionally divides by each channel's standard deviation, takes a common
input delay out, fits :func:`sysid.ident.subspace.fit.fit_subspace` on the first part and
scores each output on the held-out rest (:func:`score_outputs`: free-run simulation from
an estimated initial state and k-step predictions, as ``sysid compare`` scores one).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from sysid.errors import ConfigError, IdentificationError
from sysid.ident.data import align_io, MAX_MAGNITUDE, SignalLike
from sysid.ident.identified_model import IdentifiedModel
from sysid.ident.subspace.fit import fit_subspace
from sysid.ident.subspace.model import SubspaceModel
from sysid.ident.validation.compare import estimate_initial_state, predict_k_step, simulate_from
from sysid.ident.validation.measures import nrmse_fit

__all__ = ['MimoData', 'MimoFit', 'OutputScore', 'align_mimo', 'fit_subspace_mimo',
           'score_outputs', 'with_delay']

Array = NDArray[np.float64]


@dataclass(frozen=True)
class MimoData:
    """
    Inputs and outputs on one sample grid.

    Attributes
    ----------
    t : (N,) ndarray
        Sample times [s] (the output's stamps).
    u : (N, m) ndarray
        Inputs, each held from its last message at or before t.
    y : (N, p) ndarray
        Outputs.
    dt : float
        Sample period [s].
    gaps : tuple of (float, float)
        Missing stretches of the grid (start, end) [s].
    problems : tuple of str
        What was dropped or odd.
    input_names, output_names : tuple of str
        Channel names.

    """

    t: Array
    u: Array
    y: Array
    dt: float
    gaps: tuple[tuple[float, float], ...]
    problems: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]


@dataclass(frozen=True)
class _Rows:
    """A signal whose one column is the row number of the usable rows (NaN elsewhere)."""

    topic: str
    names: Sequence[str]
    t: Array
    values: Array
    problems: tuple[str, ...]


def _rows(sig: SignalLike) -> tuple[_Rows, Array]:
    values = np.asarray(sig.values, dtype=float).reshape(len(np.asarray(sig.t)), -1)
    with np.errstate(invalid='ignore'):
        usable = np.all(np.isfinite(values) & (np.abs(values) <= MAX_MAGNITUDE), axis=1)
    index = np.where(usable, np.arange(values.shape[0], dtype=float), np.nan)
    return _Rows(sig.topic, ('row',), np.asarray(sig.t, dtype=float), index[:, None],
                 tuple(sig.problems)), values


def align_mimo(u: SignalLike, y: SignalLike, dt: float | None = None) -> MimoData:
    """
    Pair every input column with every output column by stamp, on the output's grid.

    Parameters
    ----------
    u, y : SignalLike
        Input and output signals, any number of columns each (``values`` (N, k)).
    dt : float, optional
        Sample period [s]; default the median step of y's stamps.

    Returns
    -------
    MimoData
        The aligned samples. A row with a NaN (or a value beyond 1e100) in any column is
        dropped whole.

    """
    u_rows, u_values = _rows(u)
    y_rows, y_values = _rows(y)
    data = align_io(u_rows, y_rows, dt)
    return MimoData(data.t, u_values[data.u.astype(int)], y_values[data.y.astype(int)],
                    data.dt, data.gaps, data.problems, tuple(u.names), tuple(y.names))


def longest_stretch(data: MimoData) -> MimoData:
    """Return the longest stretch of ``data`` without a gap (all of it when it has none)."""
    if not data.gaps:
        return data
    breaks = [0, *(int(np.searchsorted(data.t, end)) for _, end in data.gaps), data.t.size]
    start, stop = max(zip(breaks, breaks[1:]), key=lambda ab: ab[1] - ab[0])
    part = slice(start, stop)
    return MimoData(data.t[part], data.u[part], data.y[part], data.dt, (), data.problems,
                    data.input_names, data.output_names)


@dataclass(frozen=True)
class OutputScore:
    """How one output is reproduced: simulation RMS, NRMSE fit and k-step fits [%]."""

    name: str
    sim_rms: float
    sim_fit_percent: float
    pred_fit_percent: dict[int, float]


def score_outputs(im: IdentifiedModel, u: Array, y: Array, names: Sequence[str],
                  horizons: Sequence[int] = (1, 5, 10)) -> list[OutputScore]:
    """
    Score each output of a model on a record (raw units), as ``sysid compare`` scores one.

    Parameters
    ----------
    im : IdentifiedModel
        The model (its K is the predictor gain).
    u : (N, m) ndarray
        Raw inputs.
    y : (N, p) ndarray
        Raw outputs.
    names : sequence of str
        Output names.
    horizons : sequence of int
        Prediction horizons k.

    Returns
    -------
    list of OutputScore
        One per output.

    """
    x0 = estimate_initial_state(im, u, y)
    y_sim = simulate_from(im, u, x0)
    preds = {k: predict_k_step(im, u, y, k, x0) for k in horizons}
    scores = []
    for q, name in enumerate(names):
        err = y[:, q] - y_sim[:, q]
        scores.append(OutputScore(
            name, float(np.sqrt(np.mean(err ** 2))), float(nrmse_fit(y[:, q], y_sim[:, q])),
            {k: float(nrmse_fit(y[k:, q], p[k:, q])) for k, p in preds.items()}))
    return scores


@dataclass(frozen=True)
class MimoFit:
    """
    The result of :func:`fit_subspace_mimo`.

    Attributes
    ----------
    subspace : SubspaceModel
        The fit in physical units, without the delay states.
    identified : IdentifiedModel
        The model with its delay states, as the params file holds it.
    nk : int
        Input delay [samples] (0: D estimated; nk >= 1: D = 0 and nk - 1 delay samples).
    steps : tuple of str
        The preprocessing, in order (the provenance).
    n_estimation : int
        Samples fitted.
    scores : list of OutputScore or None
        Per output, on the validation part (None without one).

    """

    subspace: SubspaceModel
    identified: IdentifiedModel
    nk: int
    steps: tuple[str, ...]
    n_estimation: int
    scores: list[OutputScore] | None


def fit_subspace_mimo(data: MimoData, *, nk: int = 1, order: int | None = None,
                      method: str = 'n4sid', horizon: int | None = None,
                      max_order: int = 10, stable: bool = False, normalize: bool = False,
                      validation_fraction: float = 1.0 / 3.0) -> MimoFit:
    """
    Identify an m-input, p-output innovation model from aligned data.

    The means of the whole record are the operating point u0, y0; with ``normalize`` every
    channel is divided by its standard deviation for the fit and the model is scaled back
    (:meth:`SubspaceModel.rescaled`), which weighs the outputs alike in N4SID and MOESP.
    nk >= 1 shifts the inputs by nk - 1 samples and fits D = 0, putting the shift back as
    delay states; nk = 0 estimates D. The last ``validation_fraction`` is held out.

    Parameters
    ----------
    data : MimoData
        Aligned samples.
    nk : int
        Common input delay [samples] >= 0.
    order, method, horizon, max_order, stable
        As :func:`sysid.ident.subspace.fit.fit_subspace`.
    normalize : bool
        Divide each channel by its standard deviation for the fit.
    validation_fraction : float
        Share held out, in [0, 1).

    Returns
    -------
    MimoFit
        Model, provenance and per-output scores.

    """
    if nk < 0:
        raise ConfigError(f'the input delay nk must be >= 0 samples; got {nk}')
    if not 0.0 <= validation_fraction < 1.0:
        raise ConfigError(f'the validation fraction must be in [0, 1); got '
                          f'{validation_fraction!r}')
    u0, y0 = data.u.mean(axis=0), data.y.mean(axis=0)
    du, dy = data.u - u0, data.y - y0
    steps = [f'detrend mean: u0 = {np.array2string(u0, precision=6)}, y0 = '
             f'{np.array2string(y0, precision=6)}']
    su, sy = np.ones(u0.size), np.ones(y0.size)
    if normalize:
        su, sy = du.std(axis=0), dy.std(axis=0)
        if np.any(su == 0) or np.any(sy == 0):
            raise IdentificationError('a channel is constant, so it cannot be normalized')
        steps.append(f'normalize: u / {np.array2string(su, precision=6)}, y / '
                     f'{np.array2string(sy, precision=6)} (the model is scaled back to '
                     'physical units)')
    N = data.t.size
    cut = N if validation_fraction == 0.0 else int(round(N * (1.0 - validation_fraction)))
    if cut < 2 or (validation_fraction and N - cut < 2):
        raise IdentificationError(f'{N} samples cannot be split at {validation_fraction:g}')
    if cut < N:
        steps.append(f'split: estimation samples 0..{cut - 1}, validation {cut}..{N - 1}')
    shift = max(nk - 1, 0)
    if shift >= cut - 2:
        raise IdentificationError(f'a delay of {nk} samples leaves too few of {cut}')
    if shift:
        steps.append(f'remove delay: {shift} samples ({shift * data.dt:g} s)')
    u_fit = (du / su)[:cut - shift] if shift else (du / su)[:cut]
    y_fit = (dy / sy)[shift:cut]
    sub = fit_subspace(u_fit, y_fit, dt=data.dt, order=order, method=method,
                       horizon=horizon, max_order=max_order, stable=stable,
                       feedthrough=nk == 0, u0=u0, y0=y0)
    if normalize:
        sub = sub.rescaled(su, sy)
    identified = with_delay(sub, shift)
    scores = None
    if cut < N:
        scores = score_outputs(identified, data.u[cut:], data.y[cut:], data.output_names)
    return MimoFit(sub, identified, nk, tuple(steps), y_fit.shape[0], scores)


def with_delay(fit: SubspaceModel, shift: int, label: str = 'fit') -> IdentifiedModel:
    """Return the innovation model with ``shift`` delay states (K and Q padded with 0)."""
    model = fit.model.with_input_delay(shift)
    extra = model.n - fit.model.n
    K = np.vstack([fit.K, np.zeros((extra, fit.K.shape[1]))])
    Q = np.zeros((model.n, model.n))
    Q[:fit.model.n, :fit.model.n] = fit.Q
    model = type(model).from_matrices(model.A, model.B, model.C, model.D, dt=model.dt)
    info = {} if label == 'fit' else {'label': label}
    return IdentifiedModel(model=model, Q=Q, R=fit.R, u0=fit.u0, y0=fit.y0, K=K, info=info,
                           path=label)
