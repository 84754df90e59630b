"""
Residual analysis of an identified model on a bag.

The one-step prediction errors e of the model (innovation-form predictor, initial state
estimated) are tested for whiteness (autocorrelation at lags 1..L, 99 % bounds
z_0.995/sqrt(N), Ljung-Box) and for correlation with the input (lags 0..L-1, same bound):
a model that leaves input-driven dynamics unexplained shows cross-correlation outside it.
"""
from __future__ import annotations

import argparse

import numpy as np

from sysid.cli._common import add_data_arguments, at_model_dt, dump_json, read_io
from sysid.ident.validation.compare import residual_analysis
from sysid.io.modelfile import read_model_file

__all__ = ['add_arguments', 'run']


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add BAG, MODEL and the options of ``sysid resid``."""
    parser.add_argument('bag', metavar='BAG', help='rosbag2 folder, .mcap or .db3 file, or an '
                        '.lvm, .tdms, .csv or .mat data file')
    parser.add_argument('model', metavar='MODEL.yaml', help='params file')
    add_data_arguments(parser)
    parser.add_argument('--lags', type=int, default=25, metavar='L',
                        help='lags tested (default: %(default)s)')
    parser.add_argument('--plot', metavar='PNG', help='write both correlations with bounds')
    parser.add_argument('--json', action='store_true', help='print a JSON object')


def run(args: argparse.Namespace) -> int:
    """Print (and plot) the residual tests."""
    data, source = read_io(args.bag, args)
    im = read_model_file(args.model)
    data, note = at_model_dt(data, im.model.dt, args.model)
    res = residual_analysis(im, data.u, data.y, args.lags)
    white = res.whiteness
    if args.json:
        print(dump_json({'model': im.name, 'autocorrelation': white.autocorr.tolist(),
                         'cross_correlation': res.cross_correlation.tolist(),
                         'bound_99': white.bound, 'ljung_box_q': white.ljung_box_q,
                         'p_value': white.p_value, 'white': white.white,
                         'auto_outside': white.outside, 'cross_outside': res.cross_outside}))
    else:
        print(f'data: {source}; {data.N} samples; model {im.name}')
        if note:
            print(f'  {note}')
        print(f'  residual autocorrelation, lags 1..{white.lags}: {white.outside} outside '
              f'±{white.bound:.4f} (99 %); Ljung-Box Q = {white.ljung_box_q:.4g}, p = '
              f'{white.p_value:.3g}: {"white" if white.white else "not white"}')
        print(f'  input cross-correlation, lags 0..{args.lags - 1}: {res.cross_outside} '
              f'outside ±{res.cross_bound:.4f} (99 %), largest '
              f'{np.max(np.abs(res.cross_correlation)):.4f}')
    if args.plot:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        fig = Figure(figsize=(8, 6))
        FigureCanvasAgg(fig)
        for i, (title, lags, values, bound) in enumerate((
                ('autocorrelation of e', np.arange(1, white.lags + 1), white.autocorr,
                 white.bound),
                ('cross-correlation of e and u', np.arange(args.lags), res.cross_correlation,
                 res.cross_bound))):
            ax = fig.add_subplot(2, 1, i + 1)
            ax.stem(lags, values)
            ax.axhspan(-bound, bound, color='0.85', label='99 % bound')
            ax.set_title(title)
            ax.set_xlabel('lag [samples]')
            ax.legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=100)
        if not args.json:
            print(f'wrote {args.plot}')
    return 0
