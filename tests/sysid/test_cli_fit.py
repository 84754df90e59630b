"""
Tests of ``sysid fit`` on real bags written to disk (rosbag2 MCAP via sysid.bagio).
"""
from __future__ import annotations

from pathlib import Path
import re

import numpy as np
import pytest
import yaml

from sysid.bag.writing import write_joint_state_bag
from sysid.cli import main
from sysid.models.fopdt import first_order_plus_dead_time
from sysid.sim.excitation import make_excitation
from sysid.sim.plant import simulate

DT, T_TRUE, K_TRUE, TAU_TRUE, N = 0.1, 5.0, 2.0, 3.0, 3000


def make_bag(path: Path, u: np.ndarray, seed: int = 1) -> Path:
    """Bag with /plant/input [u] and /plant/measurement [y] of the FOPDT plant, 20 dB SNR."""
    model = first_order_plus_dead_time(T_TRUE, K_TRUE, TAU_TRUE, DT)
    clean = simulate(model, u, [[0.0]], [[0.0]]).y
    r = float(np.var(clean)) / 100.0 if np.var(clean) > 0 else 0.01
    y = simulate(model, u, [[0.0]], [[r]], seed=seed).y
    t = np.arange(len(u)) * DT
    return write_joint_state_bag(path, {'/plant/input': (t, ['u'], u.reshape(-1, 1)),
                                        '/plant/measurement': (t, ['y'], y)})


@pytest.fixture(scope='module')
def prbs_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    u = make_excitation('prbs', dt=DT, period=1.5, seed=1).signal(N)
    return make_bag(tmp_path_factory.mktemp('bags') / 'prbs', u)


def printed(out: str, label: str) -> tuple[float, float, float]:
    """Estimate and interval of one row of the printed table."""
    match = re.search(rf'^\s+{re.escape(label)}\s+(\S+)\s+\[\s*(\S+),\s*(\S+)\]', out, re.M)
    assert match, f'no row {label!r} in:\n{out}'
    return float(match[1]), float(match[2]), float(match[3])


def test_fit_prints_writes_params_and_plot(prbs_bag: Path, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str],
                                           figures: list[str]) -> None:
    out_yaml, out_png = tmp_path / 'model.yaml', tmp_path / 'fit.png'
    assert main(['fit', str(prbs_bag), '--out', str(out_yaml), '--plot', str(out_png)]) == 0
    cap = capsys.readouterr()
    figures.append(cap.out)
    assert '3000 samples, dt = 0.1 s' in cap.out and '0 gap(s)' in cap.out
    # Same tolerances as test_ident's 3000-sample case (about 4 standard errors).
    for label, true, tol in (('T [s]', T_TRUE, 0.02 * T_TRUE), ('K', K_TRUE, 0.02 * K_TRUE),
                             ('tau [s]', TAU_TRUE, DT), ('K*T', T_TRUE * K_TRUE, 0.2)):
        value, lo, hi = printed(cap.out, label)
        assert abs(value - true) < tol, label
        assert lo < true < hi, label
    assert re.search(r'NRMSE fit: validation (\d+\.\d+) %', cap.out)
    assert re.search(r'prediction errors: (white|not white) \(Ljung-Box Q = .*p = ', cap.out)
    assert cap.err == ''  # progress goes to stderr on a terminal only (test_progress.py)

    params = yaml.safe_load(out_yaml.read_text())
    assert set(params) == {'/**'}  # plant and kalman nodes of any name
    for node in ('/**',):
        section = params[node]['ros__parameters']
        assert set(section) == {'Ts', 'model', 'noise'}
        assert section['Ts'] == 0.1
        model = section['model']
        assert set(model) == {'type', 'T', 'K', 'tau', 'input_names', 'output_names'}
        assert model['type'] == 'fopdt' and model['input_names'] == ['u']
        assert model['output_names'] == ['y']  # quoted in the file: bare y is a YAML bool
        assert abs(model['T'] - T_TRUE) < 0.1 and isinstance(model['tau'], float)
        noise = section['noise']
        assert set(noise) == {'Q', 'R'} and len(noise['Q']) == 1 and len(noise['R']) == 1
        assert all(isinstance(v, float) for v in noise['Q'] + noise['R'])
        assert noise['R'][0] > 0
    assert out_yaml.read_text().startswith('# FOPDT model')
    assert f'bag {prbs_bag}' in out_yaml.read_text()
    assert out_png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and out_png.stat().st_size > 20000


def test_params_file_numbers_read_back_exactly(prbs_bag: Path, tmp_path: Path) -> None:
    from sysid.bag.signals import read_signal
    from sysid.ident.data import align_io
    from sysid.ident.fopdt.fit import fit_fopdt
    from sysid.io.paramfile import write_fopdt_params

    data = align_io(read_signal(prbs_bag, 'plant/input'),
                    read_signal(prbs_bag, 'plant/measurement'))
    fit = fit_fopdt(data)
    path = write_fopdt_params(tmp_path / 'p.yaml', fit, source='test')
    model = yaml.safe_load(path.read_text())['/**']['ros__parameters']['model']
    assert (model['T'], model['K'], model['tau']) == (fit.T, fit.K, fit.tau)  # repr precision


def test_euler_ls_prints_the_same_table(prbs_bag: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['fit', str(prbs_bag), '--method', 'euler-ls', '--tau', '3.0']) == 0
    out = capsys.readouterr().out
    assert 'method euler-ls' in out
    T, _, _ = printed(out, 'T [s]')
    assert T < 0.8 * T_TRUE  # the equation-error bias at 20 dB (see test_ident)
    assert printed(out, 'tau [s]') == (3.0, 3.0, 3.0)


def expect_error(argv: list[str], capsys: pytest.CaptureFixture[str], *parts: str) -> None:
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith('sysid: error: ') and 'Traceback' not in err
    for part in parts:
        assert part in err, err


def test_refusals_exit_1_with_one_line(prbs_bag: Path, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    expect_error(['fit', str(prbs_bag), '--method', 'euler-ls'], capsys,
                 'euler-ls needs the delay: give --tau')
    expect_error(['fit', str(prbs_bag), '--max-delay', '100'], capsys,
                 'samples cannot support delays up to 100 s', 'or lower --max-delay')
    constant = make_bag(tmp_path / 'constant', np.full((500, 1), 1.0))
    expect_error(['fit', str(constant)], capsys, 'is constant', 'use a step, PRBS or chirp')
    expect_error(['fit', str(prbs_bag), '--input', 'plant/nothing'], capsys,
                 'has no topic plant/nothing')


@pytest.mark.parametrize('name', ['talker', 'cdr_test'])
def test_shared_rosbag2_bags_have_no_usable_numbers(shared_bags: Path, name: str,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    expect_error(['fit', str(shared_bags / name)], capsys, 'usable numbers')


def test_params_file_builds_the_nodes_model_and_noise(prbs_bag: Path, tmp_path: Path) -> None:
    from sysid.bag.signals import read_signal
    from sysid.ident.data import align_io
    from sysid.ident.fopdt.fit import fit_fopdt
    from sysid.io.config import load_params, model_from_params, noise_from_params
    from sysid.io.paramfile import write_fopdt_params

    fit = fit_fopdt(align_io(read_signal(prbs_bag, 'plant/input'),
                             read_signal(prbs_bag, 'plant/measurement')))
    path = write_fopdt_params(tmp_path / 'p.yaml', fit, source='test')
    for node in ('plant', 'kalman'):
        params = load_params(path, node)
        model = model_from_params(params)
        np.testing.assert_array_equal(model.A, fit.model().A)
        assert model.output_names == ('y',)
        noise = noise_from_params(params, model, require_r_definite=True)
        assert noise.Q.shape == (1, 1) and noise.R[0, 0] == fit.R
