"""Compare estimates with the true state: alignment by stamp, RMSE, and a picture."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from sysid.errors import SysidError

__all__ = ['align_by_stamp', 'plot_estimates', 'rmse']

Array = NDArray[np.float64]


def align_by_stamp(reference: Sequence[int], stamps: Sequence[int], values: Array) -> Array:
    """
    Put ``values`` (one row per stamp) on the ``reference`` stamps; NaN rows where missing.

    Stamps are integer nanoseconds, compared exactly (all come from sample index * Ts).

    """
    values = np.asarray(values, dtype=float).reshape(len(stamps), -1)
    out = np.full((len(reference), values.shape[1]), np.nan)
    position = {int(s): i for i, s in enumerate(reference)}
    for row, stamp in zip(values, stamps):
        i = position.get(int(stamp))
        if i is not None:
            out[i] = row
    return out


def rmse(truth: Array, estimate: Array, skip: int = 0) -> Array:
    """
    Root-mean-square error per column over the rows from ``skip`` on, ignoring NaN rows.

    Parameters
    ----------
    truth, estimate : (N, n) array_like
        True and estimated signals on the same samples.
    skip : int
        Samples left out at the start (an estimator's initial transient).

    """
    truth = np.asarray(truth, dtype=float)[skip:]
    estimate = np.asarray(estimate, dtype=float)[skip:]
    if truth.shape != estimate.shape:
        raise SysidError(f'truth and estimate differ in shape: {truth.shape} vs '
                         f'{estimate.shape}')
    err = estimate - truth
    ok = ~np.isnan(err).any(axis=1)
    if not ok.any():
        raise SysidError('no sample has both the truth and the estimate')
    return np.sqrt(np.mean(err[ok] ** 2, axis=0))


def plot_estimates(path: str | Path, t: Array, truth: Array, state_names: Sequence[str],
                   estimates: Mapping[str, Array], measured: Array | None = None,
                   measured_state: int = 0, title: str = '') -> Path:
    """
    Write a PNG with one panel per state: true, measured (for its state) and each estimate.

    Parameters
    ----------
    path : str or Path
        PNG file to write.
    t : (N,) array_like
        Sample times [s].
    truth : (N, n) array_like
        True states.
    state_names : sequence of str
        Panel titles, one per state.
    estimates : mapping of label to (N, n) array
        Estimates to draw.
    measured : (N,) array_like, optional
        The measurement, drawn in the panel of ``measured_state``.
    measured_state : int
        Which state the measurement measures.
    title : str
        Figure title.

    """
    # A Figure with its own Agg canvas: no pyplot, no process-wide backend change.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = len(state_names)
    fig = Figure(figsize=(10, 2.8 * n + 0.6))
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        if measured is not None and i == measured_state:
            ax.plot(t, measured, '.', color='0.65', markersize=2.5, label='measured')
        ax.plot(t, np.asarray(truth)[:, i], 'k-', linewidth=1.6, label='true')
        for label, est in estimates.items():
            ax.plot(t, np.asarray(est)[:, i], linewidth=1.0, label=label)
        ax.set_ylabel(state_names[i])
        ax.grid(alpha=0.3)
        ax.legend(loc='best', fontsize=8, ncol=len(estimates) + 2)
    axes[-1, 0].set_xlabel('time [s]')
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path
