"""
``sysid fit --model ss`` with several inputs or outputs (``--input TOPIC:U1,U2`` ...).

Called by :mod:`sysid.cli.fit` once the signals are read; :mod:`sysid.ident.mimo` does the
work, this module refuses the options that only apply to one input and one output, prints
the report and writes the params file.
"""
from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from sysid.cli._common import dump_json
from sysid.errors import ConfigError
from sysid.ident.data import SignalLike
from sysid.ident.mimo import align_mimo, fit_subspace_mimo, longest_stretch, MimoData, MimoFit
from sysid.io.modelfile import write_model_file

__all__ = ['run_mimo']

#: Options of the one-input one-output path that the MIMO path does not have.
_SISO_ONLY = ('lowpass', 'downsample', 'clip_outliers', 'plot', 'criterion')


def _check_options(args: argparse.Namespace) -> None:
    for key in _SISO_ONLY:
        if getattr(args, key, None) is not None:
            raise ConfigError(f'--{key.replace("_", "-")} is for one input and one output; '
                              '--model ss with several fits without it')
    if args.detrend != 'mean':
        raise ConfigError('--detrend linear is for one input and one output; --model ss with '
                          'several removes the means')
    if args.method not in (None, 'n4sid', 'moesp', 'cva'):
        raise ConfigError(f'--model ss takes --method n4sid, moesp or cva; got {args.method!r}')


def run_mimo(args: argparse.Namespace, u_sig: SignalLike, y_sig: SignalLike,
             bag: str) -> int:
    """Align, fit, print (or --json), and write --out."""
    _check_options(args)
    data = align_mimo(u_sig, y_sig, args.dt)
    source = (f'bag {bag}, inputs {u_sig.topic}:{",".join(data.input_names)}, outputs '
              f'{y_sig.topic}:{",".join(data.output_names)}')
    if not args.json:
        _print_data(bag, u_sig.topic, y_sig.topic, data)
    fit = fit_subspace_mimo(longest_stretch(data), nk=1 if args.nk is None else args.nk,
                            order=args.order, method=args.method or 'n4sid',
                            horizon=args.horizon,
                            max_order=10 if args.max_order is None else args.max_order,
                            stable=args.stable, normalize=args.normalize,
                            validation_fraction=args.validation_fraction)
    label = f'ss {fit.subspace.method} n={fit.subspace.order} nk={fit.nk}'
    if args.json:
        print(dump_json(_json(label, fit)))
    else:
        _print_report(label, fit, data)
    if args.out:
        _write(args.out, label, source, fit, data)
        if not args.json:
            print(f'wrote {args.out} (section /** for plant and kalman nodes of any name; sysid)')
    return 0


def _print_data(bag: str, u_topic: str, y_topic: str, data: MimoData) -> None:
    print(f'data: {bag}')
    print(f'  inputs  {u_topic}:{",".join(data.input_names)}   outputs '
          f'{y_topic}:{",".join(data.output_names)}')
    print(f'  {data.t.size} samples, dt = {data.dt:g} s, {data.t[-1] - data.t[0]:g} s, '
          f'{len(data.gaps)} gap(s){" (the longest stretch is fitted)" if data.gaps else ""}')
    for problem in data.problems:
        print(f'  problem: {problem}')


def _print_report(label: str, fit: MimoFit, data: MimoData) -> None:
    sub = fit.subspace
    for step in fit.steps:
        print(f'  step: {step}')
    print(f'model: {label}, {sub.model.m} inputs, {sub.model.p} outputs, dt = {data.dt:g} s, '
          f'fitted on {fit.n_estimation} samples')
    sv = ' '.join(f'{v:.4g}' for v in sub.singular_values[:10])
    print(f'  method: {sub.method}, horizon {sub.horizon}; singular values: {sv}')
    print(f'  order {sub.order}; R = {np.array2string(sub.R, precision=5)}'.replace('\n', ''))
    for note in sub.notes:
        print(f'  note: {note}')
    poles = np.linalg.eigvals(sub.model.A)
    print('  poles: ' + ', '.join(f'{z.real:.5g}' if abs(z.imag) < 1e-12 else
                                  f'{z.real:.5g}{z.imag:+.5g}j' for z in poles))
    if fit.scores is None:
        return
    print('validation (initial state estimated):')
    for score in fit.scores:
        pred = ', '.join(f'{k}-step {v:.2f} %' for k, v in score.pred_fit_percent.items())
        print(f'  {score.name}: sim RMS {score.sim_rms:.5g}, fit {score.sim_fit_percent:.2f} %; '
              f'prediction fit {pred}')


def _json(label: str, fit: MimoFit) -> dict[str, Any]:
    sub = fit.subspace
    scores = fit.scores or []
    return {'model': label, 'structure': 'ss',
            'sim_rms': {s.name: s.sim_rms for s in scores},
            'sim_fit_percent': {s.name: s.sim_fit_percent for s in scores},
            'pred_fit_percent': {s.name: {str(k): v for k, v in s.pred_fit_percent.items()}
                                 for s in scores},
            'order': sub.order, 'singular_values': sub.singular_values[:20].tolist(),
            'poles': [[float(z.real), float(z.imag)] for z in np.linalg.eigvals(sub.model.A)],
            'u0': sub.u0.tolist(), 'y0': sub.y0.tolist(), 'steps': list(fit.steps)}


def _write(path: str, label: str, source: str, fit: MimoFit, data: MimoData) -> None:
    im = fit.identified
    header = [f'{label}: identified by sysid fit', f'Source: {source}',
              *[f'step: {s}' for s in fit.steps]]
    for score in fit.scores or []:
        header.append(f'validation {score.name}: sim RMS {score.sim_rms:.6g}, fit '
                      f'{score.sim_fit_percent:.2f} %')
    header += ['noise.Q = K R K^T and noise.R = R of the innovation form; the cross-covariance '
               'S = K R is in the sysid section (the nodes model w and v as independent).',
               'Load with: --ros-args --params-file THIS_FILE (section /**: plant and kalman '
               'nodes of any name).']
    S = np.vstack([fit.subspace.S, np.zeros((im.K.shape[0] - fit.subspace.S.shape[0],
                                             im.K.shape[1]))])
    m = im.model
    model = type(m).from_matrices(m.A, m.B, m.C, m.D, dt=m.dt,
                                  input_names=list(data.input_names),
                                  output_names=list(data.output_names))
    info = {'label': label, 'structure': 'ss', 'nk': float(fit.nk),
            'singular_values': fit.subspace.singular_values[:20]}
    write_model_file(path, model, im.Q, im.R, u0=im.u0, y0=im.y0, K=im.K, S=S, info=info,
                     header=header)
