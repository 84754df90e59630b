"""
``sysid fit --model arx|armax|oe|bj|ss``: the linear models of the identification toolbox.

Called by :mod:`sysid.cli.fit` once the data are read; formats what the toolbox returns.
"""
from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any

import numpy as np

from sysid.cli._common import dump_json
from sysid.design.kalman_gains import predictor_gain
from sysid.errors import ConfigError
from sysid.ident.data import IOData
from sysid.ident.fopdt.fit import FopdtFit
from sysid.ident.mimo import with_delay
from sysid.ident.order_selection import (
    arx_delay,
    OrderSelection,
    select_order,
    select_subspace_order,
    SubspaceSelection,
)
from sysid.ident.polynomial.fit import fit_polynomial
from sysid.ident.polynomial.model import PolynomialModel
from sysid.ident.preprocess import (
    clip_outliers,
    detrend,
    downsample,
    lowpass,
    normalize,
    prepare,
    Prepared,
    remove_delay,
    split,
)
from sysid.ident.subspace.fit import fit_subspace
from sysid.ident.subspace.model import SubspaceModel
from sysid.ident.validation.compare import compare_model, Comparison
from sysid.io.modelfile import IdentifiedModel, write_model_file

__all__ = ['add_linear_arguments', 'check_no_linear_options', 'fopdt_json', 'run_linear']

ORDER_KEYS = ('na', 'nb', 'nc', 'nd', 'nf', 'nk')
NEEDED = {'arx': ('na', 'nb'), 'armax': ('na', 'nb', 'nc'), 'oe': ('nb', 'nf'),
          'bj': ('nb', 'nc', 'nd', 'nf')}


def add_linear_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of the linear model structures."""
    group = parser.add_argument_group('linear models (--model arx|armax|oe|bj|ss)')
    for key in ORDER_KEYS:
        group.add_argument(f'--{key}', type=int, metavar='N',
                           help=f'polynomial order {key}' + (' (delay in samples, default '
                                                             '1 when orders are given)'
                                                             if key == 'nk' else ''))
    group.add_argument('--order', type=int, metavar='N',
                       help='ss: model order (default: chosen like the polynomial orders, '
                            'by --criterion over orders 1..--max-order, with the table)')
    group.add_argument('--horizon', type=int, metavar='I',
                       help='ss: block rows of past and future (default max(2 max-order, 10))')
    group.add_argument('--max-order', type=int, metavar='N',
                       help='largest order tried by the automatic choice (default: 4; ss: '
                            '10)')
    group.add_argument('--max-nk', type=int, default=5, metavar='N',
                       help='delays 0..N tried by the automatic choice unless --nk is given '
                            '(default: %(default)s)')
    group.add_argument('--criterion', choices=('aic', 'fpe', 'fit'),
                       help='order selection: aic, fpe (estimation data) or fit (validation '
                            'simulation; default when there is a validation part)')
    group.add_argument('--stable', action='store_true', help='stable models only')
    group.add_argument('--detrend', choices=('mean', 'linear'), default='mean',
                       help='operating point removed before the fit and kept in the model '
                            '(default: %(default)s)')
    group.add_argument('--normalize', action='store_true',
                       help='divide u and y by their standard deviations after --detrend '
                            'for the fit; the model is scaled back to physical units')
    group.add_argument('--lowpass', type=float, metavar='HZ',
                       help='zero-phase Butterworth low-pass of u and y first')
    group.add_argument('--downsample', type=int, metavar='N',
                       help='keep every N-th sample (anti-alias filtered)')
    group.add_argument('--clip-outliers', type=float, metavar='SIGMA',
                       help='replace output samples beyond SIGMA robust std of a running '
                            'median')
    group.add_argument('--json', action='store_true',
                       help='print one JSON object instead of the text report')


def check_no_linear_options(args: argparse.Namespace) -> None:
    """Refuse options of the linear structures given with --model fopdt (not ignore them)."""
    for key in (*ORDER_KEYS, 'order', 'horizon', 'max_order', 'criterion', 'lowpass',
                'downsample', 'clip_outliers'):
        if getattr(args, key, None) is not None:
            raise ConfigError(f'--{key.replace("_", "-")} is an option of --model '
                              'arx|armax|oe|bj|ss, not of --model fopdt')
    if getattr(args, 'normalize', False):
        raise ConfigError('--normalize is an option of --model arx|armax|oe|bj|ss; the fopdt '
                          'fit does not need it (its output-error fit is scale-invariant)')
    if args.stable:
        raise ConfigError('--stable is an option of --model arx|armax|oe|bj|ss; the fopdt '
                          'model is stable by construction (T > 0)')


def fopdt_json(fit: FopdtFit) -> dict[str, Any]:
    """
    Return the ``--json`` object of a FOPDT fit, scored on its validation part.

    sim_rms, sim_fit_percent and pred_fit_percent are those of ``sysid compare`` on the
    held-out samples (initial state estimated there; predictor from the fit's Q and R), so
    that every model family reports the same figures.

    """
    model = fit.model()
    out: dict[str, Any] = {'model': f'fopdt T={fit.T:.5g} K={fit.K:.5g} tau={fit.tau:.5g}',
                           'structure': 'fopdt', 'sim_rms': None, 'sim_fit_percent': None,
                           'pred_fit_percent': {}}
    if fit.n_validation >= 20:
        q = np.array([[fit.Q]])  # on the plant state, through G (n, 1)
        K, _ = predictor_gain(model, q, [[fit.R]])
        im = IdentifiedModel(model=model, Q=q, R=np.array([[fit.R]]), u0=np.array([fit.u0]),
                             y0=np.array([fit.y0]), K=np.asarray(K, dtype=float), info={},
                             path='fopdt')
        part = slice(fit.n_estimation, fit.data.N)
        comparison = compare_model(im, fit.data.u[part], fit.data.y[part])
        out.update(comparison.as_json())
        out['model'] = f'fopdt T={fit.T:.5g} K={fit.K:.5g} tau={fit.tau:.5g}'
    out.update({'T': fit.T, 'K': fit.K, 'tau': fit.tau, 'dc_gain': fit.dc_gain,
                'ci95': {k: list(v) for k, v in fit.ci.items()}, 'std': dict(fit.std),
                'Q': fit.Q, 'R': fit.R, 'nrmse_validation': fit.nrmse_validation,
                'method': fit.method, 'u0': fit.u0, 'y0': fit.y0})
    return out


def _prepare(data: IOData, args: argparse.Namespace) -> tuple[Prepared, Prepared | None]:
    rec = prepare(data)
    if args.clip_outliers is not None:
        rec = clip_outliers(rec, args.clip_outliers)
    if args.lowpass is not None:
        _check_cutoff(args.lowpass, data)
        rec = lowpass(rec, args.lowpass)
    if args.downsample is not None:
        rec = downsample(rec, args.downsample)
    rec = detrend(rec, args.detrend)
    if args.normalize:
        rec = normalize(rec)
    fraction = args.validation_fraction
    if not 0.0 <= fraction < 1.0:
        raise ConfigError(f'--validation-fraction must be in [0, 1); got {fraction!r}')
    if fraction == 0.0:
        return rec, None
    est, val = split(rec, fraction)
    return est, val


def _check_cutoff(cutoff: float, data: IOData) -> None:
    """Refuse a low-pass below the record's lowest frequency: it would leave a constant."""
    lowest = 1.0 / (data.N * data.dt)
    if cutoff < lowest:
        raise ConfigError(f'--lowpass {cutoff:g} Hz is below 1/(record length) = {lowest:.4g} '
                          'Hz: the filtered record would be constant; give a higher cut-off')


def _from_polynomial(model: PolynomialModel, label: str) -> IdentifiedModel:
    ss, K, Q, R = model.to_state_space()
    return IdentifiedModel(model=ss, Q=Q, R=R, u0=np.array([model.u0]),
                           y0=np.array([model.y0]), K=K, info={'label': label}, path=label)


def run_linear(args: argparse.Namespace, data: IOData, source: str) -> int:
    """Fit the linear structure of args.model; print, and write --out if asked."""
    est, val = _prepare(data, args)
    d = est.data
    steps_extra: tuple[str, ...] = ()
    selection: OrderSelection | SubspaceSelection | None = None
    poly: PolynomialModel | None = None
    sub: SubspaceModel | None = None
    if args.model == 'ss':
        method = args.method or 'n4sid'
        if method not in ('n4sid', 'moesp', 'cva'):
            raise ConfigError(f'--model ss takes --method n4sid, moesp or cva; got {method!r}')
        max_order = 10 if args.max_order is None else args.max_order
        nk = args.nk if args.nk is not None else arx_delay(d.u, d.y, args.max_nk)
        # A delay of nk >= 1 samples: take nk - 1 out and fit with D = 0, so that the plant
        # part supplies the last sample (a biproper part behind a delay line would leave
        # the model numerically unobservable, and the kalman node would refuse it).
        removed = max(nk - 1, 0)
        shifted = remove_delay(est, removed)
        d = shifted.data
        if args.order is None:
            sub_selection = _select_subspace(args, est, val, removed, method, max_order, nk)
            sub, selection = sub_selection.model, sub_selection
        else:
            sub = fit_subspace(d.u, d.y, dt=d.dt, order=args.order, method=method,
                               horizon=args.horizon, max_order=max_order, stable=args.stable,
                               feedthrough=nk == 0, u0=[est.u0], y0=[est.y0])
        label = f'ss {method} n={sub.order} nk={nk}'
        if args.normalize:
            sub = sub.rescaled([est.u_scale], [est.y_scale])
        identified = with_delay(sub, removed, label)
        steps_extra = shifted.steps[len(est.steps):]
    else:
        if args.method is not None:
            raise ConfigError(f'--method is for fopdt and ss; --model {args.model} is fitted '
                              'by least squares (arx) or prediction error')
        given = {k: getattr(args, k) for k in ORDER_KEYS if getattr(args, k) is not None}
        if any(k in given for k in NEEDED[args.model]):
            missing = [k for k in NEEDED[args.model] if k not in given]
            if missing:
                raise ConfigError(f'--model {args.model} needs --{" --".join(missing)} too '
                                  '(or no orders at all for the automatic choice)')
            poly = fit_polynomial(args.model, d.u, d.y, dt=d.dt, stable=args.stable,
                                  u0=est.u0, y0=est.y0, nk=given.get('nk', 1),
                                  **{k: v for k, v in given.items() if k != 'nk'})
        else:
            whole = est if val is None else _joined(est, val)
            fraction = 0.0 if val is None else val.data.N / whole.data.N
            criterion = args.criterion or ('aic' if val is None else 'fit')
            selection = select_order(args.model, whole.data.u, whole.data.y, dt=d.dt,
                                     max_order=args.max_order or 4,
                                     delays=[given['nk']] if 'nk' in given
                                     else range(args.max_nk + 1), criterion=criterion,
                                     validation_fraction=fraction, stable=args.stable,
                                     u0=est.u0, y0=est.y0)
            poly = selection.model
        if args.normalize:
            poly = poly.rescaled(est.u_scale, est.y_scale)
        orders = ' '.join(f'{k}={v}' for k, v in poly.orders.items() if v or k in ('nk', 'nb'))
        label = f'{args.model} {orders}'
        identified = _from_polynomial(poly, label)
    comparison = None
    if val is not None:
        comparison = compare_model(identified, val.raw_u, val.raw_y)
    steps = (est.steps if val is None else est.steps + val.steps[-1:]) + steps_extra
    if args.json:
        print(dump_json(_json(args.model, label, poly, sub, comparison, selection)))
    else:
        _print_report(label, d, est, poly, sub, selection, comparison, steps)
    if args.out:
        header = [f'{label}: identified by sysid fit', f'Source: {source}',
                  *[f'step: {s}' for s in steps]]
        if comparison is not None:
            header.append(f'validation: sim RMS {comparison.sim_rms:.6g}, fit '
                          f'{comparison.sim_fit_percent:.2f} %')
        header += ['noise.Q = K lambda K^T and noise.R = lambda of the innovation form; the '
                   'cross-covariance S = K lambda is in the sysid section (the nodes model '
                   'w and v as independent).',
                   'Load with: --ros-args --params-file THIS_FILE (section /**: plant and kalman '
                   'nodes of any name).']
        info: dict[str, Any] = {'label': label, 'structure': args.model}
        K = identified.K
        if poly is not None:
            info.update({k: float(v) for k, v in poly.orders.items()})
            info['noise_variance'] = poly.noise_variance
            S = K * poly.noise_variance
        else:
            assert sub is not None
            info['singular_values'] = sub.singular_values[:20]
            S = np.vstack([sub.S, np.zeros((K.shape[0] - sub.S.shape[0], sub.S.shape[1]))])
        model = identified.model
        model = type(model).from_matrices(model.A, model.B, model.C, model.D, dt=model.dt,
                                          input_names=[data.input_name],
                                          output_names=[data.output_name])
        path = write_model_file(args.out, model, identified.Q, identified.R, u0=identified.u0,
                                y0=identified.y0, K=K, S=S, info=info, header=header)
        if not args.json:
            print(f'wrote {path} (section /** for plant and kalman nodes of any name; sysid)')
    if args.plot:
        _plot(args.plot, identified, val, est, sub)
        if not args.json:
            print(f'wrote {args.plot}')
    return 0


def _select_subspace(args: argparse.Namespace, est: Prepared, val: Prepared | None,
                     removed: int, method: str, max_order: int, nk: int) -> SubspaceSelection:
    """Subspace orders 1..max_order tabulated; by validation fit, or AIC without one."""
    whole = remove_delay(est if val is None else _joined(est, val), removed)
    fraction = 0.0 if val is None else val.data.N / (est.data.N + val.data.N)
    return select_subspace_order(whole.data.u, whole.data.y, dt=whole.data.dt,
                                 max_order=max_order, method=method, horizon=args.horizon,
                                 criterion=args.criterion or ('aic' if val is None else 'fit'),
                                 validation_fraction=fraction, stable=args.stable,
                                 feedthrough=nk == 0, u0=[est.u0], y0=[est.y0])


def _joined(est: Prepared, val: Prepared) -> Prepared:
    """Join the detrended estimation and validation parts again, end to end."""
    a, b = est.data, val.data
    data = IOData(np.concatenate([a.t, b.t]), np.concatenate([a.u, b.u]),
                  np.concatenate([a.y, b.y]), a.dt, (), a.problems, a.input_name,
                  a.output_name)
    return replace(est, data=data)


def _json(structure: str, label: str, poly: PolynomialModel | None, sub: SubspaceModel | None,
          comparison: Comparison | None,
          selection: OrderSelection | SubspaceSelection | None) -> dict[str, Any]:
    out: dict[str, Any] = {'model': label, 'structure': structure}
    if comparison is not None:
        out.update(comparison.as_json())
        out['model'] = label
    else:
        out.update({'sim_rms': None, 'sim_fit_percent': None, 'pred_fit_percent': {}})
    if poly is not None:
        out['orders'] = poly.orders
        out['parameters'] = dict(zip(poly.parameter_names, poly.parameters.tolist()))
        out['std'] = dict(zip(poly.parameter_names, poly.std.tolist()))
        out['noise_variance'] = poly.noise_variance
        out['u0'], out['y0'] = poly.u0, poly.y0
    if sub is not None:
        out['order'] = sub.order
        out['singular_values'] = sub.singular_values[:20].tolist()
        out['poles'] = [[float(z.real), float(z.imag)]
                        for z in np.linalg.eigvals(sub.model.A)]
        out['u0'], out['y0'] = sub.u0.tolist(), sub.y0.tolist()
    if selection is not None:
        out['criterion'] = selection.criterion
        if isinstance(selection, SubspaceSelection):
            out['order_by_singular_values'] = selection.by_singular_values
        out['candidates'] = [
            {'orders': c.orders, 'parameters': c.parameters, 'loss': c.loss, 'aic': c.aic,
             'fpe': c.fpe, 'fit_percent': c.fit_percent, 'stable': c.stable}
            for c in selection.candidates]
    return out


def _print_report(label: str, d: IOData, est: Prepared, poly: PolynomialModel | None,
                  sub: SubspaceModel | None,
                  selection: OrderSelection | SubspaceSelection | None,
                  comparison: Comparison | None, steps: tuple[str, ...]) -> None:
    for step in steps:
        print(f'  step: {step}')
    if selection is not None:
        scaled = ', loss, AIC and FPE of the normalized data' if est.y_scale != 1.0 else ''
        sv_pick = f'; the singular values alone give n={selection.by_singular_values}' \
            if isinstance(selection, SubspaceSelection) else ''
        print(f'order selection ({selection.criterion}{scaled}; * = chosen{sv_pick}):')
        print(f'  {"orders":<28}{"d":>3}{"loss":>12}{"AIC":>11}{"FPE":>12}{"val fit %":>11}'
              f'  stable')
        for i, c in enumerate(selection.candidates):
            orders = ' '.join(f'{k}={v}' for k, v in c.orders.items() if v or k == 'nk')
            mark = '*' if i == selection.chosen else ' '
            print(f'{mark} {orders:<28}{c.parameters:>3}{c.loss:>12.5g}{c.aic:>11.1f}'
                  f'{c.fpe:>12.5g}{c.fit_percent:>11.2f}  {"yes" if c.stable else "no"}')
    print(f'model: {label}, dt = {d.dt:g} s, fitted on {d.N} samples; operating point '
          f'u0 = {est.u0:.6g}, y0 = {est.y0:.6g}')
    if poly is not None:
        print(f'  method: {poly.method}')
        print(f'  {"parameter":<10}{"estimate":>14}{"std":>12}{"95 % interval":>30}')
        for name, value, std, (lo, hi) in zip(poly.parameter_names, poly.parameters,
                                               poly.std, poly.intervals()):
            print(f'  {name:<10}{value:>14.6g}{std:>12.3g}    [{lo:>11.6g}, {hi:>11.6g}]')
        print(f'  noise variance lambda = {poly.noise_variance:.5g}')
        poles = np.asarray(poly.poles(), dtype=complex)
    else:
        assert sub is not None
        sv = ' '.join(f'{v:.4g}' for v in sub.singular_values[:10])
        print(f'  method: {sub.method}, horizon {sub.horizon}; singular values: {sv}')
        print(f'  order {sub.order}; K = {np.array2string(sub.K.ravel(), precision=5)}, '
              f'R = {sub.R[0, 0]:.5g}')
        for note in sub.notes:
            print(f'  note: {note}')
        poles = np.asarray(np.linalg.eigvals(sub.model.A), dtype=complex)
    print('  poles: ' + ', '.join(_complex(z) for z in poles))
    if comparison is not None:
        pred = ', '.join(f'{k}-step {v:.2f} %' for k, v in comparison.pred_fit_percent.items())
        print(f'validation ({comparison.y_sim.shape[0]} samples, initial state estimated): '
              f'sim RMS {comparison.sim_rms:.5g}, fit {comparison.sim_fit_percent:.2f} %; '
              f'prediction fit {pred}')


def _complex(z: complex) -> str:
    if abs(z.imag) < 1e-12:
        return f'{z.real:.5g}'
    return f'{z.real:.5g}{z.imag:+.5g}j'


def _plot(path: str, im: IdentifiedModel, val: Prepared | None, est: Prepared,
          sub: SubspaceModel | None) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = 2 if sub is not None else 1
    fig = Figure(figsize=(8, 3.2 * rows))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(rows, 1, 1)
    part = val if val is not None else est
    u, y = part.raw_u, part.raw_y
    cmp = compare_model(im, u, y)
    ax.plot(part.data.t, y, label='measured')
    ax.plot(part.data.t, cmp.y_sim[:, 0], label=f'simulated (fit {cmp.sim_fit_percent:.1f} %)')
    ax.set_xlabel('t [s]')
    ax.set_title(('validation' if val is not None else 'estimation') + ' data')
    ax.legend()
    ax.grid(True)
    if sub is not None:
        ax2 = fig.add_subplot(rows, 1, 2)
        sv = sub.singular_values
        ax2.semilogy(np.arange(1, sv.size + 1), sv, 'o-')
        ax2.axvline(sub.order, color='r', ls='--', label=f'order {sub.order}')
        ax2.set_xlabel('index')
        ax2.set_ylabel('singular value')
        ax2.legend()
        ax2.grid(True)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
