"""
``sysid`` options and conversions given bad values (issue 25, items 4, 10, 14 and 15's
command-line cases): one line ``sysid: error: ...`` and exit 1 before the work starts,
never a traceback, a hang, a huge allocation or a silently wrong answer.
"""
from __future__ import annotations

from pathlib import Path
import re

import numpy as np
import pytest
from test_cli_fit import make_bag

from sysid.bag.writing import BagWriter, write_joint_state_bag
from sysid.cli import main
from sysid.cli.budget import check_work, memory_limit
from sysid.cli.options import Range
from sysid.datafiles.channels import Channel, DataFile
from sysid.datafiles.convert import file_to_bag, JOINT_STATE, ros_topic_problem
from sysid.errors import ConfigError, DataFileError
from sysid.io.modelfile import write_model_file
from sysid.models.statespace import LinearModel
from sysid.models.tanks import tank_model
from sysid.sim.excitation import make_excitation
from sysid.sim.nonlinear import simulate_nonlinear
from sysid.timebase import to_stamp

DT = 0.1


@pytest.fixture(scope='module')
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    u = make_excitation('prbs', dt=DT, period=1.5, seed=1).signal(600)
    return make_bag(tmp_path_factory.mktemp('bags') / 'prbs', u)


@pytest.fixture(scope='module')
def tank_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    params = {'dt': 2.0, 'area': 1.0, 'k_pump': 0.01, 'k_valve': 0.025, 'substeps': 2}
    u = make_excitation('prbs', dt=2.0, level=1.6, amplitude=0.9, period=40.0,
                        seed=8).signal(300)[:, 0]
    y = simulate_nonlinear(tank_model(params), u, np.zeros((1, 1)), [[1e-4]], x0=[0.2],
                           seed=3).y
    t = np.arange(u.size) * 2.0
    return write_joint_state_bag(tmp_path_factory.mktemp('bags') / 'tank',
                                 {'/plant/input': (t, ['pump'], u.reshape(-1, 1)),
                                  '/plant/measurement': (t, ['level'], y)})


def diagonal_model(path: Path, states: int, dt: float = DT) -> Path:
    """A stable model file of ``states`` first-order modes (poles 0.1 .. 0.9)."""
    rng = np.random.default_rng(0)
    model = LinearModel.from_matrices(np.diag(rng.uniform(0.1, 0.9, states)),
                                      np.ones((states, 1)), np.ones((1, states)) / states,
                                      np.zeros((1, 1)), dt=dt, input_names=['u'],
                                      output_names=['y'])
    return write_model_file(path, model, np.eye(states) * 1e-3, np.eye(1) * 1e-2,
                            u0=np.zeros(1), y0=np.zeros(1), K=np.zeros((states, 1)),
                            S=np.zeros((states, 1)), info={'label': f'n{states}'},
                            header=['test model'])


def one_error(capsys: pytest.CaptureFixture[str], argv: list[str], expected: str) -> str:
    assert main(argv) == 1
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if not line.startswith('  [')]
    assert len(errors) == 1 and errors[0].startswith('sysid: error: '), err
    assert expected in errors[0], errors[0]
    return errors[0]


# Item 14: every option range-checked before work starts.

@pytest.mark.parametrize(('options', 'expected'), [
    (['--model', 'ss', '--horizon', '0'], '--horizon must be an integer >= 1'),
    (['--model', 'arx', '--lowpass', 'nan'], '--lowpass must be a finite number'),
    (['--model', 'arx', '--lowpass', '1e-9'], 'below 1/(record length)'),
    (['--model', 'arx', '--clip-outliers', '0'], '--clip-outliers must be a finite number > 0'),
    (['--model', 'arx', '--clip-outliers', '-1'], '--clip-outliers must be a finite number > 0'),
    (['--model', 'arx', '--downsample', '0'], '--downsample must be an integer >= 1'),
    (['--validation-fraction', 'inf'], '--validation-fraction must be a finite number'),
    (['--validation-fraction', '1'], '--validation-fraction must be a finite number >= 0 '),
    (['--jobs', '0'], '--jobs must be an integer >= 1'),
    (['--model', 'arx', '--na', '-1', '--nb', '1'], '--na must be an integer >= 0'),
    (['--model', 'arx', '--na', str(10**400), '--nb', '1'], '--na must be an integer'),
])
def test_fit_options_out_of_range_are_one_line(bag: Path, capsys: pytest.CaptureFixture[str],
                                               options: list[str], expected: str) -> None:
    one_error(capsys, ['fit', str(bag), *options], expected)


@pytest.mark.parametrize(('param', 'expected'), [
    ('k_pump=1e308', 'not finite'),
    ('substeps=1e9', '--param substeps must be a whole number in [1, 1000]'),
    ('substeps=2.5', '--param substeps must be a whole number in [1, 1000]'),
    ('k_valve=inf', '--param k_valve must be a finite number'),
])
def test_greybox_parameters_are_checked(tank_bag: Path, capsys: pytest.CaptureFixture[str],
                                        param: str, expected: str) -> None:
    one_error(capsys, ['fit', str(tank_bag), '--model', 'tank', '--param', param], expected)


def test_show_pade_and_state_count_are_bounded(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    small = diagonal_model(tmp_path / 'small.yaml', 2)
    one_error(capsys, ['show', str(small), '--pade', '1000'],
              '--pade must be an integer >= 1 and <= 20')
    one_error(capsys, ['show', str(diagonal_model(tmp_path / 'big.yaml', 100)), '--bode',
                       str(tmp_path / 'b.png')], 'sysid show handles models of at most')


@pytest.mark.parametrize(('options', 'expected'), [
    (['--samples', str(10**12)], 'would need about'),  # 7 TiB of sample indices before
    (['--samples', '0'], '--samples must be an integer >= 1'),
    (['--dt', 'nan'], '--dt must be a finite number'),
    (['--level', '1e308', '--amplitude', '1e308'], 'not finite'),
    (['--bits', '99'], '--bits must be an integer >= 2 and <= 24'),
    (['--topic', 'plant/1x', '--out', 'BAG'], 'not a valid ROS topic name'),
])
def test_excite_options_are_checked(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                    options: list[str], expected: str) -> None:
    options = [str(tmp_path / 'out') if o == 'BAG' else o for o in options]
    argv = ['excite', '--dt', '0.1', '--samples', '10', '--out', str(tmp_path / 'u.csv')]
    one_error(capsys, [*argv, *options], expected)
    assert not (tmp_path / 'u.csv').exists() and not (tmp_path / 'out').exists()


def test_the_budget_refuses_memory_and_days() -> None:
    check_work('small', 1e6, 1.0, 'fine')
    with pytest.raises(ConfigError, match='more than the'):
        check_work('huge', 2.0 * memory_limit() + 1, 1.0, 'make it smaller')
    with pytest.raises(ConfigError, match='would run for about 2 days'):
        check_work('long', 1e6, 2 * 86_400.0, 'make it shorter')


def test_a_range_names_its_bounds() -> None:
    assert Range(0.0, low_open=True).problem(0.0) == 'must be a finite number > 0'
    assert Range(1, 20, integer=True).problem(21) == 'must be an integer >= 1 and <= 20'
    assert Range().problem(float('nan')) == 'must be a finite number'
    assert Range(0.0, 1.0).problem(0.5) is None


# Item 4: compare and resid use the model's Ts.

def test_compare_and_resid_resample_to_the_models_ts(bag: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / 'arx2.yaml'
    assert main(['fit', str(bag), '--model', 'arx', '--na', '1', '--nb', '1', '--nk', '15',
                 '--downsample', '2', '--out', str(model)]) == 0
    capsys.readouterr()
    assert main(['compare', str(bag), str(model)]) == 0
    out = capsys.readouterr().out
    assert 'Ts = 0.2 s is 2 x the data' in out, out
    fit = float(re.search(r'arx na=1 nb=1 nk=15\s+\S+\s+(\S+)', out)[1])  # type: ignore[index]
    assert fit > 50.0, out  # 61.9 % here; -67.1 % when the 0.2 s model ran on 0.1 s samples
    assert main(['resid', str(bag), str(model)]) == 0
    assert 'Ts = 0.2 s is 2 x the data' in capsys.readouterr().out


def test_a_model_ts_that_is_no_multiple_of_the_data_is_refused(
        bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for dt, words in ((0.15, 'not a whole multiple'), (0.05, 'shorter than')):
        model = diagonal_model(tmp_path / f'm{dt}.yaml', 1, dt=dt)
        one_error(capsys, ['compare', str(bag), str(model)], words)
        one_error(capsys, ['resid', str(bag), str(model)], words)


# Item 10: convert.

def _csv(tmp_path: Path) -> Path:
    path = tmp_path / 'data.csv'
    path.write_text('t,a,b\n0,1,2\n0.1,2,3\n0.2,3,4\n')
    return path


def test_convert_refuses_a_topic_given_twice(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    one_error(capsys, ['convert', str(_csv(tmp_path)), '--out', str(tmp_path / 'bag'),
                       '--topic', 'p:a', '--topic', '/p:b'], 'topic /p is given twice')
    assert not (tmp_path / 'bag').exists()


@pytest.mark.parametrize('topic', ['1bad', 'p/2', 'a b', 'p//q', 'p/', 'é', 'a-b'])
def test_convert_refuses_invalid_ros_topic_names(tmp_path: Path, topic: str,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    one_error(capsys, ['convert', str(_csv(tmp_path)), '--out', str(tmp_path / 'bag'),
                       '--topic', f'{topic}:a'], 'not a valid ROS topic name')


def test_ros_topic_rule() -> None:
    # The rule of rmw_validate_full_topic_name (checked against rclpy by hand).
    for good in ('/a', '/a/b', 'plant/input', '/_a', '/a__b', '/a/_1', '/a_'):
        assert ros_topic_problem(good) is None, good
    for bad in ('/1a', '/a//b', '/a/', '/a b', '/{x}', '/a.b', '/' + 'a' * 300, '/', ''):
        assert ros_topic_problem(bad) is not None, bad


def test_convert_refuses_complex_channels(tmp_path: Path) -> None:
    # The .mat reader leaves complex variables out; a reader that keeps them (or a caller
    # of the API) must not have their imaginary part cut off with a ComplexWarning.
    t = np.arange(10, dtype=np.float64) * 0.1
    data = DataFile(tmp_path / 'c.mat', 'mat', (Channel('x', 'c', '', t, t + 1j * t),
                                                Channel('y', 'c', '', t, t)))
    with pytest.raises(DataFileError, match="channel 'x' .* holds complex numbers"):
        file_to_bag(data, tmp_path / 'bag')
    assert not (tmp_path / 'bag').exists()


def _unnamed_bag(path: Path) -> Path:
    writer = BagWriter(path, 'mcap')
    store = writer.typestore
    joint_state = store.types[JOINT_STATE]
    header, stamp = store.types['std_msgs/msg/Header'], store.types['builtin_interfaces/msg/Time']
    writer.add_topic('/raw', JOINT_STATE)
    for i in range(5):
        sec, nanosec = to_stamp(i * 100_000_000)
        msg = joint_state(header=header(stamp=stamp(sec=sec, nanosec=nanosec), frame_id=''),
                          name=[], position=np.array([1.0, 2.0]) + i, velocity=np.zeros(0),
                          effort=np.zeros(0))
        writer.write('/raw', i * 100_000_000, bytes(store.serialize_cdr(msg, JOINT_STATE)))
    writer.close()
    return path


@pytest.mark.parametrize('suffix', ['.csv', '.mat'])
def test_convert_refuses_unnamed_joint_states(tmp_path: Path, suffix: str,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    bag = _unnamed_bag(tmp_path / 'unnamed')
    one_error(capsys, ['convert', str(bag), '--out', str(tmp_path / f'out{suffix}')],
              'topic /raw of bag')
    assert not (tmp_path / f'out{suffix}').exists()
