"""A fused estimate beside the truth and each sensor's measurements, one panel per state."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ['plot_fused']

Array = NDArray[np.float64]


def plot_fused(path: str | Path, state_names: Sequence[str],
               estimates: Mapping[str, tuple[Array, Array]],
               truth: tuple[Array, Array] | None = None,
               measurements: Mapping[str, tuple[Array, Array, int]] | None = None,
               title: str = '') -> Path:
    """
    Write a PNG with one panel per state: truth, measurements and estimates, each on its times.

    Parameters
    ----------
    path : str or Path
        PNG file to write.
    state_names : sequence of str
        Panel titles, one per state.
    estimates : mapping of label to (t, x)
        Times [s] (N,) and states (N, n) of each estimate (sensors update at their own
        stamps, so every curve has its own times).
    truth : (t, x), optional
        The true state.
    measurements : mapping of label to (t, values, state), optional
        A sensor's measurements in the units of the state they measure (y / gain,
        :meth:`sysid.estimators.fusion_bag.FusedBag.measured_states`), drawn as dots in
        that state's panel.
    title : str
        Figure title.

    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = len(state_names)
    fig = Figure(figsize=(10, 2.8 * n + 0.6))
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)
    points = dict(measurements or {})
    # one colour per label in every panel; times from the first sample on
    colours = {label: f'C{k % 10}' for k, label in enumerate([*points, *estimates])}
    times = [np.asarray(t, dtype=float) for t, _, _ in points.values()]
    times += [np.asarray(t, dtype=float) for t, _ in estimates.values()]
    times += [] if truth is None else [np.asarray(truth[0], dtype=float)]
    t0 = min((float(t[0]) for t in times if t.size), default=0.0)
    for i, ax in enumerate(axes[:, 0]):
        for k, (label, (t, values, state)) in enumerate(points.items()):
            if state == i:
                sparse = len(values) < 100  # a slow sensor: larger, on top
                ax.plot(np.asarray(t) - t0, values, 'osD^'[k % 4], markersize=5 if sparse else 3,
                        alpha=0.9 if sparse else 0.5, zorder=3 if sparse else 1,
                        color=colours[label], label=label)
        if truth is not None:
            ax.plot(np.asarray(truth[0]) - t0, np.asarray(truth[1])[:, i], 'k-',
                    linewidth=1.6, label='true')
        for label, (t, x) in estimates.items():
            ax.plot(np.asarray(t) - t0, np.asarray(x)[:, i], linewidth=1.0,
                    color=colours[label], label=label)
        ax.set_ylabel(state_names[i])
        ax.grid(alpha=0.3)
        ax.legend(loc='best', fontsize=8, ncol=3)
    axes[-1, 0].set_xlabel('time since the first sample [s]')
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path
