"""
The grey-box part of ``sysid fit``: --model tank | tanks2 | entry:NAME | entry:PATH.py:FUNCTION.

Reads the aligned input/output data, starts the flows from an equation-error least-squares
fit of dh/dt = (k_pump u - k_valve sqrt(h)) / area on the measured level (unless given by
--param), fits by output error from several starts (:func:`sysid.ident.greybox.fit_greybox`;
progress on stderr), names what the data do not determine (``--strict``: refuses), prints
the estimates with 95 % intervals and the free-run validation (``--json``: the same, with
every start), and writes --out.
"""
from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from sysid.cli import _progress as progress
from sysid.cli.budget import check_work
from sysid.errors import ConfigError
from sysid.ident.data import IOData
from sysid.ident.greybox import (
    default_free,
    equation_error_start,
    fit_greybox,
    free_run,
    GreyBoxFit,
)
from sysid.models.nonlinear import ModelFactory
from sysid.models.tanks import model_factory

__all__ = ['add_greybox_arguments', 'run_greybox']

#: Most RK4 substeps per sample: a step of dt/1000 already resolves any time constant the
#: samples can show, and each substep costs the whole fit another pass over the data.
MAX_SUBSTEPS = 1000
#: Run-time estimate of a fit: model evaluations per free parameter (the optimizer's
#: Jacobians and line searches, several starts) and seconds per RK4 substep of one sample.
EVALUATIONS_PER_FREE = 600
SECONDS_PER_SUBSTEP = 1e-5

EQUATIONS = {
    'tank': 'dh/dt = (k_pump u - k_valve sqrt(h)) / area, y = h + offset',
    'tanks2': 'dh1/dt = (k_pump u - k_valve1 sqrt(h1)) / area1, dh2/dt = (k_valve1 sqrt(h1) '
              '+ overflow * spill - k_valve2 sqrt(h2)) / area2, y = gain h2 + offset (levels '
              'held in [0, height]; spill: what a full upper tank overflows)',
}


def add_greybox_arguments(parser: argparse.ArgumentParser) -> None:
    """Options used by the grey-box models only."""
    parser.add_argument('--free', metavar='NAMES',
                        help='grey-box: comma-separated parameters to fit (default tank: '
                             'k_pump,k_valve; tanks2: k_pump,k_valve1,k_valve2); add offset, '
                             'height to fit the sensor offset and the saturation level')
    parser.add_argument('--param', action='append', default=[], metavar='NAME=VALUE',
                        help='grey-box: a fixed value or the start of a free one (repeat); '
                             'areas default to 1, height to the highest level measured when '
                             'free (else no limit), offset to 0, gain to 1, overflow (tanks2: '
                             'the fraction of the upper tank\'s overflow reaching the lower '
                             'one) to 0, or 0.5 when free')
    parser.add_argument('--starts', type=int, default=8, metavar='N',
                        help='grey-box: starts screened by their free-run cost, the best 3 '
                             'refined (default: %(default)s; 1: only the equation-error start)')
    parser.add_argument('--strict', action='store_true',
                        help='grey-box: refuse when the data do not determine a free parameter '
                             '(default: name it, hold it at its start and fit the others)')


def _pairs(items: list[str]) -> dict[str, float]:
    out = {}
    for item in items:
        name, sep, value = item.partition('=')
        try:
            out[name.strip()] = float(value)
        except ValueError:
            sep = ''
        if not sep or not name.strip():
            raise ConfigError(f'--param must be NAME=NUMBER; got {item!r}')
        _check_param(name.strip(), out[name.strip()])
    return out


def _check_param(name: str, value: float) -> None:
    """Refuse a --param value no model can use: not finite, or substeps not in range."""
    if not np.isfinite(value):
        raise ConfigError(f'--param {name} must be a finite number; got {value!r}')
    if name == 'substeps' and not (value == int(value) and 1 <= value <= MAX_SUBSTEPS):
        raise ConfigError(f'--param substeps must be a whole number in [1, {MAX_SUBSTEPS}] '
                          f'(RK4 steps per sample); got {value:g}')


def _check_start(factory: ModelFactory, params: dict[str, float], data: IOData,
                 free: list[str]) -> int:
    """Estimate the fit's run time, and refuse start values whose simulation overflows."""
    model = factory(params)
    substeps = int(params.get('substeps', 10))
    check_work(f'the grey-box fit of {data.N} samples with {substeps} substeps',
               8.0 * data.N * (model.n + model.p) * (len(free) + 2),
               data.N * substeps * EVALUATIONS_PER_FREE * len(free) * SECONDS_PER_SUBSTEP,
               'give fewer --param substeps, fewer --free parameters or less data')
    x0 = np.full(model.n, float(data.y[0]) - params.get('offset', 0.0))
    with np.errstate(all='ignore'):
        y = free_run(model, data.u.reshape(data.N, -1), x0)
    if not np.isfinite(y).all():
        given = ', '.join(f'{k} = {v:g}' for k, v in params.items() if k != 'dt')
        raise ConfigError(f'the simulation from the start values ({given}) is not finite: '
                          'give --param values on the scale of the plant')
    return model.n


def _start(model: str, data: IOData, given: dict[str, float], free: list[str]) -> dict[str, float]:
    params: dict[str, float] = {'dt': data.dt}
    if model in ('tank', 'tanks2'):
        offset = given.get('offset', 0.0)
        kp, kv = equation_error_start(data.u, data.y, data.dt, offset, given.get('gain', 1.0))
        if model == 'tank':
            params.update(area=1.0, k_pump=kp, k_valve=kv)
        else:
            # Two tanks in series: the lower one sees the same steady flows.
            params.update(area1=1.0, area2=1.0, k_pump=kp, k_valve1=kv, k_valve2=kv)
        params['offset'] = offset
        if 'height' in free:
            params['height'] = (float(np.max(data.y)) - offset) / given.get('gain', 1.0)
        if model == 'tanks2' and 'overflow' in free:
            params['overflow'] = 0.5
        if 'gain' in free:
            params['gain'] = 1.0
    params.update(given)
    return params


def run_greybox(args: argparse.Namespace, data: IOData) -> tuple[GreyBoxFit, int]:
    """Fit the grey-box model of ``args.model`` to data; return the fit and its state count."""
    model = str(args.model)
    if model not in EQUATIONS and not model.startswith('entry:'):
        raise ConfigError(f'--model must be fopdt, tank, tanks2, entry:NAME or '
                          f'entry:PATH.py:FUNCTION; got {model!r}')
    factory = model_factory(model)
    free = [n.strip() for n in args.free.split(',')] if args.free else \
        list(default_free(model))
    if not free:
        raise ConfigError(f'--free is required for --model {model} (name the parameters to fit)')
    params = _start(model, data, _pairs(args.param), free)
    states = _check_start(factory, params, data, free)
    if args.starts < 1:
        raise ConfigError(f'--starts must be at least 1; got {args.starts}')
    fit = fit_greybox(factory, params, data.u, data.y, free=free,
                      validation_fraction=args.validation_fraction, family=model,
                      strict=args.strict, starts=args.starts,
                      progress=progress.say)
    return fit, states


def greybox_json(fit: GreyBoxFit) -> dict[str, Any]:
    """Return the fit as JSON-ready data: estimates, intervals, validation, every start."""
    return {'model': fit.family, 'parameters': fit.parameters, 'free': list(fit.free),
            'estimate': fit.estimate, 'std': fit.std,
            'ci95': {name: list(bounds) for name, bounds in fit.ci.items()},
            'x0': fit.x0.tolist(), 'sigma2': fit.sigma2,
            'n_estimation': fit.n_estimation, 'n_validation': fit.n_validation,
            'nrmse_estimation': fit.nrmse_estimation,
            'nrmse_validation': fit.nrmse_validation, 'rms_validation': fit.rms_validation,
            'undetermined': fit.undetermined, 'notes': list(fit.notes),
            'starts': [{'start': start.start, 'start_rms': start.start_rms, 'rms': start.rms,
                        'evaluations': start.evaluations} for start in fit.starts]}


def print_greybox(fit: GreyBoxFit) -> None:
    """Print the table of estimates and the validation."""
    print(f'grey-box fit, model {fit.family}: output error')
    if fit.family in EQUATIONS:
        print(f'  {EQUATIONS[fit.family]}')
    print(f'  estimation samples 0..{fit.n_estimation - 1} ({fit.n_estimation}), '
          f'validation {fit.n_validation}')
    print(f'  {"parameter":<12}{"estimate":>12}{"95 % interval":>28}{"std":>12}')
    for name in fit.free:
        lo, hi = fit.ci[name]
        print(f'  {name:<12}{fit.estimate[name]:>12.5g}    [{lo:>10.5g}, {hi:>10.5g}]'
              f'{fit.std[name]:>12.3g}')
    fixed = ', '.join(f'{k} = {v:g}' for k, v in fit.parameters.items()
                      if k not in fit.free and k not in ('dt', 'substeps'))
    print(f'  fixed: {fixed}')
    if fit.nrmse_validation is None:
        print(f'  free-run fit: estimation {fit.nrmse_estimation:.2f} %, no validation part')
    else:
        print(f'  free-run validation: NRMSE fit {fit.nrmse_validation:.2f} %, RMS '
              f'{fit.rms_validation:.4g} (estimation fit {fit.nrmse_estimation:.2f} %)')
    print(f'  residual variance {fit.sigma2:.4g}')
    for note in fit.notes:
        print(f'  note: {note}')
