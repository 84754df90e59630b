"""
Identify a first-order-plus-dead-time model, or a linear model of the toolbox, from a bag.

--model arx|armax|oe|bj fits a polynomial model (orders --na --nb --nc --nd --nf --nk, or
chosen automatically with the table of candidates), --model ss a subspace model (--method
n4sid|moesp|cva, --order or from the singular values); see the README section "The
identification toolbox". The rest of this text is about --model fopdt (the default).

Model: dx/dt = -x/T + K u(t - tau), y = x + v, with time constant T [s], input gain K,
delay tau [s] and DC gain K*T (transfer function K*T/(T s + 1) e^(-tau s)).

Input and output are JointState (or std_msgs numeric) topics, paired by header stamp on
the output's sample grid (the input held between its samples). The first part of the
record is fitted, the last --validation-fraction is held out and the model is simulated
through it (NRMSE fit, MATLAB compare's definition).

Methods: 'oe' (default) searches the delay with ARX least squares, then refines T, K, tau
and the initial state by output-error minimization on the exactly (ZOH) sampled model,
so measurement noise does not bias T and K. 'euler-ls' is the course's least squares on
the Euler discretization with a given --tau (biased by output noise and by the Euler
approximation; shown for comparison).

Prints the data used, T, K, tau and K*T with 95 % intervals, the validation fit, the
noise variances (maximum likelihood from the residuals) and a whiteness test of the
model's one-step prediction errors; --out writes a params file for the plant and kalman
nodes, --plot a PNG.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys

from sysid.bag.signals import parse_topic_spec, read_signal
from sysid.cli import _progress as progress
from sysid.cli._datafile import add_file_arguments, file_options, is_file_input
from sysid.errors import ConfigError, IdentificationError, OutputError
from sysid.ident.batch import bags_in, BatchJob, fit_many, format_summary, write_table
from sysid.ident.data import align_io, IOData
from sysid.ident.fopdt.acceptance import model_problems
from sysid.ident.fopdt.fit import fit_fopdt, FOPDT_METHODS, FopdtFit
from sysid.ident.segments import select_segment
from sysid.ident.subspace.fit import SUBSPACE_METHODS

__all__ = ['add_arguments', 'run']

DEFAULT_INPUT = 'plant/input'
DEFAULT_OUTPUT = 'plant/measurement'
#: Linear model structures fitted by sysid.cli._linear_fit; others but fopdt are grey-box.
LINEAR_MODELS = ('arx', 'armax', 'oe', 'bj', 'ss')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``sysid fit``."""
    parser.add_argument('bag', metavar='BAG', nargs='+',
                        help='rosbag2 folder, .mcap or .db3 file, or an .lvm, .tdms, .csv or '
                        '.mat data file (then --input/--output are FILE:CHANNEL or CHANNEL); '
                        'several bags, or a folder of bags, are fitted in parallel into one '
                        'table')
    parser.add_argument('--model', default='fopdt', metavar='MODEL',
                        help='fopdt: dx/dt = -x/T + K u(t - tau) (default); arx, armax, oe, bj: '
                             'polynomial models; ss: subspace state space; tank, tanks2: '
                             'grey-box one tank / two cascaded tanks with square-root '
                             'outflow; entry:NAME (an installed entry point of group '
                             'estimation_nodes.models) or entry:PATH.py:FUNCTION: a user '
                             'model (with --free)')
    parser.add_argument('--input', default=DEFAULT_INPUT, metavar='TOPIC[:NAME]',
                        help='input topic and signal name (default: %(default)s); --model '
                             'ss takes several, TOPIC:NAME1,NAME2, or a whole topic')
    parser.add_argument('--output', default=DEFAULT_OUTPUT, metavar='TOPIC[:NAME]',
                        help='measured output topic and signal name (default: '
                             '%(default)s); --model ss takes several')
    parser.add_argument('--method', choices=FOPDT_METHODS + SUBSPACE_METHODS,
                        help='fopdt: oe (delay search + output-error fit, default) or euler-ls '
                             '(Euler least squares with a given --tau); ss: n4sid (default), '
                             'moesp or cva')
    parser.add_argument('--tau', type=float, metavar='S',
                        help='known delay tau [s]: required for euler-ls; with oe it fixes '
                             'the delay instead of estimating it')
    parser.add_argument('--max-delay', type=float, metavar='S',
                        help='longest delay searched [s] (default: a third of the estimation '
                             'part, at most 200 samples)')
    parser.add_argument('--validation-fraction', type=float, default=1.0 / 3.0, metavar='F',
                        help='share of the record held out for validation, 0 <= F < 1 '
                             '(default: 1/3)')
    parser.add_argument('--dt', type=float, metavar='S',
                        help='sample period [s] (default: the median step of the output '
                             'stamps)')
    parser.add_argument('--out', metavar='YAML',
                        help='write a params file with the model: one /** section, for plant '
                             'and kalman nodes of any name')
    parser.add_argument('--plot', metavar='PNG', help='write a four-panel PNG of the fit')
    parser.add_argument('--segment', type=int, metavar='N',
                        help='a recording whose stamps start again holds several runs: fit '
                             'run N, counting from 1 (default: the longest)')
    parser.add_argument('--force', action='store_true',
                        help='write --out even when the model is refused (a parameter not '
                             'significant, or a validation fit not better than the mean)')
    add_file_arguments(parser, dt=False)
    batch = parser.add_argument_group('many bags (more than one BAG, or a folder of bags)')
    batch.add_argument('--jobs', type=int, metavar='N',
                       help='worker processes (default: the number of CPUs)')
    batch.add_argument('--scheduler', metavar='ADDRESS',
                       help='run the fits on a Dask distributed cluster, e.g. '
                            'tcp://host:8786 (its workers must see the bags at these paths)')
    batch.add_argument('--table', metavar='CSV', default='fopdt_fits.csv',
                       help='CSV table of the results (default: %(default)s)')
    from sysid.cli._greybox import add_greybox_arguments
    from sysid.cli._linear_fit import add_linear_arguments
    add_linear_arguments(parser)
    add_greybox_arguments(parser)


def _progress(fraction: float, text: str) -> None:
    progress.step(fraction, text)


def _topic(spec: str, what: str, several: bool = False) -> tuple[str, tuple[str, ...] | None]:
    topic, names = parse_topic_spec(spec)
    if names is not None and len(names) != 1 and not several:
        raise ConfigError(f'--{what} must name one signal (TOPIC:NAME); got {spec!r} (only '
                          '--model ss takes several, TOPIC:NAME1,NAME2)')
    return topic, names


def run(args: argparse.Namespace) -> int:
    """Read the bag, fit, print the results; write --out and --plot if asked."""
    u_topic, u_names = _topic(args.input, 'input', args.model == 'ss')
    y_topic, y_names = _topic(args.output, 'output', args.model == 'ss')
    bags = bags_in(args.bag)
    if len(bags) != 1 or bags != list(args.bag) or args.scheduler is not None:
        return _run_many(args, bags)
    args.bag = bags[0]
    _check_outputs(args)
    options = file_options(args) if is_file_input(args.bag, args) else None
    u_sig = read_signal(args.bag, u_topic, u_names, options)
    y_sig = read_signal(args.bag, y_topic, y_names, options)
    u_sig, y_sig, notes = select_segment(u_sig, y_sig, args.segment)
    if args.model == 'ss' and max(u_sig.values.shape[1], y_sig.values.shape[1]) > 1:
        from sysid.cli._mimo_fit import run_mimo
        for note in notes if not args.json else ():
            print(f'  warning: {note}')
        return run_mimo(args, u_sig, y_sig, args.bag)
    data = align_io(u_sig, y_sig, args.dt)
    source = f'bag {args.bag}, input {u_sig.topic}:{data.input_name}, output ' \
             f'{y_sig.topic}:{data.output_name}'
    if not args.json:
        _print_data(args.bag, u_sig.topic, y_sig.topic, data)
        for note in notes:
            print(f'  warning: {note}')
    if args.model in LINEAR_MODELS:
        from sysid.cli._linear_fit import run_linear
        return run_linear(args, data.longest_stretch() if data.gaps else data, source)
    if args.model != 'fopdt':
        return _run_greybox(args, data, source)
    if args.method not in (None, *FOPDT_METHODS):
        raise ConfigError(f'--model fopdt takes --method oe or euler-ls; got {args.method!r}')
    from sysid.cli._linear_fit import check_no_linear_options, fopdt_json
    check_no_linear_options(args)
    fit = fit_fopdt(data, method=args.method or 'oe', max_delay=args.max_delay, tau=args.tau,
                    validation_fraction=args.validation_fraction, progress=_progress)
    problems = model_problems(fit)
    if args.json:
        from sysid.cli._common import dump_json
        print(dump_json(fopdt_json(fit)))
    else:
        _print_fit(fit)
        for problem in problems:
            print(f'  warning: {problem}')
    if args.out and problems and not args.force:
        raise IdentificationError(f'not writing {args.out}: {"; ".join(problems)} (--force '
                                  'writes it anyway)')
    if args.out:
        from sysid.io.paramfile import write_fopdt_params
        written = write_fopdt_params(args.out, fit, source=source)
        if not args.json:
            print(f'wrote {written} (section /**: plant and kalman nodes of any name)')
    if args.plot:
        from sysid.plots import plot_fopdt_fit
        plotted = plot_fopdt_fit(fit, data, args.plot)
        if not args.json:
            print(f'wrote {plotted}')
    return 0


def _run_many(args: argparse.Namespace, bags: list[str]) -> int:
    """Fit every bag in worker processes (or on --scheduler); one table, exit 1 if any failed."""
    if args.out or args.plot:
        raise ConfigError('--out and --plot write one model; give one BAG with them')
    if args.model != 'fopdt':
        raise ConfigError(f'many bags are fitted with --model fopdt only; got {args.model!r} '
                          '(fit grey-box models one bag at a time)')
    if not bags:
        raise ConfigError(f'no bags in {", ".join(args.bag)}: give bag folders, .mcap, .db3 or '
                          'data files, or folders holding them')
    method = args.method or 'oe'
    jobs = [BatchJob(bag, args.input, args.output, method, args.tau, args.max_delay,
                     args.validation_fraction, args.dt) for bag in bags]
    where = f'Dask scheduler {args.scheduler}' if args.scheduler else \
        f'{args.jobs or os.cpu_count() or 1} worker process(es)'
    print(f'fitting {len(jobs)} bags on {where}', file=sys.stderr, flush=True)
    rows = fit_many(jobs, workers=args.jobs, scheduler=args.scheduler)
    print(format_summary(rows))
    print(f'wrote {write_table(rows, args.table)}')
    return 1 if any(row.error is not None for row in rows) else 0


def _run_greybox(args: argparse.Namespace, data: IOData, source: str) -> int:
    from sysid.cli._greybox import print_greybox, run_greybox
    from sysid.io.greybox_params import write_greybox_params
    fit, n = run_greybox(args, data.longest_stretch())
    if args.json:
        from sysid.cli._common import dump_json
        from sysid.cli._greybox import greybox_json
        print(dump_json(greybox_json(fit)))
    else:
        print_greybox(fit)
    if args.out:
        entry = args.model[len('entry:'):] if args.model.startswith('entry:') else None
        path = write_greybox_params(args.out, fit, data.dt, n, source=source, entry_point=entry)
        print(f'wrote {path} (section /**: plant and kalman nodes of any name; '
              'kalman with mode ekf)')
    return 0


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse a --plot that is not a .png, and outputs that would overwrite an input."""
    if args.plot and Path(args.plot).suffix.lower() != '.png':
        raise OutputError(f'--plot writes a PNG image: give a file name ending in .png; got '
                          f'{args.plot!r}')
    bag = Path(args.bag).resolve()
    for option, value in (('--out', args.out), ('--plot', args.plot)):
        if not value:
            continue
        target = Path(value).resolve()
        if target == bag or bag in target.parents:
            raise OutputError(f'{option} {value} would overwrite the input bag {args.bag}; '
                              'write it somewhere else')
    if args.out and args.plot and Path(args.out).resolve() == Path(args.plot).resolve():
        raise OutputError(f'--out and --plot name the same file {args.out}')


def _print_data(bag: str, u_topic: str, y_topic: str, data: IOData) -> None:
    span = data.t[-1] - data.t[0]
    print(f'data: {bag}')
    print(f'  input  {u_topic}:{data.input_name}   output {y_topic}:{data.output_name}')
    print(f'  {data.N} samples, dt = {data.dt:g} s, {span:g} s, {len(data.gaps)} gap(s)')
    for start, end in data.gaps[:10]:
        print(f'    gap {start:.6g} .. {end:.6g} s')
    if len(data.gaps) > 10:
        print(f'    ... and {len(data.gaps) - 10} more')
    for problem in data.problems:
        print(f'  problem: {problem}')


def _print_fit(fit: FopdtFit) -> None:
    method = {'oe': 'output error (delay search + exact ZOH)',
              'euler-ls': 'Euler least squares (given tau)'}[fit.method]
    print(f'FOPDT fit, method {fit.method}: {method}')
    print(f'  estimation samples {fit.fit_start}..{fit.n_estimation - 1} '
          f'({fit.n_estimation - fit.fit_start}), validation {fit.n_validation}'
          + (f', ARX delay start {fit.delay_start} samples' if fit.delay_start is not None
             else ''))
    print(f'  {"parameter":<12}{"estimate":>12}{"95 % interval":>28}{"std":>12}')
    for label, key, unit in (('T [s]', 'T', ''), ('K', 'K', ''), ('tau [s]', 'tau', ''),
                             ('K*T', 'dc_gain', '')):
        lo, hi = fit.ci[key]
        print(f'  {label:<12}{getattr(fit, key):>12.5g}    [{lo:>10.5g}, {hi:>10.5g}]'
              f'{fit.std[key]:>12.3g}{unit}')
    if fit.nrmse_validation is None:
        print(f'  NRMSE fit: estimation {fit.nrmse_estimation:.2f} %, no validation part')
    else:
        print(f'  NRMSE fit: validation {fit.nrmse_validation:.2f} % '
              f'(estimation {fit.nrmse_estimation:.2f} %)')
    white = fit.whiteness
    print(f'  prediction errors: {"white" if white.white else "not white"} (Ljung-Box Q = '
          f'{white.ljung_box_q:.3g}, {white.lags} lags, p = {white.p_value:.3g}, '
          f'alpha = {white.alpha:g}; {white.outside} lag(s) outside ±{white.bound:.3g})')
    print(f'  noise estimates: Q = {fit.Q:.4g} (process, on x), R = {fit.R:.4g} '
          f'(measurement); residual variance {fit.sigma2:.4g}')
    for note in fit.notes:
        print(f'  note: {note}')
