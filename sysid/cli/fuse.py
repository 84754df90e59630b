"""
Fuse the sensors of a bag offline, as the kalman (or observer) node with sensors does.

Reads each sensor's topic (sensors.NAME.topic; JointState by the sensor's outputs, or
FluidPressure, Temperature, Range, with the message's variance as R where
sensors.NAME.use_message_variance is set) and the input topic of the --node section of
--params, and runs the node's fusion on them (its mode: time_varying, steady_state, ekf or
ukf; --observer: the observer node's gains): the numbers the node publishes on ~/estimate
for the same messages. Where the params leave a parameter out, the node's default applies
(history_length 1 s, gating.false_alarm 1e-6, input_topic plant/input,
sensors.NAME.topic plant/NAME; no sensors: one on plant/measurement with every output).
Printed per sensor: samples, rate, late, rejected, gated and the mean NIS (about the
number of the sensor's outputs for a consistent filter); and, when the bag has the
plant's state topic, the RMSE of the fused estimate against the true state.

Events go in stamp order (--order stamp: nothing is late) or in the order the recorder
received them (--order arrival: a measurement older than history_length before the newest
one is dropped and counted late, as a node receiving it that late drops it).
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path
from typing import Any

import numpy as np

from sysid.cli._common import dump_json
from sysid.estimators.fusion_bag import fuse_bag, FUSE_ORDERS, FusedBag
from sysid.io.config import load_params

__all__ = ['add_arguments', 'run']

_COLUMNS = (('samples', 'samples', 'd'), ('rate', 'rate Hz', '.3f'), ('late', 'late', 'd'),
            ('rejected', 'rejected', 'd'), ('gated', 'gated', 'd'),
            ('nis_mean', 'NIS mean', '.3f'))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add BAG and the options of ``sysid fuse``."""
    parser.add_argument('bag', metavar='BAG', help='rosbag2 folder, .mcap or .db3 file')
    parser.add_argument('--params', required=True, metavar='PARAMS.yaml',
                        help='params file of the kalman node (e.g. config/tank_fusion.yaml)')
    parser.add_argument('--observer', action='store_true',
                        help="the observer node's fusion (a Luenberger gain per sensor set, "
                             'no covariance) instead of the kalman node\'s')
    parser.add_argument('--node', metavar='NAME',
                        help='node whose section of --params applies, /** merged in '
                             '(default: kalman, or observer with --observer)')
    parser.add_argument('--order', choices=FUSE_ORDERS, default='stamp',
                        help='events in stamp order or in the order the bag received them '
                             '(default: %(default)s)')
    parser.add_argument('--state-topic', default='plant/state', metavar='TOPIC',
                        help='true state for the RMSE, used when the bag has it (default: '
                             '%(default)s)')
    parser.add_argument('--skip', type=float, default=0.0, metavar='S',
                        help='seconds after the first stamp left out of the RMSE (the '
                             'initial transient; default: %(default)s)')
    parser.add_argument('--out', metavar='CSV',
                        help='write every stamp: stamp_ns, t [s], the states, their '
                             'variances and the sensors used')
    parser.add_argument('--plot', metavar='PNG',
                        help='write the fused estimate beside the truth and the sensors')
    parser.add_argument('--json', action='store_true', help='print a JSON object')


def run(args: argparse.Namespace) -> int:
    """Read the bag, fuse, print the table (and write the CSV and the plot)."""
    args.node = args.node or ('observer' if args.observer else 'kalman')
    params = load_params(args.params, args.node)
    fused = fuse_bag(args.bag, params, args.order, args.state_topic or None, args.observer)
    stamps = fused.run.stamp_ns
    since_first = (stamps - stamps[:1]) / 1e9  # seconds, float: any --skip compares
    skip = int(np.searchsorted(since_first, args.skip))
    errors = fused.rmse(min(skip, max(stamps.size - 1, 0))) if stamps.size else None
    if args.json:
        print(dump_json(_summary(fused, errors)))
    else:
        _print_table(args, fused, errors, skip)
    if args.out:
        _write_csv(Path(args.out), fused)
    if args.plot:
        _plot(Path(args.plot), fused)
    if not args.json:
        for path in (args.out, args.plot):
            if path:
                print(f'wrote {path}')
    return 0


def _summary(fused: FusedBag, errors: Any) -> dict[str, Any]:
    diagnostics = dict(fused.run.diagnostics)
    totals = diagnostics.pop('')
    return {'stamps': int(fused.run.stamp_ns.size),
            'sensors': {name: {'topic': fused.streams[name].topic, **values}
                        for name, values in diagnostics.items()},
            'totals': totals,
            'inputs': None if fused.inputs is None else int(fused.inputs.stamp_ns.size),
            'rmse': None if errors is None else dict(zip(fused.state_names,
                                                         map(float, errors))),
            'problems': list(fused.problems)}


def _print_table(args: argparse.Namespace, fused: FusedBag, errors: Any, skip: int) -> None:
    diagnostics = dict(fused.run.diagnostics)
    totals = diagnostics.pop('')
    sensors = f'{len(diagnostics)} sensor{"s" if len(diagnostics) != 1 else ""}'
    print(f'bag {args.bag}, params {args.params} ({args.node}): {sensors}, '
          f'{fused.run.stamp_ns.size} stamps fused, events in {args.order} order')
    for problem in fused.problems:
        print(f'  note: {problem}')
    width = max(len(name) for name in diagnostics)
    topics = max(len(fused.streams[name].topic) for name in diagnostics)
    print(f'  {"sensor":<{width}}  {"topic":<{topics}}' +
          ''.join(f'{head:>10}' for _, head, _ in _COLUMNS))
    for name, values in diagnostics.items():
        cells = ''.join(_cell(values[key], form) for key, _, form in _COLUMNS)
        print(f'  {name:<{width}}  {fused.streams[name].topic:<{topics}}{cells}')
    if fused.inputs is None:
        print('  inputs: none (u = 0)')
    else:
        print(f'  inputs: {fused.inputs.stamp_ns.size} on {fused.inputs.topic}, '
              f'{totals["rejected_inputs"]} rejected, {totals["late_inputs"]} late')
    if errors is None:
        print(f'  no true state ({args.state_topic} is not in the bag): no RMSE')
        return
    print(f'  RMSE of the fused estimate against {fused.truth.topic if fused.truth else ""} '
          f'over {fused.run.stamp_ns.size - skip} stamps: ' +
          ', '.join(f'{name} {value:.6g}' for name, value in zip(fused.state_names, errors)))


def _cell(value: Any, form: str) -> str:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return f'{"-":>10}'
    if not np.isfinite(number):
        return f'{"-":>10}'
    return f'{int(number):>10d}' if form == 'd' else f'{number:>10{form}}'


def _write_csv(path: Path, fused: FusedBag) -> None:
    run = fused.run
    names = fused.state_names
    covariance = run.P_post.shape[1] > 0  # the observer has none
    with open(path, 'w', newline='') as out:
        writer = csv.writer(out)
        writer.writerow(['stamp_ns', 't', *names,
                         *(f'var({name})' for name in names if covariance), 'sensors'])
        for k, stamp in enumerate(run.stamp_ns):
            variances = np.diag(run.P_post[k]) if covariance else ()
            writer.writerow([int(stamp), f'{stamp / 1e9:.9f}',
                             *(repr(float(v)) for v in run.x_post[k]),
                             *(repr(float(v)) for v in variances), '+'.join(run.sensors[k])])


def _plot(path: Path, fused: FusedBag) -> None:
    from sysid.plots.fusion import plot_fused
    truth = None if fused.truth is None else (fused.truth.stamp_ns / 1e9, fused.truth.values)
    plot_fused(path, fused.state_names, {'fused': (fused.run.stamp_ns / 1e9, fused.run.x_post)},
               truth, fused.measured_states(), title='Fused estimate, true state and sensors')

