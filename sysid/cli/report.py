"""
Write an identification report: one self-contained HTML file to open in a browser.

The report holds the data summary, every model's parameters (with 95 % intervals for a
fit made here), the fits of the free-run simulation and k-step predictions, the compare
plot, the residual autocorrelation and input cross-correlation with their 99 % bounds, the
step response, and the Bode plot of each model beside the record's nonparametric estimates
(smoothed ETFE and Welch where the coherence exceeds 0.5), and each model's params file to
download. Plots are interactive (plotly.js, inlined: about 4.8 MB, no network needed).

--model fopdt (the default) fits the first-order-plus-dead-time model here, as
``sysid fit`` does; --model MODEL.yaml adds a model written by ``sysid fit --out`` (any
structure; a file records no intervals). Give --model several times to compare models.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from sysid.cli import _progress as progress
from sysid.cli._common import add_data_arguments, at_model_dt, read_io
from sysid.errors import ConfigError, OutputError
from sysid.ident.data import IOData

if TYPE_CHECKING:
    from sysid.report import ModelReport

__all__ = ['add_arguments', 'run']


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add BAG_OR_FILE, --model, --out and the data options of ``sysid report``."""
    parser.add_argument('bag', metavar='BAG_OR_FILE', help='rosbag2 folder, .mcap or .db3 '
                        'file, or an .lvm, .tdms, .csv or .mat data file')
    parser.add_argument('--model', action='append', metavar='fopdt|MODEL.yaml',
                        help='fopdt: fit it here (default); MODEL.yaml: a params file written '
                        'by sysid fit --out; repeat to report several models')
    parser.add_argument('--out', required=True, metavar='HTML', help='the report to write')
    add_data_arguments(parser)
    parser.add_argument('--lags', type=int, default=25, metavar='L',
                        help='residual lags tested (default: %(default)s)')


def _progress(fraction: float, text: str) -> None:
    progress.step(fraction, text)


def _check_out(path: str) -> Path:
    out = Path(path)
    if out.suffix.lower() not in ('.html', '.htm'):
        raise ConfigError(f'--out {path}: the report is HTML; name it with .html')
    if out.is_dir():
        raise ConfigError(f'--out {path} is a folder; give a file name ending in .html')
    return out


def run(args: argparse.Namespace) -> int:
    """Read the data, fit or read every model, write the report."""
    from sysid.report import render_html, Report
    from sysid.report.content import nonparametric
    out = _check_out(args.out)
    if args.lags < 1:
        raise ConfigError(f'--lags must be a whole number >= 1; got {args.lags}')
    _progress(0.0, 'reading the data')
    data, source = read_io(args.bag, args)
    specs = args.model or ['fopdt']
    models = []
    for i, spec in enumerate(specs):
        _progress(0.1 + 0.8 * i / len(specs), f'model {spec}')
        models.append(_model(spec, data, source, args.lags))
    _progress(0.9, 'writing the report')
    text = render_html(Report(source, data, nonparametric(data), tuple(models)))
    try:
        out.write_text(text, encoding='utf-8')
    except OSError as err:
        raise OutputError(f'cannot write --out {out}: {err.strerror or err}') from err
    print(f'wrote {out} ({len(models)} model(s), {len(text) / 1e6:.1f} MB)')
    return 0


def _model(spec: str, data: IOData, source: str, lags: int) -> ModelReport:
    from sysid.report.content import fopdt_model, matrix_parameters, model_report
    if spec == 'fopdt':
        from sysid.ident.fopdt.fit import fit_fopdt
        fit = fit_fopdt(data, progress=lambda f, t: _progress(0.1 + 0.5 * f, t))
        model, text, parameters = fopdt_model(fit, source)
        notes = (f'fitted on the first {fit.n_estimation} samples; validation fit '
                 f'{fit.nrmse_validation:.2f} % on the rest',)
        return model_report(model, data, parameters, text, 'fopdt.yaml', lags, notes)
    from sysid.io.modelfile import read_model_file
    from sysid.userfiles import read_text
    model = read_model_file(spec)
    used, note = at_model_dt(data, model.model.dt, spec)
    text = read_text(spec, 'model file', error=ConfigError)
    return model_report(model, used, matrix_parameters(model), text, Path(spec).name, lags,
                        (note,) if note else ())
