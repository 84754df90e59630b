"""
ROS 2 parameter files for ``plant`` and ``kalman`` (mode ekf) from a grey-box fit.

One ``/**`` section (every node, of any name: ``-r __node:=kalman_fit`` reads it too) with
``Ts``, ``model.*``, ``noise.*``, ``x0`` and the kalman node's ``mode: ekf`` and ``P0``, which
the plant ignores with one info line. Numbers are written with repr precision.
"""
from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from sysid.ident.greybox import GreyBoxFit
from sysid.io.paramfile import (
    ANY_NODE,
    comment_lines,
    flow,
    format_float,
    LOAD_HINT,
    quoted,
    write_params_text,
)

__all__ = ['write_greybox_params']


def write_greybox_params(path: str | Path, fit: GreyBoxFit, dt: float, n: int,
                         source: str = '', entry_point: str | None = None,
                         process_noise: float | None = None) -> Path:
    """
    Write the fitted model for plant and kalman (mode ekf) nodes of any name (``/**``).

    Parameters
    ----------
    path : str or pathlib.Path
        YAML file (overwritten).
    fit : GreyBoxFit
        Result of :func:`sysid.ident.greybox.fit_greybox`.
    dt : float
        Sample period Ts [s].
    n : int
        Number of states.
    source : str
        Where the data came from, for the header.
    entry_point : str, optional
        ``NAME`` or ``PATH.py:FUNCTION`` of a user's model (``model.type: entry``; see
        :func:`sysid.models.tanks.load_entry_point`).
    process_noise : float, optional
        noise.Q diagonal [state units^2 per sample]; default sigma2 / 100 (output error
        does not estimate it: a small value that lets the filter follow model error).

    Returns
    -------
    pathlib.Path
        The file written.

    """
    names = [k for k in fit.parameters if k not in ('dt', 'substeps')]
    values = [fit.parameters[k] for k in names]
    q = fit.sigma2 / 100.0 if process_noise is None else process_noise
    qmat = (q * np.eye(n)).reshape(-1).tolist()
    header = [
        f'Grey-box model {fit.family} fitted by sysid fit (output error).',
        f'Source: {source or "(not given)"}',
        f'Written: {datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")}',
        'Fitted (95 % intervals): ' + ', '.join(
            f'{k} = {fit.estimate[k]:.6g} [{fit.ci[k][0]:.6g}, {fit.ci[k][1]:.6g}]'
            for k in fit.free),
        'Validation (free run): ' + ('none' if fit.nrmse_validation is None else
                                     f'NRMSE fit {fit.nrmse_validation:.2f} %, RMS '
                                     f'{fit.rms_validation:.4g}'),
        'noise.R: residual variance; noise.Q: sigma2/100 on each state (not identified).',
        LOAD_HINT,
    ]
    lines = comment_lines(header) + [f'{ANY_NODE}:', '  ros__parameters:',
                                     f'    Ts: {format_float(dt)}', '    model:',
                                     f'      type: {"entry" if entry_point else fit.family}']
    if entry_point:
        lines.append(f'      entry_point: {quoted(entry_point)}')
    lines += [f'      parameter_names: [{", ".join(names)}]',
              f'      parameter_values: {flow(values)}']
    if 'substeps' in fit.parameters:
        lines.append(f'      substeps: {int(fit.parameters["substeps"])}')
    p0 = (fit.sigma2 * np.eye(n)).reshape(-1).tolist()
    lines += ['    noise:', f'      Q: {flow(qmat)}', f'      R: {flow([fit.sigma2])}',
              f'    x0: {flow(list(fit.x0))}',
              '    mode: ekf    # kalman: the extended filter (the plant ignores mode, P0)',
              f'    P0: {flow(p0)}']
    return write_params_text(path, lines)
