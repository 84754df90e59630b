"""
Pictures of identification results, drawn with matplotlib's Agg backend (no screen needed).
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np

from sysid.errors import OutputError

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from sysid.ident.data import IOData
    from sysid.ident.fopdt.fit import FopdtFit

__all__ = ['plot_fopdt_fit']


def plot_fopdt_fit(fit: FopdtFit, data: IOData | None, path: str | Path) -> Path:
    """
    Draw a four-panel PNG of an FOPDT fit and return its path.

    Panels: the input u; measured and simulated output with the estimation and validation
    parts marked (NRMSE in the legend); the residuals' autocorrelation with the whiteness
    bounds; the model's step response K*T (1 - exp(-(t - tau)/T)) for t >= tau, annotated
    with T, K, tau and the DC gain K*T.

    Parameters
    ----------
    fit : FopdtFit
        Result of :func:`sysid.ident.fit_fopdt`.
    data : IOData or None
        Data to show; None (or data with gaps) shows ``fit.data``, the stretch fitted.
    path : str or pathlib.Path
        PNG file to write; its folder must exist.

    Returns
    -------
    pathlib.Path
        The file written.

    """
    shown = fit.data if data is None or data.N != fit.data.N else data
    fig = Figure(figsize=(11, 8.5), layout='constrained')
    FigureCanvasAgg(fig)  # Agg canvas directly: no pyplot state, no display needed
    axes = fig.subplots(2, 2)
    t = shown.t - shown.t[0]
    split = t[fit.n_estimation] if fit.n_estimation < shown.N else t[-1]
    _input_panel(axes[0, 0], t, shown, split)
    _output_panel(axes[0, 1], t, shown, fit, split)
    _whiteness_panel(axes[1, 0], fit)
    _step_panel(axes[1, 1], fit)
    fig.suptitle(f'FOPDT fit ({fit.method}): dx/dt = -x/T + K u(t - tau), '
                 f'{shown.input_name} -> {shown.output_name}', fontsize=13)
    out = Path(path)
    try:
        fig.savefig(out, format='png', dpi=100)
    except OSError as err:
        raise OutputError(f'cannot write the plot {out}: {err.strerror or err}') from err
    return out


def _mark_split(ax: Axes, split: float, t_end: float) -> None:
    ax.axvspan(split, t_end, color='0.92', zorder=0)
    ax.axvline(split, color='0.5', linestyle='--', linewidth=1)


def _input_panel(ax: Axes, t: np.ndarray, data: IOData, split: float) -> None:
    _mark_split(ax, split, t[-1])
    ax.step(t, data.u, where='post', color='tab:blue', linewidth=1)
    ax.set_title(f'input {data.input_name} (validation part shaded)')
    ax.set_xlabel('time [s]')
    ax.set_ylabel(data.input_name)
    ax.grid(True, alpha=0.3)


def _output_panel(ax: Axes, t: np.ndarray, data: IOData, fit: FopdtFit, split: float) -> None:
    _mark_split(ax, split, t[-1])
    est, val = slice(0, fit.n_estimation), slice(fit.n_estimation, data.N)
    ax.plot(t, data.y, color='0.55', linewidth=0.8, label='measured')
    ax.plot(t[est], fit.y_sim[est], color='tab:orange', linewidth=1.4,
            label=f'simulated, estimation (fit {fit.nrmse_estimation:.1f} %)')
    if fit.nrmse_validation is not None:
        ax.plot(t[val], fit.y_sim[val], color='tab:red', linewidth=1.4,
                label=f'simulated, validation (fit {fit.nrmse_validation:.1f} %)')
    ax.set_title(f'output {data.output_name}: measured vs simulated (NRMSE fit)')
    ax.set_xlabel('time [s]')
    ax.set_ylabel(data.output_name)
    ax.legend(loc='best', fontsize=8, framealpha=0.85)
    ax.grid(True, alpha=0.3)


def _whiteness_panel(ax: Axes, fit: FopdtFit) -> None:
    white = fit.whiteness
    lags = np.arange(1, white.lags + 1)
    ax.axhspan(-white.bound, white.bound, color='tab:green', alpha=0.15,
               label=f'±{white.bound:.3f} ({100 * (1 - white.alpha):.0f} % bound)')
    ax.vlines(lags, 0, white.autocorr, color='tab:blue', linewidth=2)
    ax.plot(lags, white.autocorr, 'o', color='tab:blue', markersize=3)
    ax.axhline(0, color='k', linewidth=0.6)
    verdict = 'white' if white.white else 'not white'
    ax.set_title(f'prediction-error autocorrelation: {verdict} '
                 f'(Ljung-Box p = {white.p_value:.3g})')
    ax.set_xlabel('lag [samples]')
    ax.set_ylabel('r(lag)')
    ax.legend(loc='upper right', fontsize=8)
    ax.grid(True, alpha=0.3)


def _step_panel(ax: Axes, fit: FopdtFit) -> None:
    # The analytic step response of K*T/(T s + 1) e^(-tau s); python-control has no
    # continuous dead time, so this is shorter than a Pade approximation and exact.
    t = np.linspace(0.0, fit.tau + 6.0 * fit.T, 600)
    y = np.where(t >= fit.tau, fit.dc_gain * (1.0 - np.exp(-(t - fit.tau) / fit.T)), 0.0)
    ax.plot(t, y, color='tab:purple', linewidth=1.6)
    ax.axhline(fit.dc_gain, color='0.5', linestyle=':', linewidth=1)
    ax.axvline(fit.tau, color='0.5', linestyle=':', linewidth=1)
    ax.axvline(fit.tau + fit.T, color='0.7', linestyle=':', linewidth=1)
    text = '\n'.join(f'{label} = {getattr(fit, key):.4g}  [{lo:.4g}, {hi:.4g}]'
                     for label, key, (lo, hi) in (
                         ('T', 'T', fit.ci['T']), ('K', 'K', fit.ci['K']),
                         ('tau', 'tau', fit.ci['tau']), ('K*T', 'dc_gain', fit.ci['dc_gain'])))
    ax.text(0.97, 0.05, text + '\n(95 % intervals)', transform=ax.transAxes, ha='right',
            va='bottom', fontsize=9, family='monospace',
            bbox={'boxstyle': 'round', 'facecolor': 'white', 'alpha': 0.9})
    ax.set_title('unit step response of the model')
    ax.set_xlabel('time since the step [s]')
    ax.set_ylabel(fit.data.output_name)
    ax.grid(True, alpha=0.3)
