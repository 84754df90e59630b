"""
What an identification report holds, computed (no HTML here: :mod:`sysid.report.html`).

For a record (u, y) and each model: the parameters (with 95 % intervals when the fit gives
them), the free-run comparison and k-step predictions
(:func:`sysid.ident.validation.compare.compare_model`), the residual whiteness and input
cross-correlation with their 99 % bounds
(:func:`sysid.ident.validation.compare.residual_analysis`), the step response and the
frequency response of the model, and the params file the nodes load. The record's
nonparametric frequency responses (smoothed ETFE and Welch,
:mod:`sysid.ident.nonparametric`) go beside the models'.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import tempfile

import control
import numpy as np
from numpy.typing import NDArray

from sysid.ident.data import IOData
from sysid.ident.fopdt.fit import FopdtFit
from sysid.ident.nonparametric import etfe, FrequencyResponse, welch_tf
from sysid.ident.validation.compare import (
    compare_model,
    Comparison,
    residual_analysis,
    ResidualAnalysis,
)
from sysid.io.modelfile import IdentifiedModel, read_model_file

__all__ = ['ModelReport', 'Parameter', 'Report', 'fopdt_model', 'matrix_parameters',
           'model_report', 'nonparametric']

Array = NDArray[np.float64]
#: Longest step response drawn [samples], and the Bode plot's frequencies.
STEP_SAMPLES_MAX = 5000
BODE_POINTS = 300
#: Welch frequencies kept: those where the coherence says the input explains the output.
COHERENCE_MIN = 0.5


@dataclass(frozen=True)
class Parameter:
    """One parameter: name, value, 95 % interval (None when the fit gives none), unit."""

    name: str
    value: float
    interval: tuple[float, float] | None
    unit: str = ''


@dataclass(frozen=True)
class ModelReport:
    """One model's part of the report."""

    name: str
    parameters: tuple[Parameter, ...]
    comparison: Comparison
    residuals: ResidualAnalysis
    step_t: Array
    step_y: Array
    bode: FrequencyResponse
    params_text: str
    params_name: str
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class Report:
    """The whole report: the record, its nonparametric estimates and every model."""

    source: str
    data: IOData
    estimates: tuple[FrequencyResponse, ...]
    models: tuple[ModelReport, ...]


def fopdt_model(fit: FopdtFit, source: str) -> tuple[IdentifiedModel, str, tuple[Parameter,
                                                                                   ...]]:
    """Return the identified model, params file text and parameters of a FOPDT fit."""
    from sysid.io.paramfile import write_fopdt_params
    with tempfile.TemporaryDirectory() as folder:
        path = write_fopdt_params(Path(folder) / 'fopdt.yaml', fit, source=source)
        text = path.read_text(encoding='utf-8')
        model = read_model_file(path)
    units = {'T': 's', 'K': '1/s (per input unit)', 'tau': 's', 'dc_gain': '(K*T)'}
    values = {'T': fit.T, 'K': fit.K, 'tau': fit.tau, 'dc_gain': fit.dc_gain}
    parameters = tuple(Parameter(name, float(values[name]), _interval(fit.ci.get(name)),
                                 units[name]) for name in ('T', 'K', 'tau', 'dc_gain'))
    return model, text, parameters


def _interval(ci: tuple[float, float] | None) -> tuple[float, float] | None:
    return None if ci is None else (float(ci[0]), float(ci[1]))


def matrix_parameters(model: IdentifiedModel) -> tuple[Parameter, ...]:
    """Return the entries of A, B, C, D of a model file (a file records no intervals)."""
    m = model.model
    return tuple(Parameter(f'{name}[{i},{j}]', float(value), None)
                 for name, matrix in (('A', m.A), ('B', m.B), ('C', m.C), ('D', m.D))
                 for (i, j), value in np.ndenumerate(np.asarray(matrix)))


def model_report(model: IdentifiedModel, data: IOData, parameters: tuple[Parameter, ...],
                 params_text: str, params_name: str, lags: int = 25,
                 notes: tuple[str, ...] = ()) -> ModelReport:
    """Compare, test the residuals of, and compute the responses of one model on ``data``."""
    comparison = compare_model(model, data.u, data.y)
    residuals = residual_analysis(model, data.u, data.y, lags)
    step_t, step_y = _step(model, data)
    return ModelReport(model.name, parameters, comparison, residuals, step_t, step_y,
                       _bode(model), params_text, params_name, notes)


def _siso(model: IdentifiedModel) -> control.StateSpace:
    sys = model.model.to_control()
    return sys[0, 0] if (model.model.m > 1 or model.model.p > 1) else sys


def _step(model: IdentifiedModel, data: IOData) -> tuple[Array, Array]:
    dt = model.model.dt or data.dt
    steps = int(min(max(data.N, 50), STEP_SAMPLES_MAX))
    resp = control.step_response(_siso(model), T=np.arange(steps) * dt)
    return (np.asarray(resp.time, dtype=float),
            np.asarray(resp.outputs, dtype=float).reshape(-1))


def _bode(model: IdentifiedModel) -> FrequencyResponse:
    dt = model.model.dt or 1.0
    nyquist = np.pi / dt
    omega = np.logspace(np.log10(nyquist) - 3, np.log10(nyquist) - 1e-3, BODE_POINTS)
    response = control.frequency_response(_siso(model), omega)
    G = np.asarray(response.complex, dtype=complex).reshape(-1)
    return FrequencyResponse(f=omega / (2 * np.pi), G=G, coherence=None, method='model')


def nonparametric(data: IOData) -> tuple[FrequencyResponse, ...]:
    """Return the record's smoothed ETFE and its Welch estimate where the coherence exceeds 0.5."""
    raw = etfe(data.u, data.y, dt=data.dt, smoothing=8)
    welch = welch_tf(data.u, data.y, dt=data.dt,
                     segment=int(min(512, max(16, data.N // 4))))
    coherence = welch.coherence if welch.coherence is not None else np.ones(welch.f.size)
    good = coherence > COHERENCE_MIN
    kept = FrequencyResponse(f=welch.f[good], G=welch.G[good], coherence=coherence[good],
                             method=f'welch (coherence > {COHERENCE_MIN:g})')
    return (FrequencyResponse(raw.f, raw.G, None, 'etfe (smoothed)'), kept)

