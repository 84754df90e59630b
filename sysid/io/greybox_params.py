"""
ROS 2 parameter files for ``plant`` and ``kalman`` (mode ekf) from a grey-box fit.

One file, two sections with the same ``Ts``, ``model.*`` and ``noise.*``; each node reads its
own section (``--params-file``). Numbers are written with repr precision.
"""
from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from sysid.ident.greybox import GreyBoxFit
from sysid.io.paramfile import comment_lines, flow, format_float, quoted, write_params_text

__all__ = ['write_greybox_params']


def write_greybox_params(path: str | Path, fit: GreyBoxFit, dt: float, n: int,
                         source: str = '', entry_point: str | None = None,
                         process_noise: float | None = None) -> Path:
    """
    Write the fitted model as ``plant`` and ``kalman`` (mode ekf) sections.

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
        'Load with: --ros-args --params-file THIS_FILE (sections plant and kalman).',
    ]
    lines = comment_lines(header)
    kind = 'entry' if entry_point else fit.family
    for node in ('plant', 'kalman'):
        lines += [f'{node}:', '  ros__parameters:', f'    Ts: {format_float(dt)}',
                  '    model:', f'      type: {kind}']
        if entry_point:
            lines.append(f'      entry_point: {quoted(entry_point)}')
        lines += [f'      parameter_names: [{", ".join(names)}]',
                  f'      parameter_values: {flow(values)}']
        if 'substeps' in fit.parameters:
            lines.append(f'      substeps: {int(fit.parameters["substeps"])}')
        lines += ['    noise:', f'      Q: {flow(qmat)}', f'      R: {flow([fit.sigma2])}',
                  f'    x0: {flow(list(fit.x0))}']
        if node == 'kalman':
            p0 = (fit.sigma2 * np.eye(n)).reshape(-1).tolist()
            lines += ['    mode: ekf', f'    P0: {flow(p0)}']
    return write_params_text(path, lines)
