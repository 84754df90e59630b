"""
``sysid fit --model ss`` with two inputs and two outputs, against a known system.

Plant (innovation form, Ts = 0.1 s): x[k+1] = A x + B (u[k - 2] - u0) + K e, y = y0 + C x + e
(an input delay nk = 3 samples, the hold's one included) with
A = [[0.9, 0.2], [-0.1, 0.7]] (poles 0.8 +/- 0.1j), B = [[1, 0], [0.5, 1]],
C = [[1, 0], [0, 10]], K = [[0.3, 0], [0, 0.03]], e of std (0.05, 0.5) (seed 0),
u0 = (5, -2), y0 = (3, 40); each input +/-1 random binary around u0, bits of 0.2 s
(excitation seed 1), 4000 samples. DC gain C (I - A)^-1 B = [[8, 4], [-10, 20]].
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sysid import write_joint_state_bag
from sysid.bag.datatypes import Signal
from sysid.cli import main
from sysid.ident.data import align_io
from sysid.ident.mimo import align_mimo, fit_subspace_mimo
from sysid.io.modelfile import read_model_file
from sysid.sim.excitation import make_excitation

N, DT = 4000, 0.1
A = np.array([[0.9, 0.2], [-0.1, 0.7]])
B = np.array([[1.0, 0.0], [0.5, 1.0]])
C = np.array([[1.0, 0.0], [0.0, 10.0]])
K = np.array([[0.3, 0.0], [0.0, 0.03]])
E_STD = np.array([0.05, 0.5])
U0, Y0 = np.array([5.0, -2.0]), np.array([3.0, 40.0])
DC_TRUE = C @ np.linalg.solve(np.eye(2) - A, B)
POLES_TRUE = np.sort_complex(np.linalg.eigvals(A))


def simulate(n: int = N) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u = make_excitation('rbs', dt=DT, amplitude=1.0, period=0.2, seed=1,
                        inputs=2).signal(n) + U0
    e = np.random.default_rng(0).standard_normal((n, 2)) * E_STD
    x = np.zeros(2)
    y = np.empty((n, 2))
    for k in range(n):
        y[k] = Y0 + C @ x + e[k]
        x = A @ x + B @ (u[max(k - 2, 0)] - U0) + K @ e[k]
    return np.arange(n) * DT, u, y


def dc_gain(model: object) -> np.ndarray:
    a, b, c, d = (getattr(model, name) for name in 'ABCD')
    return np.asarray(c @ np.linalg.solve(np.eye(a.shape[0]) - a, b) + d)


@pytest.fixture(scope='module')
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    t, u, y = simulate()
    path = tmp_path_factory.mktemp('mimo') / 'bag'
    return write_joint_state_bag(path, {'plant/input': (t, ['u1', 'u2'], u),
                                        'plant/measurement': (t, ['y1', 'y2'], y)})


def test_align_mimo_pairs_rows_as_align_io_does() -> None:
    t, u, y = simulate(300)
    u[17, 1] = np.nan  # one bad cell drops its whole row (the input is then held)
    y[40, 0] = np.inf
    sig_u = Signal('plant/input', 'sensor_msgs/msg/JointState', ('u1', 'u2'), t, u,
                   'header', ())
    sig_y = Signal('plant/measurement', 'sensor_msgs/msg/JointState', ('y1', 'y2'), t, y,
                   'header', ())
    data = align_mimo(sig_u, sig_y)
    assert data.u.shape == (299, 2) and data.y.shape == (299, 2)
    assert data.input_names == ('u1', 'u2') and data.output_names == ('y1', 'y2')
    for q in range(2):  # column by column, align_io (with the same rows dropped) agrees
        one_u = Signal('plant/input', '', ('u',), t, np.where(np.isnan(u[:, [1]]), np.nan,
                                                               u[:, [q]]), 'header', ())
        one_y = Signal('plant/measurement', '', ('y',), t, np.where(np.isinf(y[:, [0]]),
                                                                    np.nan, y[:, [q]]),
                       'header', ())
        ref = align_io(one_u, one_y)
        np.testing.assert_array_equal(data.u[:, q], ref.u)
        np.testing.assert_array_equal(data.y[:, q], ref.y)
        np.testing.assert_array_equal(data.t, ref.t)
    assert data.u[16, 1] == u[16, 1] and data.u[17, 1] == u[16, 1]  # held over row 17
    assert any('dropped 1 plant/input sample(s)' in p for p in data.problems)


@pytest.mark.parametrize('method', ['n4sid', 'cva'])
@pytest.mark.parametrize('normalize', [False, True])
def test_two_by_two_system_is_recovered(normalize: bool, method: str) -> None:
    t, u, y = simulate()
    sig_u = Signal('plant/input', '', ('u1', 'u2'), t, u, 'header', ())
    sig_y = Signal('plant/measurement', '', ('y1', 'y2'), t, y, 'header', ())
    fit = fit_subspace_mimo(align_mimo(sig_u, sig_y), nk=3, normalize=normalize,
                            method=method)
    sub = fit.subspace
    assert sub.order == 2  # from the singular values
    # 4000 samples, SNR about 20 dB per output: poles to 0.005, DC gains to 2 % (achieved
    # 3e-4 and 0.2 %); the innovation variances to 10 %, three standard errors of a
    # variance from 2700 samples (achieved 1.8 %).
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(sub.model.A)), POLES_TRUE,
                               atol=0.005)
    np.testing.assert_allclose(dc_gain(sub.model), DC_TRUE, rtol=0.02)
    np.testing.assert_allclose(np.diag(sub.R), E_STD ** 2, rtol=0.1)
    np.testing.assert_allclose(sub.u0, u.mean(axis=0))
    np.testing.assert_array_equal(sub.model.D, 0.0)  # nk >= 1
    assert fit.identified.model.n == 2 + 2 * 2  # two delay samples of two inputs
    assert fit.scores is not None and [s.name for s in fit.scores] == ['y1', 'y2']
    assert all(s.sim_fit_percent > 95 for s in fit.scores), fit.scores  # 98.3, 97.4
    assert any(s.startswith('normalize: ') for s in fit.steps) == normalize


def test_cli_writes_a_two_by_two_params_file(bag: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'm.yaml'
    assert main(['fit', str(bag), '--model', 'ss', '--input', 'plant/input:u1,u2',
                 '--output', 'plant/measurement:y1,y2', '--order', '2', '--nk', '3',
                 '--normalize', '--out', str(out)]) == 0
    report = capsys.readouterr().out
    assert 'inputs  /plant/input:u1,u2   outputs /plant/measurement:y1,y2' in report
    assert 'model: ss n4sid n=2 nk=3, 2 inputs, 2 outputs' in report
    assert 'step: remove delay: 2 samples (0.2 s)' in report
    assert '  y1: sim RMS' in report and '  y2: sim RMS' in report
    im = read_model_file(out)
    assert im.model.input_names == ('u1', 'u2') and im.model.output_names == ('y1', 'y2')
    assert im.model.n == 2 + 2 * 2  # two delay samples of two inputs
    np.testing.assert_allclose(im.u0, U0, atol=0.05)
    np.testing.assert_allclose(im.y0, Y0 + DC_TRUE @ (im.u0 - U0), atol=1.0)
    np.testing.assert_allclose(dc_gain(im.model), DC_TRUE, rtol=0.02)
    assert main(['fit', str(bag), '--model', 'ss', '--input', 'plant/input',
                 '--output', 'plant/measurement', '--order', '2', '--nk', '3', '--json']) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result['sim_fit_percent']) == {'y1', 'y2'}
    assert set(result['pred_fit_percent']['y2']) == {'1', '5', '10'}
    assert result['order'] == 2 and len(result['u0']) == 2
    assert min(result['sim_fit_percent'].values()) > 80


def test_siso_options_are_refused_with_several_signals(
        bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['fit', str(bag), '--model', 'ss', '--lowpass', '1.0']) == 1
    assert capsys.readouterr().err.strip() == ('sysid: error: --lowpass is for one input and '
                                               'one output; --model ss with several fits '
                                               'without it')
    assert main(['fit', str(bag), '--model', 'arx', '--input', 'plant/input:u1,u2']) == 1
    assert 'only --model ss takes several' in capsys.readouterr().err
