"""
Compare identified models with a bag: free-run simulation and k-step-ahead prediction.

Each MODEL.yaml (written by ``sysid fit --out``, or any params file with a kalman or plant
section) is simulated through the bag's input from an initial state estimated by least
squares over the record. Printed per model: the RMS of the simulation error, the NRMSE fit
[%] (MATLAB compare's definition) and the fits of the k-step-ahead predictions (the
innovation-form predictor with the model's gain K). --json prints one object per model.
"""
from __future__ import annotations

import argparse

import numpy as np

from sysid.cli._common import add_data_arguments, at_model_dt, dump_json, read_io
from sysid.errors import ConfigError
from sysid.ident.validation.compare import compare_model
from sysid.io.modelfile import read_model_file

__all__ = ['add_arguments', 'run']


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add BAG, MODEL... and the options of ``sysid compare``."""
    parser.add_argument('bag', metavar='BAG', help='rosbag2 folder, .mcap or .db3 file, or an '
                        '.lvm, .tdms, .csv or .mat data file')
    parser.add_argument('models', metavar='MODEL.yaml', nargs='+', help='params files')
    add_data_arguments(parser)
    parser.add_argument('--horizons', default='1,5,10', metavar='K,K,..',
                        help='prediction horizons in samples (default: %(default)s)')
    parser.add_argument('--plot', metavar='PNG', help='write measured against simulated')
    parser.add_argument('--json', action='store_true', help='print a JSON list of objects')


def run(args: argparse.Namespace) -> int:
    """Read the bag and the models; print the comparison."""
    try:
        horizons = tuple(int(k) for k in args.horizons.split(','))
    except ValueError as err:
        raise ConfigError(f'--horizons must be integers separated by commas; got '
                          f'{args.horizons!r}') from err
    data, source = read_io(args.bag, args)
    results, times, notes = [], [], []
    for path in args.models:
        im = read_model_file(path)
        used, note = at_model_dt(data, im.model.dt, path)
        results.append(compare_model(im, used.u, used.y, horizons))
        times.append(used.t)
        notes += [note] if note else []
    if args.json:
        print(dump_json([r.as_json() for r in results]))
    else:
        print(f'data: {source}; {data.N} samples, dt = {data.dt:g} s')
        for note in notes:
            print(f'  {note}')
        head = ''.join(f'{f"{k}-step %":>11}' for k in horizons)
        print(f'  {"model":<32}{"sim RMS":>11}{"sim fit %":>11}{head}')
        for r in results:
            cells = ''.join(f'{r.pred_fit_percent[k]:>11.2f}' for k in horizons)
            print(f'  {r.model:<32}{r.sim_rms:>11.5g}{r.sim_fit_percent:>11.2f}{cells}')
    if args.plot:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        fig = Figure(figsize=(9, 4))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        ax.plot(data.t, data.y, 'k', lw=0.8, label='measured')
        for r, t in zip(results, times):
            ax.plot(t, np.asarray(r.y_sim)[:, 0],
                    label=f'{r.model} (fit {r.sim_fit_percent:.1f} %)')
        ax.set_xlabel('t [s]')
        ax.legend()
        ax.grid(True)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=100)
        if not args.json:
            print(f'wrote {args.plot}')
    return 0
