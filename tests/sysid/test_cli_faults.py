"""
``sysid`` given bad input: one line ``sysid: error: ...`` and exit 1, or a warning, never a
traceback or a silent wrong answer (issue 8).

The bags are written with sysid's own writer; the installed ``sysid`` command line is run
as a subprocess where the exit code or the pipe matter (broken pipe, another user).
"""
from __future__ import annotations

import os
from pathlib import Path
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from test_cli_fit import make_bag
import yaml

from sysid.bag.writing import write_joint_state_bag
from sysid.cli import main
from sysid.io.config import kalman_from_params, load_params
from sysid.models.fopdt import first_order_plus_dead_time
from sysid.sim.excitation import make_excitation
from sysid.sim.plant import simulate

from support import REPO

DT = 0.1


@pytest.fixture(scope='module')
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    u = make_excitation('prbs', dt=DT, period=1.5, seed=1).signal(1500)
    return make_bag(tmp_path_factory.mktemp('bags') / 'prbs', u)


def _one_error(capsys: pytest.CaptureFixture[str], argv: list[str], expected: str) -> str:
    assert main(argv) == 1
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if not line.startswith('  [')]
    assert len(errors) == 1 and errors[0].startswith('sysid: error: '), err
    assert expected in errors[0], errors[0]
    return errors[0]


@pytest.mark.parametrize(('options', 'expected'), [
    (['--max-delay', '1e300'], 'record at least 4.5e+301 samples'),
    (['--tau', '1e300'], 'cannot support a delay of 1e+300 s'),
    (['--max-delay', '1e20'], 'cannot support delays up to 1e+20 s'),
    (['--max-delay', '0'], 'max_delay must be at least one sample period'),
    (['--max-delay', 'nan'], 'max_delay must be at least one sample period'),
    (['--tau', '-1'], 'tau must be a non-negative delay'),
    (['--dt', '1.0'], 'dt = 1 s disagrees with the stamps'),
    (['--dt', '0.01'], 'dt = 0.01 s disagrees with the stamps'),
    (['--plot', 'fit.txt'], '--plot writes a PNG image'),
    (['--segment', '2'], 'segment must be 1: the recording holds one run'),
])
def test_bad_options_are_one_line(bag: Path, capsys: pytest.CaptureFixture[str],
                                  options: list[str], expected: str) -> None:
    _one_error(capsys, ['fit', str(bag), *options], expected)


def test_outputs_may_not_overwrite_the_input(bag: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    mcap = next(bag.glob('*.mcap'))
    before = mcap.read_bytes()
    _one_error(capsys, ['fit', str(bag), '--plot', str(bag / 'x.png')], 'would overwrite')
    _one_error(capsys, ['fit', str(bag), '--out', str(mcap)], 'would overwrite the input bag')
    assert mcap.read_bytes() == before


def test_a_1e300_sample_is_dropped_and_counted(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 8: one 1e300 sample overflowed x_scale."""
    u = make_excitation('prbs', dt=DT, period=1.5, seed=1).signal(1500)
    model = first_order_plus_dead_time(5.0, 2.0, 3.0, DT)
    y = simulate(model, u, [[0.0]], [[0.01]], seed=1).y
    y[700] = 1e300
    t = np.arange(u.size) * DT
    path = write_joint_state_bag(tmp_path / 'big', {'/plant/input': (t, ['u'], u),
                                                    '/plant/measurement': (t, ['y'], y)})
    assert main(['fit', str(path)]) == 0
    out = capsys.readouterr().out
    assert 'dropped 1 /plant/measurement sample(s) with NaN or beyond 1e100' in out


def test_metadata_with_wrong_types_is_one_line(bag: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    broken = tmp_path / 'broken'
    shutil.copytree(bag, broken)
    meta = yaml.safe_load((broken / 'metadata.yaml').read_text())
    meta['rosbag2_bagfile_information']['relative_file_paths'] = 5
    (broken / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    for command in ('info', 'fit'):
        _one_error(capsys, [command, str(broken)], 'relative_file_paths must be a list')


def _cli(*args: str, user: bool = False) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, '-m', 'sysid', *args]
    if user:  # run as nobody: root reads every file, so PermissionError needs another user
        cmd = ['setpriv', '--reuid=65534', '--regid=65534', '--clear-groups', *cmd]
    env = dict(os.environ, PYTHONPATH=str(REPO))  # this checkout's sysid, installed or not
    if user:
        env.update(HOME='/tmp', MPLCONFIGDIR='/tmp')
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)


@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which('setpriv'),
                    reason='needs root and setpriv to run as another user')
def test_unreadable_files_and_folders_are_one_line(bag: Path, tmp_path: Path) -> None:
    """Issue 8: PermissionError on an unreadable file or folder gave a traceback."""
    tmp_path.chmod(0o755)
    closed = tmp_path / 'closed'
    shutil.copytree(bag, closed)
    (closed / 'metadata.yaml').chmod(0o600)
    mcap = next(closed.glob('*.mcap'))
    mcap.chmod(0o600)
    for target in (closed, mcap):
        done = _cli('info', str(target), user=True)
        assert done.returncode == 1, done.stderr
        assert done.stderr.startswith('sysid: error: ') and done.stderr.count('\n') == 1, \
            done.stderr
        assert 'Permission denied' in done.stderr
    closed.chmod(0o700)
    done = _cli('fit', str(closed), user=True)
    assert done.returncode == 1 and 'Traceback' not in done.stderr, done.stderr


def test_a_broken_pipe_exits_quietly(bag: Path) -> None:
    """Issue 8: ``sysid info BAG | head -1`` raised BrokenPipeError."""
    done = subprocess.run(['bash', '-c', f'{sys.executable} -m sysid info {bag} 2>err.txt | '
                           'head -c 1 >/dev/null; echo ${PIPESTATUS[0]}; cat err.txt'],
                          capture_output=True, text=True, timeout=120, cwd=bag.parent,
                          env=dict(os.environ, PYTHONPATH=str(REPO)))
    lines = done.stdout.splitlines()
    assert lines[0] in ('0', '141'), done.stdout
    assert 'Traceback' not in done.stdout and 'Error' not in done.stdout, done.stdout


def _two_runs(path: Path, first: int, second: int, jitter: float = 0.0) -> Path:
    """A bag holding two runs of the FOPDT plant whose stamps both start at 0."""
    model = first_order_plus_dead_time(5.0, 2.0, 3.0, DT)
    rng = np.random.default_rng(3)
    ts, us, ys = [], [], []
    for n, seed in ((first, 1), (second, 2)):
        u = make_excitation('prbs', dt=DT, period=1.5, seed=seed).signal(n)
        y = simulate(model, u, [[1e-4]], [[0.01]], seed=seed).y
        t = np.arange(n) * DT + 10.0 + jitter * DT * rng.uniform(-1, 1, n)
        ts.append(t)
        us.append(u.reshape(-1))
        ys.append(y.reshape(-1))
    # write each run's messages in order, the second after the first (a restarted plant)
    from sysid.bag.writing import BagWriter  # noqa: PLC0415 - only this helper needs it
    writer = BagWriter(path)
    joint = writer.typestore.types['sensor_msgs/msg/JointState']
    header = writer.typestore.types['std_msgs/msg/Header']
    stamp = writer.typestore.types['builtin_interfaces/msg/Time']
    for topic in ('/plant/input', '/plant/measurement'):
        writer.add_topic(topic, 'sensor_msgs/msg/JointState')
    log = 0
    for t, u, y in zip(ts, us, ys):
        for k in range(t.size):
            ns = int(round(t[k] * 1e9))
            for topic, name, value in (('/plant/input', 'u', u[k]),
                                       ('/plant/measurement', 'y', y[k])):
                msg = joint(header=header(stamp=stamp(sec=ns // 10**9, nanosec=ns % 10**9),
                                          frame_id=''), name=[name],
                            position=np.array([float(value)]), velocity=np.zeros(0),
                            effort=np.zeros(0))
                log += 1000
                writer.write(topic, log, bytes(writer.typestore.serialize_cdr(
                    msg, 'sensor_msgs/msg/JointState')))
    writer.close()
    return path


def test_a_restarted_recording_is_split_and_the_longest_run_fitted(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 8: two runs starting again at 0 were sorted and interleaved (T = 0.96)."""
    path = _two_runs(tmp_path / 'two', 600, 1500)
    assert main(['fit', str(path)]) == 0
    out = capsys.readouterr().out
    assert 'the recording restarted 1 time(s)' in out
    assert '1: 600 samples from t = 10 s, 2: 1500 samples from t = 10 s' in out
    assert 'fitted segment 2 (the longest' in out
    assert '1500 samples, dt = 0.1 s' in out and 'sorted' not in out
    t_value = float(out.split('T [s]')[1].split()[0])
    assert abs(t_value - 5.0) < 0.3  # was 0.96
    assert main(['fit', str(path), '--segment', '1']) == 0
    assert 'fitted segment 1 (as asked)' in capsys.readouterr().out
    _one_error(capsys, ['fit', str(path), '--segment', '3'], 'segment must be between 1 and 2')


def test_jitter_of_30_percent_is_not_a_gap(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 8: stamp jitter of +-30 % of dt was taken for gaps and most data discarded."""
    path = _two_runs(tmp_path / 'jitter', 0, 1500, jitter=0.3)
    assert main(['fit', str(path)]) == 0
    out = capsys.readouterr().out
    assert re.search(r'1500 samples, dt = 0.09999\d* s, [\d.]+ s, 0 gap\(s\)', out), out


def test_an_unrelated_output_is_refused_for_out_unless_forced(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 8: y unrelated to u gave T = 0.03 with an interval spanning 0, and --out wrote it."""
    u = make_excitation('prbs', dt=DT, period=1.5, seed=1).signal(1500)
    y = np.random.default_rng(7).normal(0.0, 1.0, u.size)
    t = np.arange(u.size) * DT
    path = write_joint_state_bag(tmp_path / 'noise', {'/plant/input': (t, ['u'], u),
                                                      '/plant/measurement': (t, ['y'], y)})
    out_yaml = tmp_path / 'model.yaml'
    line = _one_error(capsys, ['fit', str(path), '--out', str(out_yaml)], 'not writing')
    assert 'is not significant' in line or 'not better than the mean' in line
    assert not out_yaml.exists()
    assert main(['fit', str(path), '--out', str(out_yaml), '--force']) == 0
    assert 'warning: ' in capsys.readouterr().out and out_yaml.exists()


def test_every_params_file_fit_writes_loads_in_the_kalman_filter(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 8: fits with tau slightly above whole samples were refused as unobservable."""
    for tau in (3.001, 2.95, 0.04):
        model = first_order_plus_dead_time(5.0, 2.0, tau, DT)
        u = make_excitation('prbs', dt=DT, period=1.5, seed=1).signal(1500)
        y = simulate(model, u, [[1e-4]], [[0.01]], seed=1).y
        t = np.arange(u.size) * DT
        path = write_joint_state_bag(tmp_path / f'tau{tau}', {
            '/plant/input': (t, ['u'], u), '/plant/measurement': (t, ['y'], y)})
        out = tmp_path / f'tau{tau}.yaml'
        assert main(['fit', str(path), '--out', str(out)]) == 0
        kalman_from_params(load_params(out, 'kalman'))
    capsys.readouterr()
