"""
Params files of ``sysid fit --out`` start plant and kalman nodes of any name (issue 22 item 7).

A kalman node started as ``-r __node:=kalman_fit`` on such a file used to stop with exit 2
(no section applies: the file had kalman: and plant:); the writers now put the model in
``/**``. FOPDT (sysid fit), state-space and grey-box (mode ekf) files, each under a name
that is not plant or kalman.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from startup import start_and_stop
from sysid.cli import main
from sysid.ident.greybox import GreyBoxFit
from sysid.io.greybox_params import write_greybox_params
from sysid.io.modelfile import write_model_file
from sysid.models.statespace import LinearModel

from node_support import run_node
from support import REPO


def _fopdt(folder: Path) -> Path:
    out = folder / 'fopdt.yaml'
    assert main(['fit', str(REPO / 'bags' / 'fopdt_prbs'), '--out', str(out)]) == 0
    return out


def _state_space(folder: Path) -> Path:
    model = LinearModel.from_matrices([[0.9]], [[0.1]], [[1.0]], dt=0.1,
                                      input_names=['u'], output_names=['y'])
    return write_model_file(folder / 'ss.yaml', model, [[1e-4]], [[0.01]])


def _grey_box(folder: Path) -> Path:
    values = {'area': 1.0, 'k_pump': 0.1, 'k_valve': 0.05, 'height': 1.0, 'offset': 0.0}
    fit = GreyBoxFit(family='tank', parameters=values, free=('k_pump',),
                     estimate={'k_pump': 0.1}, std={'k_pump': 0.01},
                     ci={'k_pump': (0.08, 0.12)}, x0=np.array([0.5]), sigma2=1e-4,
                     n_estimation=10, n_validation=0, nrmse_estimation=90.0,
                     nrmse_validation=None, rms_validation=None, y_sim=np.zeros(10))
    return write_greybox_params(folder / 'gb.yaml', fit, 0.1, 1)


@pytest.mark.parametrize(('write', 'started'), [
    (_fopdt, 'time_varying Kalman filter (fopdt model)'),
    (_state_space, 'time_varying Kalman filter (state_space model)'),
    (_grey_box, 'ekf Kalman filter (tank model)'),
], ids=['fopdt', 'state_space', 'grey_box'])
def test_fit_params_start_renamed_kalman_and_plant(ros_domain: int, tmp_path: Path,
                                                   write: object, started: str) -> None:
    params = write(tmp_path)  # type: ignore[operator]
    code, log = start_and_stop('kalman', started, '-r', '__node:=kalman_fit',
                               '--params-file', str(params))
    assert code == 0 and started in log, log
    plant = run_node('plant', '-r', '__node:=plant_sim', '--params-file', str(params),
                     '-p', 'samples:=3', '-p', 'real_time_factor:=50.0')
    assert plant.returncode == 0, plant.stderr
