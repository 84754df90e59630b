"""
The toolbox subcommands on a bag of a simulated plant with offsets.

Plant: y = 3 + (q^-1 + 0.5 q^-2) / (1 - 1.5 q^-1 + 0.7 q^-2) (u - 5) + 0.02 e (e white,
seed 0), u = 5 +/- 1 random binary (bits of 0.2 s), dt = 0.1 s, 1500 samples.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import signal as sps

from sysid import read_signal, write_joint_state_bag
from sysid.cli import main
from sysid.io.config import kalman_from_params, load_params, model_from_params
from sysid.io.modelfile import read_model_file
from sysid.sim.excitation import make_excitation

N, DT = 1500, 0.1


@pytest.fixture(scope='module')
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    u = make_excitation('rbs', dt=DT, level=5.0, amplitude=1.0, period=0.2, seed=2).signal(N)
    y = 3.0 + sps.lfilter([0.0, 1.0, 0.5], [1.0, -1.5, 0.7], u[:, 0] - 5.0) + \
        0.02 * np.random.default_rng(0).standard_normal(N)
    t = np.arange(N) * DT
    path = tmp_path_factory.mktemp('toolbox') / 'bag'
    return write_joint_state_bag(path, {'plant/input': (t, ['u'], u),
                                        'plant/measurement': (t, ['y'], y[:, None])})


@pytest.mark.parametrize('model, orders', [
    ('arx', ['--na', '2', '--nb', '2', '--nk', '1']),
    ('armax', ['--na', '2', '--nb', '2', '--nc', '1']),
    ('oe', ['--nb', '2', '--nf', '2']),
    ('bj', ['--nb', '2', '--nc', '1', '--nd', '1', '--nf', '2']),
    ('ss', ['--order', '2']),
    ('arx', []),  # automatic orders
])
def test_fit_json_and_params_file(bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                  model: str, orders: list[str]) -> None:
    out = tmp_path / 'm.yaml'
    assert main(['fit', str(bag), '--model', model, *orders, '--out', str(out),
                 '--json']) == 0
    result = json.loads(capsys.readouterr().out)
    assert {'model', 'sim_rms', 'sim_fit_percent', 'pred_fit_percent'} <= set(result)
    assert set(result['pred_fit_percent']) == {'1', '5', '10'}
    assert result['sim_fit_percent'] > 95.0  # noise std 0.02 against an output std near 2
    im = read_model_file(out)
    assert im.u0[0] == pytest.approx(5.0, abs=0.1) and im.y0[0] == pytest.approx(3.0, abs=0.5)
    # The plant's poles are among the model's (BJ adds those of its noise model D).
    poles = np.linalg.eigvals(im.model.A)
    for pole in np.roots([1.0, -1.5, 0.7]):
        assert np.min(np.abs(poles - pole)) < 0.02, (pole, poles)
    if not orders:
        assert result['orders']['na'] == 2 and len(result['candidates']) == 24


def test_fit_prints_the_candidate_table(bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['fit', str(bag), '--model', 'oe', '--max-order', '2', '--max-nk', '1']) == 0
    text = capsys.readouterr().out
    assert 'order selection (fit; * = chosen):' in text
    assert '* nb=2 nf=2 nk=1' in text
    assert 'validation (500 samples, initial state estimated)' in text


def test_compare_resid_show(bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
                            ) -> None:
    a, b = tmp_path / 'a.yaml', tmp_path / 'b.yaml'
    assert main(['fit', str(bag), '--model', 'oe', '--nb', '2', '--nf', '2', '--out', str(a)]) == 0
    assert main(['fit', str(bag), '--model', 'arx', '--na', '1', '--nb', '1', '--out',
                 str(b)]) == 0
    capsys.readouterr()
    assert main(['compare', str(bag), str(a), str(b), '--json', '--plot',
                 str(tmp_path / 'c.png')]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r['model'] for r in rows] == ['oe nb=2 nf=2 nk=1', 'arx na=1 nb=1 nk=1']
    assert rows[0]['sim_fit_percent'] > rows[1]['sim_fit_percent']
    assert rows[0]['sim_rms'] < 0.05
    assert (tmp_path / 'c.png').stat().st_size > 0
    assert main(['resid', str(bag), str(a), '--plot', str(tmp_path / 'r.png')]) == 0
    text = capsys.readouterr().out
    assert 'residual autocorrelation, lags 1..25' in text and 'input cross-correlation' in text
    assert main(['resid', str(bag), str(b), '--json']) == 0
    bad = json.loads(capsys.readouterr().out)
    assert bad['cross_outside'] > 0  # the first-order ARX leaves input dynamics unexplained
    assert main(['show', str(a), '--step', str(tmp_path / 's.png'), '--bode',
                 str(tmp_path / 'b.png')]) == 0
    text = capsys.readouterr().out
    assert 'DC gain: 7.' in text and 'continuous (d2c' in text
    assert (tmp_path / 'b.png').stat().st_size > 0


def test_excite_writes_csv_and_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / 'u.csv'
    assert main(['excite', '--type', 'multisine', '--dt', '0.1', '--samples', '256',
                 '--period', '25.6', '--harmonics', '1,2,3,4,5', '--out', str(csv)]) == 0
    table = np.loadtxt(csv, delimiter=',', skiprows=1)
    assert table.shape == (256, 2)
    assert main(['excite', '--design-T', '5', '--design-delay', '3', '--dt', '0.1',
                 '--samples', '1000', '--out', str(tmp_path / 'cmd')]) == 0
    text = capsys.readouterr().out
    assert 'PRBS design for T = 5 s, tau = 3 s: 4 bits, clock 46 samples' in text
    sig = read_signal(tmp_path / 'cmd', 'plant/command')
    assert sig.values.shape == (1000, 1)


def test_errors_are_one_line(bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['fit', str(bag), '--model', 'armax', '--na', '2']) == 1
    assert capsys.readouterr().err.strip() == \
        'sysid: error: --model armax needs --nb --nc too (or no orders at all for the ' \
        'automatic choice)'
    assert main(['fit', str(bag), '--model', 'ss', '--method', 'oe']) == 1
    assert 'n4sid, moesp or cva' in capsys.readouterr().err


def test_ss_with_a_long_delay_gives_a_model_the_kalman_node_accepts(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The sample bag: FOPDT T = 5 s, K = 2, tau = 3 s at Ts = 0.1 s (31 samples of delay
    # including the zero-order hold). The delay is found by the ARX search, 30 samples go
    # into delay states and the plant part (D = 0) supplies the last one.
    out = tmp_path / 'ss.yaml'
    bag = Path(__file__).resolve().parents[2] / 'bags' / 'fopdt_prbs'
    assert main(['fit', str(bag), '--model', 'ss', '--max-nk', '40', '--out', str(out),
                 '--json']) == 0
    result = json.loads(capsys.readouterr().out)
    assert result['model'] == 'ss n4sid n=1 nk=31'
    assert result['sim_fit_percent'] > 87.0  # 20 dB SNR: about 88 % is the ceiling
    params = load_params(out, 'kalman')
    model = model_from_params(params)
    assert model.n == 31 and model.is_observable()
    kalman_from_params(params)  # what the node builds: must not refuse the model
    (pole,) = [z for z in np.linalg.eigvals(model.A) if abs(z) > 0.5]
    assert pole.real == pytest.approx(np.exp(-0.1 / 5.0), abs=0.002)


def test_fopdt_json_and_refused_linear_options(capsys: pytest.CaptureFixture[str]) -> None:
    bag = Path(__file__).resolve().parents[2] / 'bags' / 'fopdt_prbs'
    assert main(['fit', str(bag), '--json']) == 0
    result = json.loads(capsys.readouterr().out)
    assert {'model', 'sim_rms', 'sim_fit_percent', 'pred_fit_percent', 'T', 'K', 'tau'} \
        <= set(result)
    assert result['T'] == pytest.approx(5.0, rel=0.02)  # true T = 5 s, K = 2, tau = 3 s
    assert result['sim_fit_percent'] > 87.0
    assert main(['fit', str(bag), '--na', '2']) == 1
    assert capsys.readouterr().err.strip() == \
        'sysid: error: --na is an option of --model arx|armax|oe|bj|ss, not of --model fopdt'
