"""
Tests of ``sysid fit --model tank|tanks2|entry:...`` on bags written to disk, and of the
params file it writes: the plant and kalman (ekf) readers load it.
"""
from __future__ import annotations

import json
from pathlib import Path
import re

import numpy as np
import pytest

from sysid.bag import write_joint_state_bag
from sysid.cli import main
from sysid.estimators.ekf import ExtendedKalmanFilter
from sysid.io.config import load_params
from sysid.io.nonlinear import estimator_from_params, plant_model_from_params
from sysid.models.nonlinear import NonlinearModel
from sysid.models.tanks import cascaded_tanks_model, tank_model
from sysid.sim.excitation import make_excitation
from sysid.sim.nonlinear import simulate_nonlinear

DT = 2.0
TRUE = {'dt': DT, 'area1': 1.0, 'area2': 1.0, 'k_pump': 0.01, 'k_valve1': 0.025,
        'k_valve2': 0.02, 'height': 0.8, 'offset': 0.05, 'substeps': 2}


def _bag(path: Path, model: NonlinearModel, u: np.ndarray, x0: list[float]) -> Path:
    y = simulate_nonlinear(model, u, np.zeros((model.n, model.n)), [[1e-4]], x0=x0, seed=3).y
    t = np.arange(len(u)) * DT
    return write_joint_state_bag(path, {'/plant/input': (t, ['pump'], u.reshape(-1, 1)),
                                        '/plant/measurement': (t, ['lower'], y)})


def _row(out: str, name: str) -> tuple[float, float, float]:
    match = re.search(rf'^\s+{re.escape(name)}\s+(\S+)\s+\[\s*(\S+),\s*(\S+)\]', out, re.M)
    assert match, f'no row {name!r} in:\n{out}'
    return float(match[1]), float(match[2]), float(match[3])


def test_fit_tanks2_with_offset_and_height_writes_a_params_file_the_nodes_load(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], figures: list[str]) -> None:
    u = make_excitation('prbs', dt=DT, level=1.6, amplitude=0.9, period=40.0,
                        seed=8).signal(900)[:, 0]
    bag = _bag(tmp_path / 'tanks2', cascaded_tanks_model(TRUE), u, [0.2, 0.3])
    out_yaml = tmp_path / 'tanks2.yaml'
    code = main(['fit', str(bag), '--model', 'tanks2', '--free',
                 'k_pump,k_valve1,k_valve2,offset,height', '--param', 'substeps=2',
                 '--out', str(out_yaml)])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    figures.append(cap.out)
    for name in ('k_pump', 'k_valve1', 'k_valve2', 'offset', 'height'):
        value, lo, hi = _row(cap.out, name)
        # Within 3 standard deviations (1.5 half-widths of the 95 % interval), and the
        # flows and the height within 4 %: the starts come from the equation-error fit.
        assert abs(value - TRUE[name]) < 1.5 * (hi - lo) / 2, (name, value, lo, hi)
        if name != 'offset':
            assert abs(value - TRUE[name]) < 0.04 * TRUE[name], (name, value)
    assert re.search(r'free-run validation: NRMSE fit (\d+\.\d+) %', cap.out)
    for node in ('plant', 'kalman'):
        params = load_params(out_yaml, node)
        model = plant_model_from_params(params)
        assert isinstance(model, NonlinearModel) and model.family == 'tanks2'
    estimator = estimator_from_params(load_params(out_yaml, 'kalman'))
    assert isinstance(estimator, ExtendedKalmanFilter)


def test_fit_tank_with_the_defaults(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    true = {'dt': DT, 'k_pump': 0.01, 'k_valve': 0.02, 'height': 1.0, 'substeps': 2}
    u = make_excitation('prbs', dt=DT, level=1.2, amplitude=0.7, period=40.0,
                        seed=6).signal(450)[:, 0]
    bag = _bag(tmp_path / 'tank', tank_model(true), u, [0.3])
    assert main(['fit', str(bag), '--model', 'tank', '--param', 'substeps=2']) == 0
    out = capsys.readouterr().out
    for name in ('k_pump', 'k_valve'):       # the default free parameters
        value, lo, hi = _row(out, name)
        assert lo < true[name] < hi, (name, value)
    assert 'fixed: area = 1, offset = 0' in out          # height: none given, no limit


def test_entry_point_model_is_fitted_from_the_command_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / 'cli_valve.py').write_text(
        'import numpy as np\n'
        'from sysid.models.nonlinear import NonlinearModel\n'
        'def plant(p):\n'
        '    f = lambda x, u: np.array([p["b"] * u[0] - p["c"] * max(x[0], 0.0) ** 0.5])\n'
        '    return NonlinearModel(f=f, h=lambda x, u: x.copy(), n=1, m=1, p=1, dt=p["dt"],\n'
        '                          lower=np.zeros(1), substeps=2)\n')
    from sysid.models.tanks import model_factory
    spec = f'{tmp_path / "cli_valve.py"}:plant'
    model = model_factory(f'entry:{spec}')({'dt': DT, 'b': 0.01, 'c': 0.02})
    u = make_excitation('prbs', dt=DT, level=1.2, amplitude=0.7, period=40.0,
                        seed=2).signal(450)[:, 0]
    bag = _bag(tmp_path / 'entry', model, u, [0.3])
    out_yaml = tmp_path / 'entry.yaml'
    assert main(['fit', str(bag), '--model', f'entry:{spec}', '--free', 'b,c',
                 '--param', 'b=0.02', '--param', 'c=0.01', '--out', str(out_yaml)]) == 0
    out = capsys.readouterr().out
    for name, true in (('b', 0.01), ('c', 0.02)):
        value, lo, hi = _row(out, name)
        assert lo < true < hi, (name, value)
    params = load_params(out_yaml, 'plant')
    assert params['model.type'] == 'entry' and params['model.entry_point'] == spec
    assert plant_model_from_params(params).parameters == {}


def test_bad_grey_box_options_give_one_line_errors(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    u = np.full(100, 1.0)
    bag = _bag(tmp_path / 'b', cascaded_tanks_model(TRUE), u, [0.2, 0.3])
    assert main(['fit', str(bag), '--model', 'tank', '--param', 'k_pump']) == 1
    assert 'sysid: error: --param must be NAME=NUMBER' in capsys.readouterr().err
    assert main(['fit', str(bag), '--model', 'entry:nowhere_xyz:f', '--free', 'a']) == 1
    assert 'neither an entry point name nor PATH.py:FUNCTION' in capsys.readouterr().err
    assert main(['fit', str(bag), '--model', 'entry:nowhere_xyz', '--free', 'a']) == 1
    assert "no entry point 'nowhere_xyz' in group" in capsys.readouterr().err
    assert main(['fit', str(bag), '--model', 'pipe']) == 1
    assert 'tank, tanks2, entry:NAME or entry:PATH.py:FUNCTION' in capsys.readouterr().err


def test_rig_record_from_a_csv_with_every_start_in_json_and_strict_refusal(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Issue 21: `sysid fit --model tanks2 --free k_pump,k_valve1,k_valve2,offset,height`
    # refused a real two-tank record after 50-70 s (singular Jacobian). On a rig-like record
    # (tests/sysid/realistic_records.py) it fits; with the sensor gain free beside the
    # levels' scale one parameter is named and held, and --strict refuses naming it.
    from realistic_records import cascaded_tank_record, write_csv
    csv = write_csv(cascaded_tank_record(), tmp_path / 'rig.csv')
    base = ['fit', str(csv), '--input', 'u', '--output', 'y', '--model', 'tanks2', '--json']
    assert main([*base, '--free', 'k_pump,k_valve1,k_valve2,offset,height,overflow']) == 0
    fit = json.loads(capsys.readouterr().out)
    assert fit['rms_validation'] < 0.026 and fit['undetermined'] == {}
    assert len(fit['starts']) == 8 and sum(s['rms'] is not None for s in fit['starts']) == 3
    free = 'k_pump,k_valve1,k_valve2,offset,height,overflow,gain'
    assert main([*base, '--free', free]) == 0
    held = json.loads(capsys.readouterr().out)['undetermined']
    assert len(held) == 1 and 'condition number' in next(iter(held.values()))
    assert main([*base, '--free', free, '--strict']) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('sysid: error: the data do not determine '), err
