"""
The nodes' --params-file reading under the reader contract (issue 25): a deep, non-UTF-8,
duplicate-key, non-mapping or special file is one line before rcl sees it, never a
traceback, a hang or a silently taken last value.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from estimation_nodes.params import params_files_from_args
from estimation_nodes.runner import _unreadable_params_file
from sysid.errors import ConfigError

GOOD = 'kalman:\n  ros__parameters:\n    Ts: 0.1\n    mode: ekf\n'
BAD = {  # file text -> what the one line says
    '[' * 5000 + ']' * 5000: 'nested more than 64 levels deep',
    'kalman:\n  ros__parameters:\n    Ts: 0.1\n    Ts: 0.2\n': "the key 'Ts' is given twice",
    '- 1\n- 2\n': 'must be a mapping of node sections',
    'kalman:\n  ros__parameters: [1, 2]\n': 'kalman.ros__parameters must be a mapping',
    'kalman: 3\n': 'kalman must be a mapping',
}


def _write(tmp_path: Path, text: str | bytes) -> Path:
    path = tmp_path / 'params.yaml'
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


@pytest.mark.parametrize('text', list(BAD), ids=list(BAD.values()))
def test_a_bad_params_file_is_one_line_before_rcl(tmp_path: Path, text: str) -> None:
    path = _write(tmp_path, text)
    problem = _unreadable_params_file(['kalman', '--ros-args', '--params-file', str(path)])
    assert problem is not None and BAD[text] in problem and str(path) in problem, problem
    assert '\n' not in problem
    with pytest.raises(ConfigError, match=BAD[text].replace('[', r'\[')):
        params_files_from_args(['--params-file', str(path)], '/kalman')


def test_non_utf8_and_fifo_params_files_are_one_line(tmp_path: Path) -> None:
    path = _write(tmp_path, GOOD.encode().replace(b'ekf', b'\xe9kf'))
    problem = _unreadable_params_file(['--params-file', str(path)])
    assert problem is not None and 'is not UTF-8 text' in problem
    fifo = tmp_path / 'fifo.yaml'
    os.mkfifo(fifo)
    problem = _unreadable_params_file(['--params-file', str(fifo)])
    assert problem is not None and 'is a FIFO' in problem
    with pytest.raises(ConfigError, match='is a FIFO'):
        params_files_from_args(['--params-file', str(fifo)], '/kalman')


def test_a_good_params_file_still_applies(tmp_path: Path) -> None:
    path = _write(tmp_path, GOOD + '/**:\n  ros__parameters:\n    Ts: 0.1\n')
    assert _unreadable_params_file(['--params-file', str(path)]) is None
    files = params_files_from_args(['--params-file', str(path)], '/kalman')
    assert files.specific_keys == {'Ts', 'mode'} and files.wildcard_keys == {'Ts'}
