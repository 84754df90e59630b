"""
Show a model file: poles, zeros, damping, DC gain, transfer function, continuous equivalent.

Poles are the eigenvalues of A (z-plane) with the natural frequency and damping of their
continuous equivalents s = log(z)/Ts (python-control damp). The transfer function G(z) is
python-control's ss2tf; the continuous model is the inverse of the zero-order hold (d2c),
when it exists; --pade N prints the Pade approximation of the input delay recorded in the
file (nk samples). --step and --bode write PNGs; with --bag, the Bode plot overlays the
nonparametric estimates of that bag's data (Welch with coherence, smoothed ETFE).
"""
from __future__ import annotations

import argparse

import numpy as np

from sysid.cli._common import add_data_arguments, read_io
from sysid.cli.budget import check_work
from sysid.errors import ConfigError
from sysid.ident.nonparametric import etfe, welch_tf
from sysid.io.modelfile import read_model_file
from sysid.models.analysis import pade_delay, plot_step_bode, summarize

__all__ = ['MAX_SHOW_STATES', 'add_arguments', 'run']

#: Most states ``sysid show`` analyses. Its poles, zeros and continuous equivalent go
#: through the transfer function (ss2tf), whose coefficients lose a model of more states
#: in round-off (and its Bode diagram costs 400 solves of order n^3: 50 states take 7 s,
#: 400 states several minutes).
MAX_SHOW_STATES = 30
#: Floating-point operations per second assumed by the run-time estimate (one core).
FLOPS = 1e9


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add MODEL and the options of ``sysid show``."""
    parser.add_argument('model', metavar='MODEL.yaml', help='params file')
    parser.add_argument('--pade', type=int, default=2, metavar='N',
                        help='order of the Pade approximation of the delay (default: '
                             '%(default)s)')
    parser.add_argument('--step', metavar='PNG', help='write the step response')
    parser.add_argument('--bode', metavar='PNG', help='write the Bode diagram')
    parser.add_argument('--bag', metavar='BAG',
                        help='overlay the Welch and ETFE estimates of this bag on --bode')
    add_data_arguments(parser)


def _z(z: complex) -> str:
    return f'{z.real:.6g}' if abs(z.imag) < 1e-12 else f'{z.real:.6g}{z.imag:+.6g}j'


def run(args: argparse.Namespace) -> int:
    """Print the analysis; write the plots."""
    im = read_model_file(args.model)
    m = im.model
    _check_size(args.model, m.n, bool(args.step or args.bode))
    s = summarize(m)
    print(f'model {im.name}: {m.n} states, {m.m} input(s), {m.p} output(s), Ts = {m.dt:g} s; '
          f'u0 = {im.u0.tolist()}, y0 = {im.y0.tolist()}')
    if s.delay_samples:
        print(f'  delay: {s.delay_samples} samples ({s.delay_samples * (m.dt or 0):g} s), '
              f'G(z) = z^-{s.delay_samples} G_r(z); poles and zeros below are those of G_r')
    print(f'  {"pole (z)":<28}{"|z|":>9}{"wn [rad/s]":>12}{"damping":>10}')
    for z, wn, zeta in zip(s.poles, s.natural_frequency, s.damping):
        print(f'  {_z(z):<28}{abs(z):>9.5g}{wn:>12.5g}{zeta:>10.4g}')
    zeros = ', '.join(_z(z) for z in s.zeros) or 'none'
    print(f'  zeros: {zeros}')
    print(f'  DC gain: {s.dc_gain:.6g}')
    assert s.reduced is not None
    print(f'  G_r(z) = {_poly(s.reduced.num[0][0], "z")} / {_poly(s.reduced.den[0][0], "z")}')
    if s.continuous is not None:
        import control
        tf_c = control.ss2tf(s.continuous)
        print(f'  continuous (d2c, ZOH inverse): G_r(s) = {_poly(tf_c.num[0][0], "s")} / '
              f'{_poly(tf_c.den[0][0], "s")}')
    else:
        print(f'  continuous equivalent: not shown ({s.note})')
    if s.delay_samples and m.dt:
        tf = pade_delay(s.delay_samples * m.dt, args.pade)
        print(f'  Pade order {args.pade} of e^(-{s.delay_samples * m.dt:g} s): '
              f'{_poly(tf.num[0][0], "s")} / {_poly(tf.den[0][0], "s")}')
    overlays = {}
    if args.bag:
        data, _ = read_io(args.bag, args)
        welch = welch_tf(data.u, data.y, dt=data.dt, segment=512)
        raw = etfe(data.u, data.y, dt=data.dt, smoothing=8)
        coherence = welch.coherence if welch.coherence is not None else np.ones(0)
        good = coherence > 0.5
        overlays = {'Welch (coherence > 0.5)': (welch.f[good], welch.G[good]),
                    'ETFE, smoothed': (raw.f, raw.G)}
        print(f'  Welch estimate from {args.bag}: coherence above 0.5 at {int(good.sum())} '
              f'of {good.size} frequencies')
    if args.step or args.bode:
        plot_step_bode(m, args.step or '/dev/null', args.bode or '/dev/null', overlays)
        for path in (args.step, args.bode):
            if path:
                print(f'wrote {path}')
    return 0


def _check_size(path: str, states: int, plots: bool) -> None:
    """Refuse a model too large to show accurately, and estimate the work of the rest."""
    if states > MAX_SHOW_STATES:
        raise ConfigError(f'model file {path} has {states} states; sysid show handles models '
                          f'of at most {MAX_SHOW_STATES} (its transfer-function route loses '
                          'larger ones in round-off); reduce the model first (e.g. balanced '
                          'truncation)')
    solves = 10 + (400 + 10_000 if plots else 0)  # analysis; Bode frequencies, step samples
    check_work(f'show on {states} states', 8.0 * states ** 2 * 20, solves * states ** 3 / FLOPS,
               'reduce the model first')


def _poly(coef: np.ndarray, var: str) -> str:
    """Coefficients in descending powers as text, e.g. '(0.2 z - 0.01)'."""
    c = np.asarray(coef, dtype=float)
    deg = c.size - 1
    terms = []
    for i, v in enumerate(c):
        if v == 0:
            continue
        p = deg - i
        mono = '' if p == 0 else var if p == 1 else f'{var}^{p}'
        num = f'{abs(v):.5g}'
        body = num if not mono else mono if num == '1' else f'{num} {mono}'
        terms.append(('- ' if v < 0 else '+ ') + body)
    text = ' '.join(terms) or '0'
    return '(' + (text[2:] if text.startswith('+ ') else '-' + text[2:]) + ')'
