"""Pictures of estimates against the true state, drawn with matplotlib's Agg canvas."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ['plot_estimates']

Array = NDArray[np.float64]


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
