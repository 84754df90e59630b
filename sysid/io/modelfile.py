"""
Params files of identified state-space models, read by the plant and kalman nodes.

One YAML file holds a ``/**:`` section (every node, of any name) with ``Ts``, ``model.type:
state_space``, ``model.continuous: false``, ``model.A/B/C/D`` (flat row-major),
``model.u0``/``model.y0`` (the operating point), names and ``noise.Q``/``noise.R``, and a
``sysid:`` section that no node reads: the innovation gain K, the cross-covariance S and
the structure, for ``sysid compare``, ``resid`` and ``show``. Written by hand (as
:mod:`sysid.io.paramfile`) to keep flow lists and the comment header.
"""
from __future__ import annotations

import contextlib
import math
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from sysid.design.kalman_gains import predictor_gain
from sysid.errors import ConfigError
from sysid.estimators.guard import value_limit
from sysid.ident.identified_model import IdentifiedModel
from sysid.io.config import (
    model_from_params,
    noise_from_params,
    NoiseCovariances,
    operating_point,
    parameters_section,
    read_params_document,
)
from sysid.io.paramfile import (
    ANY_NODE,
    comment_lines,
    flow,
    format_float,
    quoted,
    write_params_text,
)
from sysid.models.statespace import LinearModel, MAX_ENTRY
from sysid.userfiles import field_vector, library_errors

__all__ = ['IdentifiedModel', 'read_model_file', 'write_model_file']

Array = NDArray[np.float64]


def _names(values: Sequence[str]) -> str:
    return '[' + ', '.join(quoted(v) for v in values) + ']'


def write_model_file(path: str | Path, model: LinearModel, Q: Any, R: Any, *,
                     u0: Any = None, y0: Any = None, K: Any = None, S: Any = None,
                     info: Mapping[str, Any] | None = None, header: Sequence[str] = (),
                     section: str = ANY_NODE) -> Path:
    """
    Write the params file of a discrete state-space model for the plant and kalman nodes.

    Parameters
    ----------
    path : str or pathlib.Path
        File to write (overwritten).
    model : LinearModel
        Discrete model with G = I (n, n).
    Q : (n, n) array_like
        Process-noise covariance.
    R : (p, p) array_like
        Measurement-noise covariance.
    u0, y0 : array_like, optional
        Operating point (m,), (p,); default zeros.
    K, S : array_like, optional
        Innovation gain (n, p) and cross-covariance (n, p), stored in the ``sysid`` section.
    info : mapping, optional
        More ``sysid`` entries: strings, numbers or lists of numbers.
    header : sequence of str
        Comment lines for the top of the file.
    section : str
        The section to write: ``/**`` (default; any node) or one node's name.

    Returns
    -------
    pathlib.Path
        The file written.

    """
    if model.dt is None:
        raise ConfigError('write_model_file needs a discrete model (dt set)')
    q = np.asarray(Q, dtype=float).reshape(model.n, model.n)
    r = np.asarray(R, dtype=float).reshape(model.p, model.p)
    uu = np.zeros(model.m) if u0 is None else np.asarray(u0, dtype=float).reshape(model.m)
    yy = np.zeros(model.p) if y0 is None else np.asarray(y0, dtype=float).reshape(model.p)
    lines = comment_lines(header) + [
        f'{section}:', '  ros__parameters:', f'    Ts: {format_float(model.dt)}', '    model:',
        '      type: state_space', '      continuous: false',
        f'      A: {flow(model.A.ravel())}', f'      B: {flow(model.B.ravel())}',
        f'      C: {flow(model.C.ravel())}', f'      D: {flow(model.D.ravel())}',
        f'      u0: {flow(uu)}    # operating point: the model sees u - u0',
        f'      y0: {flow(yy)}    # y = y0 + C x + D (u - u0) + v',
        f'      input_names: {_names(model.input_names)}',
        f'      output_names: {_names(model.output_names)}',
        '    noise:', f'      Q: {flow(q.ravel())}', f'      R: {flow(r.ravel())}']
    extra = _sysid_entries(K, S, info or {})
    # rcl refuses the whole file for a ros__parameters without a value: no empty section.
    lines += ['sysid:', '  ros__parameters:', *extra] if extra else []
    return write_params_text(path, lines)


def _sysid_entries(K: Any, S: Any, info: Mapping[str, Any]) -> list[str]:
    """Return the lines of the ``sysid`` section: gain, cross-covariance and info."""
    lines = []
    if K is not None:
        lines.append(f'    K: {flow(np.asarray(K, dtype=float).ravel())}    # innovation gain')
    if S is not None:
        lines.append(f'    S: {flow(np.asarray(S, dtype=float).ravel())}    # cov(w, v)')
    for key, value in info.items():
        if isinstance(value, str):
            lines.append(f'    {key}: {quoted(value)}')
        elif isinstance(value, (list, tuple, np.ndarray)):
            lines.append(f'    {key}: {flow(np.asarray(value, dtype=float).ravel())}')
        else:
            lines.append(f'    {key}: {format_float(float(value))}')
    return lines


def read_model_file(path: str | Path) -> IdentifiedModel:
    """
    Read a params file's ``kalman`` section (else ``plant``) and its ``sysid`` section.

    Parameters
    ----------
    path : str or pathlib.Path
        Params file written by ``sysid fit --out`` or by hand.

    Returns
    -------
    IdentifiedModel
        Model, noise, operating point, predictor gain and info.

    """
    source = f'model file {path}'
    document = read_params_document(path, 'model file')
    section = None
    for key in ('kalman', 'plant', '/**'):
        section = parameters_section(source, key, document.get(key))
        if section is not None:
            break
    if section is None:
        raise ConfigError(f'{source} has no kalman: or plant: ros__parameters section')
    with _naming(source):
        model = model_from_params(section)
        noise = noise_from_params(section, model, require_r_definite=True)
        u0, y0 = operating_point(section, model)
    _check_noise(source, model, noise)
    extra = parameters_section(source, 'sysid', document.get('sysid')) or {}
    if extra.get('K') is not None:
        K = _innovation_gain(source, extra.pop('K'), model)
    else:
        with _naming(source), library_errors(source, 'the Kalman predictor gain of noise.Q '
                                             'and noise.R (the sysid section gives no K)',
                                             ConfigError):
            K, _ = predictor_gain(model, noise.Q, noise.R)
    return IdentifiedModel(model=model, Q=noise.Q, R=noise.R, u0=u0, y0=y0,
                           K=np.asarray(K, dtype=float), info=extra, path=str(path))


@contextlib.contextmanager
def _naming(source: str) -> Iterator[None]:
    """Put the file's name before a parameter error of the block (same error class)."""
    try:
        yield
    except ConfigError as err:
        raise type(err)(f'{source}: {err}') from err


def _check_noise(source: str, model: LinearModel, noise: NoiseCovariances) -> None:
    """Refuse noise whose standard deviations are beyond the estimators' value bound."""
    limit = value_limit(model)
    for name, matrix in (('noise.Q', noise.Q), ('noise.R', noise.R)):
        std = math.sqrt(float(np.max(np.abs(np.diag(matrix)), initial=0.0)))
        if std > limit:
            raise ConfigError(f'{source}: {name} has a standard deviation of {std:.3g}, beyond '
                              f'{limit:.3g} (1e100 / the model scale); no filter or predictor '
                              'can work with such values')


def _innovation_gain(source: str, value: Any, model: LinearModel) -> Array:
    """Return the ``sysid`` section's K: n*p finite numbers (row-major) within MAX_ENTRY."""
    flat = field_vector(source, 'sysid.K', value, model.n * model.p, ConfigError)
    largest = float(np.max(np.abs(flat), initial=0.0))
    if largest > MAX_ENTRY:
        raise ConfigError(f'{source}: sysid.K has an entry of magnitude {largest:.3g}, beyond '
                          f'{MAX_ENTRY:.0e}; refit the model or remove K')
    return flat.reshape(model.n, model.p)
