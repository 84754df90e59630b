r"""
ROS 2 parameter files for the ``plant`` and ``kalman`` nodes, written from identified models.

One YAML file holds one ``/**`` section with the ``Ts``, ``model.*`` and ``noise.*`` keys
(``--params-file``): it applies to every node, so plant and kalman nodes of any name
(``-r __node:=kalman_fit``) read it, and a node ignores the keys it does not use with one
info line (the params-file rule of estimation_nodes.params). Numbers are written with
repr precision (they read back bit for bit); the layout is written by hand to keep the
comments and the flow lists of the shipped config files, but every string that comes from
a bag (signal names) is written by the YAML emitter, double-quoted, and the comment header
has every line break and control character replaced by a space (YAML breaks lines at \n,
\r, \x85, \u2028 and \u2029): a hostile topic or signal name cannot add keys.
"""
from __future__ import annotations

from datetime import datetime, timezone
import math
from pathlib import Path
from typing import Iterable, TYPE_CHECKING
import unicodedata

import yaml

from sysid.errors import OutputError

if TYPE_CHECKING:
    from sysid.ident.fopdt.fit import FopdtFit

__all__ = ['ANY_NODE', 'LOAD_HINT', 'comment_lines', 'comment_text', 'flow', 'format_float',
           'quoted', 'write_fopdt_params', 'write_params_text']

#: The section the writers put the model in: every node, whatever its name. A section named
#: after a node (``kalman:``) would be ignored by rcl for a node renamed at start.
ANY_NODE = '/**'
#: The header line of every params file written from a model.
LOAD_HINT = ('Load with: --ros-args --params-file THIS_FILE (section /**: plant and kalman '
             'nodes of any name)')


def quoted(value: str) -> str:
    """Return value as one double-quoted YAML scalar (the emitter escapes everything)."""
    text: str = yaml.safe_dump(str(value), default_style='"', width=math.inf,
                               allow_unicode=False)
    return text.strip()


def comment_text(value: str) -> str:
    r"""
    Return value fit for a ``#`` comment: line breaks and control characters as spaces.

    A byte of a non-UTF-8 file name (Python's surrogate escape) is written as ``\xNN``.
    """
    return ''.join(' ' if unicodedata.category(c) in ('Cc', 'Cf', 'Zl', 'Zp') or c == '\x85'
                   else f'\\x{ord(c) & 0xff:02x}' if unicodedata.category(c) == 'Cs'
                   else c for c in str(value))


def format_float(value: float) -> str:
    """
    Return repr(value) in a form every YAML 1.1 and 1.2 reader takes as a float.

    PyYAML reads ``1e-05`` as a string (YAML 1.1 floats need a dot), so the mantissa
    gets one: ``1.0e-05``.
    """
    text = repr(float(value))
    if text in ('inf', '-inf', 'nan'):
        return {'inf': '.inf', '-inf': '-.inf', 'nan': '.nan'}[text]
    mantissa, sep, exponent = text.partition('e')
    if sep and '.' not in mantissa:
        mantissa += '.0'
    return mantissa + sep + exponent


def _section(node: str, fit: FopdtFit, dt: float, input_name: str, output_name: str) -> list[str]:
    return [
        f'{node}:',
        '  ros__parameters:',
        f'    Ts: {format_float(dt)}',
        '    model:',
        '      type: fopdt',
        f'      T: {format_float(fit.T)}',
        f'      K: {format_float(fit.K)}',
        f'      tau: {format_float(fit.tau)}',
        f'      input_names: [{quoted(input_name)}]',
        f'      output_names: [{quoted(output_name)}]',
        *_operating_point(fit),
        '    noise:',
        f'      Q: [{format_float(fit.Q)}]    # process-noise covariance (1x1, on x), '
        'flat row-major',
        f'      R: [{format_float(fit.R)}]    # measurement-noise covariance (1x1), '
        'flat row-major',
    ]


def _operating_point(fit: FopdtFit) -> list[str]:
    """Return the lines of the fit's operating point, if it has one (nodes run on deviations)."""
    if fit.u0 == 0.0 and fit.y0 == 0.0:
        return []
    return [f'      u0: [{format_float(fit.u0)}]    # operating point: the model is y = y0 + x,',
            f'      y0: [{format_float(fit.y0)}]    # dx/dt = -x/T + K (u - u0)']


def _header(fit: FopdtFit, source: str) -> list[str]:
    def interval(key: str) -> str:
        lo, hi = fit.ci[key]
        return f'[{lo:.6g}, {hi:.6g}]'

    val = 'none' if fit.nrmse_validation is None else f'{fit.nrmse_validation:.2f} %'
    lines = [
        'FOPDT model dx/dt = -x/T + K u(t - tau), y = x + v, identified by sysid fit.',
        f'Source: {source}' if source else 'Source: (not given)',
        f'Written: {datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")}',
        f'Method: {fit.method}; {fit.data.N} samples at dt = {fit.dt:g} s '
        f'({fit.n_estimation - fit.fit_start} fitted, {fit.n_validation} held out)',
        f'T = {fit.T:.6g} s {interval("T")}, K = {fit.K:.6g} {interval("K")}, '
        f'tau = {fit.tau:.6g} s {interval("tau")}, K*T = {fit.dc_gain:.6g} '
        f'{interval("dc_gain")} (95 % intervals)',
        f'Validation fit (NRMSE): {val}; prediction errors '
        f'{"white" if fit.whiteness.white else "not white"} '
        f'(Ljung-Box p = {fit.whiteness.p_value:.3g})',
        'noise.Q and noise.R: maximum likelihood from the output-error residuals.',
        LOAD_HINT,
    ]
    return comment_lines(lines)


def write_fopdt_params(path: str | Path, fit: FopdtFit, dt: float | None = None,
                       input_name: str | None = None, output_name: str | None = None,
                       source: str = '', section: str = ANY_NODE) -> Path:
    """
    Write a ROS 2 parameter file with the identified FOPDT model for plant and kalman.

    Keys of the section: ``Ts``; ``model.type`` (fopdt), ``model.T`` [s], ``model.K``,
    ``model.tau`` [s], ``model.input_names``, ``model.output_names``, the operating point
    ``model.u0`` and ``model.y0`` when the fit has one; ``noise.Q`` (1x1
    process-noise variance on x, per sample) and ``noise.R`` (1x1 measurement-noise
    variance), both flat lists. A comment header records the source, the date and the
    fit figures.

    Parameters
    ----------
    path : str or pathlib.Path
        YAML file to write (overwritten if it exists).
    fit : FopdtFit
        Result of :func:`sysid.ident.fopdt.fit.fit_fopdt`.
    dt : float, optional
        Sample period Ts [s]; default the fit's.
    input_name, output_name : str, optional
        Signal names; default the fitted data's names.
    source : str
        Where the data came from (bag path and topics), for the header.
    section : str
        The section to write: ``/**`` (default; any node) or one node's name.

    Returns
    -------
    pathlib.Path
        The file written.

    """
    lines = _header(fit, source) + _section(
        section, fit, fit.dt if dt is None else float(dt), input_name or fit.data.input_name,
        output_name or fit.data.output_name)
    return write_params_text(path, lines)


def comment_lines(lines: Iterable[str]) -> list[str]:
    """Return lines as ``#`` comments, each fit for one line (:func:`comment_text`)."""
    return ['# ' + comment_text(line) for line in lines]


def flow(values: Iterable[float]) -> str:
    """Return numbers as a YAML flow sequence at repr precision: ``[1.0, 2.5]``."""
    return '[' + ', '.join(format_float(float(v)) for v in values) + ']'


def write_params_text(path: str | Path, lines: Iterable[str]) -> Path:
    """Write the lines of a params file; OutputError naming the file when that fails."""
    out = Path(path)
    try:
        out.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    except OSError as err:
        raise OutputError(f'cannot write the parameter file {out}: {err.strerror or err}') \
            from err
    return out
