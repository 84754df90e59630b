"""
Write an excitation signal to a CSV file or a bag, and design PRBS clocks.

Kinds: prbs (maximum-length, --bits, --period = bit time), rbs (random binary), chirp
(--chirp-method linear|logarithmic, --f0, --f1, --sweep-time), multisine (Schroeder
phases, lines --harmonics of 1/--period), step, updown, constant. --design-T T prints the
PRBS design rule for a plant with time constant T (and --design-delay) and uses it.
--out file.csv writes columns t,u; any other --out is a bag folder with JointState
messages on --topic (default plant/command, which the plant follows with
excitation.type: topic).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sysid.bag.writing import write_joint_state_bag
from sysid.cli.budget import check_work
from sysid.datafiles.convert import check_topic_name
from sysid.errors import ConfigError, SysidError
from sysid.sim.excitation import crest_factor, EXCITATION_KINDS, make_excitation, prbs_design

__all__ = ['add_arguments', 'run']

#: Bytes held per sample while the signal is built and written (indices, times, bits,
#: values, the output table and its text) and seconds per sample (the CSV or bag writer).
BYTES_PER_SAMPLE = 80
SECONDS_PER_SAMPLE = 5e-6
#: Stamps of a bag are ROS times with int32 seconds.
MAX_BAG_SECONDS = 2**31 - 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``sysid excite``."""
    # 'file' plays a CSV in the plant (excitation.type: file); here it would only copy it.
    parser.add_argument('--type', choices=[k for k in EXCITATION_KINDS if k != 'file'],
                        default='prbs',
                        help='signal kind (default: %(default)s)')
    parser.add_argument('--dt', type=float, required=True, metavar='S', help='sample period')
    parser.add_argument('--samples', type=int, required=True, metavar='N')
    parser.add_argument('--level', type=float, default=0.0)
    parser.add_argument('--amplitude', type=float, default=1.0)
    parser.add_argument('--period', type=float, metavar='S',
                        help='prbs/rbs bit time, multisine base period, updown half period')
    parser.add_argument('--bits', type=int, default=10, help='prbs register length')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--f0', type=float, default=0.01, metavar='HZ')
    parser.add_argument('--f1', type=float, default=1.0, metavar='HZ')
    parser.add_argument('--sweep-time', type=float, default=100.0, metavar='S')
    parser.add_argument('--chirp-method', choices=('linear', 'logarithmic'), default='linear')
    parser.add_argument('--harmonics', metavar='H,H,..', help='multisine lines (integers)')
    parser.add_argument('--step-time', type=float, default=0.0, metavar='S')
    parser.add_argument('--design-T', type=float, metavar='S',
                        help='design the PRBS for a plant with this time constant')
    parser.add_argument('--design-delay', type=float, default=0.0, metavar='S')
    parser.add_argument('--out', metavar='FILE.csv|BAG', help='where to write the signal')
    parser.add_argument('--topic', default='plant/command', help='bag topic (JointState)')
    parser.add_argument('--name', default='u', help='signal name')


def run(args: argparse.Namespace) -> int:
    """Build the signal, print its figures, write it."""
    check_work(f'excite --samples {args.samples}', args.samples * BYTES_PER_SAMPLE,
               args.samples * SECONDS_PER_SAMPLE, 'give fewer --samples')
    if args.out and Path(args.out).suffix != '.csv':
        check_topic_name(args.topic, '--topic')
    bits, period = args.bits, args.period
    if args.design_T is not None:
        design = prbs_design(args.design_T, args.dt, delay=args.design_delay)
        print(f'PRBS design for T = {args.design_T:g} s, tau = {args.design_delay:g} s: '
              f'{design.bits} bits, clock {design.clock_samples} samples '
              f'({design.bit_time:g} s), period {design.period_time:g} s, flat to '
              f'{design.bandwidth_hz:.4g} Hz (plant corner {design.plant_corner_hz:.4g} Hz)')
        bits, period = design.bits, design.bit_time
    harmonics: tuple[int, ...] = ()
    if args.harmonics:
        try:
            harmonics = tuple(int(h) for h in args.harmonics.split(','))
        except ValueError as err:
            raise ConfigError(f'--harmonics must be integers separated by commas; got '
                              f'{args.harmonics!r}') from err
    exc = make_excitation(args.type, dt=args.dt, level=args.level, amplitude=args.amplitude,
                          step_time=args.step_time, period=period or 1.0, f0=args.f0,
                          f1=args.f1, sweep_time=args.sweep_time, seed=args.seed,
                          prbs_bits=bits, chirp_method=args.chirp_method, harmonics=harmonics)
    u = exc.signal(args.samples)[:, 0]
    if not np.isfinite(u).all():
        raise ConfigError(f'the {args.type} signal is not finite (--level {args.level:g} '
                          f'and --amplitude {args.amplitude:g} overflow a float); give '
                          'smaller values')
    t = np.arange(args.samples) * args.dt
    if not np.isfinite(t[-1]):
        raise ConfigError(f'the sample times are not finite (--samples {args.samples} times '
                          f'--dt {args.dt:g} s overflow a float); give a smaller --dt')
    if args.out and Path(args.out).suffix != '.csv' and t[-1] >= MAX_BAG_SECONDS:
        raise ConfigError(f'the last sample time {t[-1]:g} s is beyond what a bag stamp holds '
                          f'(ROS time: {MAX_BAG_SECONDS} s); give fewer --samples or a '
                          'smaller --dt')
    print(f'{args.type}: {args.samples} samples at dt = {args.dt:g} s; mean {u.mean():.4g}, '
          f'min {u.min():.4g}, max {u.max():.4g}, crest factor {crest_factor(u):.3f}')
    if args.out:
        out = Path(args.out)
        if out.suffix == '.csv':
            try:
                np.savetxt(out, np.column_stack([t, u]), delimiter=',', header=f't,{args.name}',
                           comments='', fmt='%.10g')
            except OSError as err:
                raise SysidError(f'cannot write {out}: {err.strerror or err}') from err
        else:
            write_joint_state_bag(out, {args.topic: (t, [args.name], u[:, None])})
        print(f'wrote {out}')
    return 0
