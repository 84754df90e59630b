"""
Faults of model files and params files (issue 25, item 13): each is one SysidError line
naming the file and the key, never a traceback, a hang or a silently wrong model.

Model files are read by ``sysid show/compare/resid`` (:func:`sysid.io.modelfile.read_model_file`),
params files by :func:`sysid.io.config.load_params` (and, for the nodes, by the reader contract
of :mod:`sysid.userfiles` too).
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sysid.bag.writing import write_joint_state_bag
from sysid.cli import main
from sysid.errors import ConfigError, SysidError
from sysid.io.config import kalman_from_params, load_params
from sysid.io.modelfile import read_model_file
from sysid.models.fopdt import first_order_plus_dead_time
from sysid.sim.excitation import make_excitation
from sysid.sim.plant import simulate

from support import within

DT = 0.1




@pytest.fixture(scope='module')
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A small bag and the model files ``sysid fit --out`` writes from it (fopdt, ss)."""
    folder = tmp_path_factory.mktemp('models')
    u = make_excitation('prbs', dt=DT, period=1.5, seed=1).signal(400)
    y = simulate(first_order_plus_dead_time(5.0, 2.0, 0.3, DT), u, [[0.0]], [[1e-4]],
                 seed=1).y
    t = np.arange(len(u)) * DT
    bag = write_joint_state_bag(folder / 'bag', {
        '/plant/input': (t, ['u'], u.reshape(-1, 1)), '/plant/measurement': (t, ['y'], y)})
    out = {'bag': bag}
    for kind, order in (('fopdt', []), ('ss', ['--order', '1'])):  # ss: 1 + 3 delay states
        out[kind] = folder / f'{kind}.yaml'
        assert main(['fit', str(bag), '--model', kind, *order, '--out', str(out[kind])]) == 0
    return out


def _edit(source: Path, target: Path, old: str, new: str) -> Path:
    text = source.read_text()
    assert old in text, old
    target.write_text(text.replace(old, new))
    return target


def _refused(path: Path, *parts: str) -> str:
    with within(10.0), pytest.raises(SysidError) as err:
        read_model_file(path)
    message = str(err.value)
    assert '\n' not in message, message
    for part in parts:
        assert part in message, message
    return message


FOPDT_EDITS = [  # (old text, new text, what the one line must say)
    ('      T: 4.9', '      T: 9.0\n      T: 4.9', "the key 'T' is given twice"),
    ('T: 4.9', 'T: 1.0e-300 #', 'model.T'),
    ('T: 4.9', 'T: 1.0e300 #', 'model.T'),
    ('K: 2.0', 'K: 1.0e300 #', 'model.K'),
    ('T: 4.9', f'T: {10**400} #', 'model.T must be a finite number; got an integer of 401'),
    ('noise:\n      Q: [', f'noise:\n      Q: [{10**400}, ', 'noise.Q must be a list of finite'),
    ('tau: 0.', 'tau: 1.0e300 #', 'at most 5000 are supported'),
    ('noise:\n      Q: [', 'noise:\n      Q: [1.0e300] #',
     'noise.Q has a standard deviation of 1e+150'),
    ('ros__parameters:', 'ros__parameters:\n    \x00', 'special characters are not allowed'),
    ('Ts: 0.1', 'Ts: 1.0e-300', 'Ts'),
    ('Ts: 0.1', 'Ts: 1.0e300', 'Ts'),
    ('ros__parameters:', 'ros__parameters: [1, 2]\n  unused:',
     'ros__parameters must be a mapping'),
]


@pytest.mark.parametrize(('old', 'new', 'says'), FOPDT_EDITS, ids=[e[2] + ' ' + e[1][:12]
                                                                    for e in FOPDT_EDITS])
def test_bad_fopdt_model_files_are_one_line(files: dict[str, Path], tmp_path: Path, old: str,
                                            new: str, says: str) -> None:
    text = files['fopdt'].read_text()
    assert old in text
    path = tmp_path / 'bad.yaml'
    path.write_text(text.replace(old, new))
    _refused(path, str(path), says)


SS_K = 'K: [-'
SS_EDITS = [
    (SS_K, 'K: [1.0, 2.0] #', 'sysid.K must have 4 entries'),
    (SS_K, 'K: "abc" #', 'sysid.K must be a list of numbers'),
    (SS_K, 'K: [.nan, 0.0, 0.0, 0.0] #', 'sysid.K has non-finite entries'),
    (SS_K, 'K: [1.0e300, 0.0, 0.0, 0.0] #', 'sysid.K has an entry of magnitude 1e+300'),
    ('sysid:\n  ros__parameters:', 'sysid:\n  ros__parameters: [1]\n  x:',
     'sysid.ros__parameters must be a mapping'),
]


@pytest.mark.parametrize(('old', 'new', 'says'), SS_EDITS, ids=[e[2] for e in SS_EDITS])
def test_bad_state_space_model_files_are_one_line(files: dict[str, Path], tmp_path: Path,
                                                  old: str, new: str, says: str) -> None:
    text = files['ss'].read_text()
    index = text.index(old)
    line_end = text.index('\n', index + len(old))  # the rest of the line goes
    path = tmp_path / 'bad.yaml'
    path.write_text(text[:index] + new + text[line_end:])
    _refused(path, str(path), says)


def test_deep_non_utf8_and_special_files_are_one_line(files: dict[str, Path],
                                                      tmp_path: Path) -> None:
    deep = tmp_path / 'deep.yaml'
    deep.write_text('[' * 5000 + ']' * 5000)
    _refused(deep, 'nested more than 64 levels deep')
    deep_map = tmp_path / 'deep_map.yaml'
    deep_map.write_text('a:\n' + ''.join(' ' * (i + 1) + f'k{i}:\n' for i in range(3000)))
    _refused(deep_map, 'nested more than 64 levels deep')
    latin = tmp_path / 'latin1.yaml'
    latin.write_bytes(files['fopdt'].read_bytes().replace(b'"u"', b'"\xe4"'))
    _refused(latin, 'is not UTF-8 text')
    fifo = tmp_path / 'fifo.yaml'
    os.mkfifo(fifo)
    _refused(fifo, 'is a FIFO')


def test_params_files_keep_the_reader_contract(files: dict[str, Path], tmp_path: Path) -> None:
    cases = {'deep.yaml': '[' * 5000 + ']' * 5000, 'list.yaml': '- 1\n- 2\n',
             'section.yaml': 'kalman:\n  ros__parameters: [1, 2]\n',
             'dup.yaml': files['fopdt'].read_text().replace('      T: 4.9',
                                                            '      T: 9.0\n      T: 4.9')}
    says = {'deep.yaml': 'nested more than 64', 'list.yaml': 'must be a mapping of node',
            'section.yaml': 'kalman.ros__parameters must be a mapping',
            'dup.yaml': "the key 'T' is given twice"}
    for name, text in cases.items():
        path = tmp_path / name
        path.write_text(text)
        with within(10.0), pytest.raises(ConfigError, match=says[name]) as err:
            load_params(path, 'kalman')
        assert str(path) in str(err.value) and '\n' not in str(err.value)
    os.mkfifo(tmp_path / 'fifo.yaml')
    with within(10.0), pytest.raises(ConfigError, match='is a FIFO'):
        load_params(tmp_path / 'fifo.yaml', 'kalman')


def test_the_kalman_params_path_refuses_unusable_fopdt_values() -> None:
    base = {'Ts': 0.1, 'model.type': 'fopdt', 'model.T': 5.0, 'model.K': 2.0,
            'model.tau': 0.0, 'noise.Q': [1e-4], 'noise.R': [1e-2]}
    assert kalman_from_params(base).model.n == 1
    for change, says in (({'model.T': 1e-300}, 'model.T'), ({'model.K': 1e300}, 'model.K'),
                         ({'Ts': 1e-300}, 'Ts'), ({'model.T': 1e300}, 'model.T'),
                         ({'model.T': 1e-60, 'model.K': 1e60}, None)):
        params = {**base, **change}
        if says is None:  # a fast plant with a moderate DC gain K*T is a valid model
            assert kalman_from_params(params).model.B[0, 0] == pytest.approx(1.0)
            continue
        with pytest.raises(ConfigError, match=says):
            kalman_from_params(params)


def test_the_written_model_files_still_read(files: dict[str, Path]) -> None:
    assert read_model_file(files['fopdt']).model.n == 4
    assert read_model_file(files['ss']).K.shape == (4, 1)


def test_show_and_compare_take_a_feedthrough_beside_a_delay(
        files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # y = x + u: the output follows the input at once, so the model has no pure delay to split
    path = _edit(files['ss'], tmp_path / 'feedthrough.yaml', 'D: [0.0]', 'D: [1.0]')
    assert main(['show', str(path)]) == 0, capsys.readouterr().err
    assert '  delay:' not in capsys.readouterr().out


@pytest.mark.parametrize('ragged', ['[[1.0, 2.0], [3.0]]', '[[1.0], 2.0]'])
def test_a_ragged_matrix_is_one_line(files: dict[str, Path], tmp_path: Path,
                                     ragged: str) -> None:
    for name in ('D', 'A'):
        lines = files['ss'].read_text().splitlines()
        path = tmp_path / f'ragged_{name}.yaml'
        path.write_text('\n'.join(f'      {name}: {ragged}' if line.startswith(f'      {name}: ')
                                  else line for line in lines))  # both node sections
        _refused(path, f'model.{name} must be a list of numbers')


def test_show_takes_any_signal_name(files: dict[str, Path], tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    path = _edit(files['fopdt'], tmp_path / 'dotted.yaml', 'input_names: ["u"]',
                 'input_names: ["plant.u"]')
    assert main(['show', str(path)]) == 0, capsys.readouterr().err


@pytest.mark.parametrize('pole', ['1.5', '3.0', '1000.0'])
def test_compare_refuses_an_unstable_model_in_one_line(
        files: dict[str, Path], tmp_path: Path, pole: str,
        capsys: pytest.CaptureFixture[str]) -> None:
    text = files['ss'].read_text()
    first = text.index('A: [') + len('A: [')
    path = tmp_path / 'unstable.yaml'
    path.write_text(text.replace(text[first:text.index(',', first)], pole))
    assert main(['compare', str(files['bag']), str(path)]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('sysid: error: '), err
    assert 'unstable' in err and f'{float(pole):g}' in err, err
    assert main(['show', str(path)]) == 0  # its poles are shown


@pytest.mark.parametrize('ts', ['100.0', '1.0e9'])
def test_compare_refuses_a_model_ts_that_leaves_too_few_samples(
        files: dict[str, Path], tmp_path: Path, ts: str,
        capsys: pytest.CaptureFixture[str]) -> None:
    path = _edit(files['fopdt'], tmp_path / 'slow.yaml', 'Ts: 0.1', f'Ts: {ts}')
    assert main(['compare', str(files['bag']), str(path)]) == 1  # was a nan table / LinAlgError
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'samples' in err and f'{float(ts):g}' in err, err


@pytest.mark.parametrize(('names', 'values', 'says'), [
    (0, [1.0], 'model.parameter_names must be a list of names'),
    (['area', 3], [1.0, 2.0], 'model.parameter_names must be a list of names'),
    (['area'], 1.0, 'model.parameter_values must be a list of numbers'),
    (['area'], [10**400], r'model.parameter_values\[0\] \(area\) must be a finite number')])
def test_nonlinear_parameter_lists_are_checked(names: Any, values: Any, says: str) -> None:
    from sysid.io.nonlinear import plant_model_from_params
    params = {'Ts': 1.0, 'model.type': 'tank', 'model.parameter_names': names,
              'model.parameter_values': values}
    with pytest.raises(ConfigError, match=says):
        plant_model_from_params(params)
