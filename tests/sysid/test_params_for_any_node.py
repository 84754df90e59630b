"""
The params files that ``sysid fit --out`` writes apply to a node of any name (issue 22 item 7).

They used to hold ``plant:`` and ``kalman:`` sections, so a kalman node started as
``-r __node:=kalman_fit`` found no section for it and stopped (exit 2) until the section
was renamed by hand. Now the model, the noise and (grey box) the EKF settings are in one
``/**`` section, read by plant and kalman nodes of any name; the ``sysid:`` section (gain,
structure) is for sysid's own readers.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from sysid.cli import main
from sysid.estimators.ekf import ExtendedKalmanFilter
from sysid.ident.greybox import GreyBoxFit
from sysid.io.config import load_params, model_from_params
from sysid.io.greybox_params import write_greybox_params
from sysid.io.modelfile import read_model_file, write_model_file
from sysid.io.nonlinear import estimator_from_params
from sysid.models.statespace import LinearModel

from support import REPO

NAMES = ('kalman', 'plant', 'kalman_fit', 'plant_sim')


def _node_sections(path: Path) -> set[str]:
    return set(yaml.safe_load(path.read_text(encoding='utf-8'))) - {'sysid'}


def _same_for_every_name(path: Path) -> dict[str, object]:
    assert _node_sections(path) == {'/**'}
    params = [load_params(path, name) for name in NAMES]
    assert all(p == params[0] for p in params), params
    return params[0]


def test_fopdt_file_of_fit_out_applies_under_any_name(tmp_path: Path) -> None:
    out = tmp_path / 'fopdt.yaml'
    assert main(['fit', str(REPO / 'bags' / 'fopdt_prbs'), '--out', str(out)]) == 0
    params = _same_for_every_name(out)
    assert params['model.type'] == 'fopdt' and params['Ts'] == 0.1
    assert len(params['noise.Q']) == 1 and len(params['noise.R']) == 1  # type: ignore[arg-type]


def test_state_space_file_applies_under_any_name(tmp_path: Path) -> None:
    model = LinearModel.from_matrices([[0.9]], [[0.1]], [[1.0]], dt=0.1)
    out = write_model_file(tmp_path / 'ss.yaml', model, [[1e-4]], [[0.01]], K=[[0.5]],
                           info={'label': 'arx 1 1 1'})
    params = _same_for_every_name(out)
    assert model_from_params(params).A.tolist() == [[0.9]]
    assert read_model_file(out).K.tolist() == [[0.5]]  # the sysid section still read


def test_grey_box_file_applies_under_any_name_with_its_ekf_settings(tmp_path: Path) -> None:
    fit = GreyBoxFit(family='tank', parameters={'area': 1.0, 'k_pump': 0.1, 'k_valve': 0.05,
                                                'height': 1.0, 'offset': 0.0},
                     free=('k_pump',), estimate={'k_pump': 0.1}, std={'k_pump': 0.01},
                     ci={'k_pump': (0.08, 0.12)}, x0=np.array([0.5]), sigma2=1e-4,
                     n_estimation=10, n_validation=0, nrmse_estimation=90.0,
                     nrmse_validation=None, rms_validation=None, y_sim=np.zeros(10))
    out = write_greybox_params(tmp_path / 'gb.yaml', fit, 0.1, 1)
    params = _same_for_every_name(out)
    assert params['mode'] == 'ekf' and params['x0'] == [0.5]
    assert isinstance(estimator_from_params(params), ExtendedKalmanFilter)
