"""
The report as one self-contained HTML file: plotly.js inline, no network needed to open it.

Figures are plotly (zoom, hover) with ``div`` ids ``fig-<what>[-<model>]``; tables are plain
HTML with ids ``table-<what>[-<model>]``; each model's params file is a download link with a
``data:`` URI. Every text from a file or a topic name is HTML-escaped.
"""
from __future__ import annotations

import base64
import html
from typing import Any, Sequence

import numpy as np

from sysid.ident.nonparametric import FrequencyResponse
from sysid.report.content import ModelReport, Parameter, Report

__all__ = ['FIGURES', 'MODEL_FIGURES', 'render_html']

#: The figures of the report (ids), and of each model (ids end in -<model index>).
FIGURES = ('fig-compare', 'fig-bode')
MODEL_FIGURES = ('fig-autocorrelation', 'fig-cross-correlation', 'fig-step')
_COLORS = ('#1f77b4', '#2ca02c', '#ff7f0e', '#d62728', '#9467bd', '#8c564b', '#e377c2')
_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
.figure { height: 420px; margin-bottom: 1.5em; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; }
"""


def _figure(div_id: str, traces: list[Any], layout: dict[str, Any]) -> str:
    import plotly.graph_objects as go
    import plotly.io as pio
    fig = go.Figure(traces, layout={'margin': {'t': 40}, **layout})
    text: str = pio.to_html(fig, include_plotlyjs=False, full_html=False, div_id=div_id,
                            default_height='420px', config={'displaylogo': False})
    return text


def _table(table_id: str, header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    head = ''.join(f'<th>{html.escape(h)}</th>' for h in header)
    body = ''.join('<tr>' + ''.join(f'<td>{html.escape(c)}</td>' for c in row) + '</tr>'
                   for row in rows)
    return f'<table id="{table_id}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _summary(report: Report) -> str:
    d = report.data
    rows = [('source', report.source), ('samples', str(d.N)), ('sample period', f'{d.dt:g} s'),
            ('duration', f'{d.N * d.dt:g} s'), ('input', d.input_name),
            ('output', d.output_name),
            ('input range', f'{np.min(d.u):.4g} .. {np.max(d.u):.4g}'),
            ('output range', f'{np.min(d.y):.4g} .. {np.max(d.y):.4g}')]
    return _table('table-summary', ('', ''), rows)


def _parameters(index: int, parameters: Sequence[Parameter]) -> str:
    rows = [(p.name, f'{p.value:.6g}',
             'not given' if p.interval is None else
             f'{p.interval[0]:.6g} .. {p.interval[1]:.6g}', p.unit) for p in parameters]
    return _table(f'table-parameters-{index}', ('parameter', 'value', '95 % interval', 'unit'),
                  rows)


def _fits(report: Report) -> str:
    horizons = sorted(report.models[0].comparison.pred_fit_percent) if report.models else []
    rows = [(m.name, f'{m.comparison.sim_rms:.5g}', f'{m.comparison.sim_fit_percent:.2f}',
             *(f'{m.comparison.pred_fit_percent[k]:.2f}' for k in horizons))
            for m in report.models]
    return _table('table-fits', ('model', 'sim RMS', 'sim fit %',
                                 *(f'{k}-step fit %' for k in horizons)), rows)


def _compare_figure(report: Report) -> str:
    t = report.data.t
    traces = [{'type': 'scatter', 'x': t.tolist(), 'y': report.data.y.tolist(),
               'name': 'measured', 'line': {'color': 'black', 'width': 1}}]
    traces += [{'type': 'scatter', 'x': t.tolist(),
                'y': np.asarray(m.comparison.y_sim).reshape(len(t), -1)[:, 0].tolist(),
                'name': f'{m.name} (fit {m.comparison.sim_fit_percent:.1f} %)'}
               for m in report.models]
    return _figure('fig-compare', traces, {'title': 'measured and simulated output',
                                           'xaxis': {'title': 't [s]'}})


def _bars(div_id: str, title: str, lags: Any, values: Any, bound: float) -> str:
    lags = np.asarray(lags).tolist()
    traces = [{'type': 'bar', 'x': lags, 'y': np.asarray(values).tolist(), 'name': title},
              {'type': 'scatter', 'x': [lags[0], lags[-1]], 'y': [bound, bound],
               'name': '99 % bound', 'line': {'color': 'red', 'dash': 'dash'}},
              {'type': 'scatter', 'x': [lags[0], lags[-1]], 'y': [-bound, -bound],
               'name': '-99 % bound', 'line': {'color': 'red', 'dash': 'dash'},
               'showlegend': False}]
    return _figure(div_id, traces, {'title': title, 'xaxis': {'title': 'lag [samples]'}})


def _bode_figure(report: Report) -> str:
    def traces(fr: FrequencyResponse, name: str, mode: str) -> list[dict[str, Any]]:
        color = _COLORS[len(seen) % len(_COLORS)]  # magnitude and phase of one in one color
        seen.append(name)
        style = {'mode': mode, 'name': name, 'legendgroup': name,
                 'marker': {'color': color, 'size': 4}, 'line': {'color': color}}
        f = fr.f.tolist()
        return [{'type': 'scatter', 'x': f, 'y': fr.magnitude_db.tolist(), **style},
                {'type': 'scatter', 'x': f, 'y': fr.phase_deg.tolist(), 'xaxis': 'x2',
                 'yaxis': 'y2', 'showlegend': False, **style}]
    seen: list[str] = []
    data = [t for fr in report.estimates for t in traces(fr, fr.method, 'markers')]
    data += [t for m in report.models for t in traces(m.bode, m.name, 'lines')]
    layout = {'title': 'Bode plot: models and the nonparametric estimates of the record',
              'xaxis': {'type': 'log', 'anchor': 'y', 'domain': [0, 1]},
              'yaxis': {'title': '|G| [dB]', 'domain': [0.55, 1]},
              'xaxis2': {'type': 'log', 'title': 'f [Hz]', 'anchor': 'y2', 'matches': 'x'},
              'yaxis2': {'title': 'phase [deg]', 'domain': [0, 0.45]}}
    return _figure('fig-bode', data, layout)


def _model_section(index: int, m: ModelReport) -> str:
    white = m.residuals.whiteness
    lags = white.lags
    download = base64.b64encode(m.params_text.encode('utf-8')).decode('ascii')
    notes = ''.join(f'<p>{html.escape(n)}</p>' for n in m.notes)
    return '\n'.join((
        f'<h2 id="model-{index}">model {html.escape(m.name)}</h2>', notes,
        _parameters(index, m.parameters),
        f'<p>residuals: {white.outside} of {lags} autocorrelations outside ±{white.bound:.4f} '
        f'(99 %), Ljung-Box p = {white.p_value:.3g}: '
        f'{"white" if white.white else "not white"}; {m.residuals.cross_outside} input '
        f'cross-correlations outside ±{m.residuals.cross_bound:.4f}</p>',
        _bars(f'fig-autocorrelation-{index}', 'residual autocorrelation',
              np.arange(1, lags + 1), white.autocorr, white.bound),
        _bars(f'fig-cross-correlation-{index}', 'cross-correlation of residuals and input',
              np.arange(m.residuals.cross_correlation.size), m.residuals.cross_correlation,
              m.residuals.cross_bound),
        _figure(f'fig-step-{index}', [{'type': 'scatter', 'x': m.step_t.tolist(),
                                       'y': m.step_y.tolist(), 'name': 'step response',
                                       'line': {'shape': 'hv'}}],
                {'title': 'step response (unit step of the input)',
                 'xaxis': {'title': 't [s]'}}),
        f'<p><a id="download-{index}" download="{html.escape(m.params_name)}" '
        f'href="data:application/x-yaml;base64,{download}">download the params file '
        f'{html.escape(m.params_name)}</a> (what the plant and kalman nodes load with '
        '--params-file)</p>',
        f'<pre id="params-{index}">{html.escape(m.params_text)}</pre>'))


def render_html(report: Report) -> str:
    """Return the report as one HTML document with plotly.js inlined."""
    from plotly.offline import get_plotlyjs
    body = '\n'.join((
        '<h1>identification report</h1>', '<h2>data</h2>', _summary(report),
        '<h2>fits</h2>', _fits(report), _compare_figure(report), _bode_figure(report),
        *(_model_section(i, m) for i, m in enumerate(report.models))))
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<title>identification report: {html.escape(report.source)}</title>'
            f'<style>{_STYLE}</style><script>{get_plotlyjs()}</script></head>'
            f'<body>\n{body}\n</body></html>\n')
