"""
Identification reports: one self-contained HTML file a person opens in a browser.

:mod:`sysid.report.content` computes what a report holds (data summary, each model's
parameters, comparison, residual tests, step and frequency responses, params file) and
:mod:`sysid.report.html` writes it with plotly.js inlined (no network needed to open it).
"""
from sysid.report.content import ModelReport, Parameter, Report
from sysid.report.html import render_html

__all__ = ['ModelReport', 'Parameter', 'Report', 'render_html']
