"""
Model-file and user-model cases that once failed (issue 25, items 11 and 13, and what the
YAML fuzz suite found).

Each writes a small hand-made model file (and a CSV record for ``compare``) and runs ``sysid
show`` or ``sysid compare`` on it; before the fixes each was a traceback (RecursionError,
UnicodeDecodeError, ValueError, OverflowError, LinAlgError, AttributeError), a hang (a FIFO),
or a silently wrong answer (a key given twice took the last value; T = 1e-300 or 1e300 and
K = 1e300 gave a degenerate model or an inf table; an unstable model printed a fit of
-1e55 %; a model Ts 1000 times the data's printed NaN). The entry-point cases imported any
``module:function`` (``this:d`` printed the Zen of Python); now each is one line.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

from corpus import Case
import numpy as np

FOPDT = {'Ts': '0.1', 'T': '5.0', 'K': '2.0', 'tau': '0.3', 'Q': '[1.0e-06]'}
SS = {'A': '[0.9, 1.0, 0.0, 0.0]', 'D': '[0.0]', 'names': '["u"]', 'K': '[0.5, 0.0]'}
IO = ['--input', 'u', '--output', 'y']


def fopdt_text(**change: str) -> str:
    """A fopdt model file as ``sysid fit --out`` writes it, with fields changed."""
    v = {**FOPDT, **change}
    return ('kalman:\n  ros__parameters:\n'
            f'    Ts: {v["Ts"]}\n    model:\n      type: fopdt\n'
            f'      T: {v["T"]}\n      K: {v["K"]}\n      tau: {v["tau"]}\n'
            '      input_names: ["u"]\n      output_names: ["y"]\n'
            f'    noise:\n      Q: {v["Q"]}\n      R: [1.0e-04]\n')


def ss_text(**change: str) -> str:
    """A two-state model (one delay of the input) with a sysid section, fields changed."""
    v = {**SS, **change}
    return ('kalman:\n  ros__parameters:\n    Ts: 0.1\n    model:\n      type: state_space\n'
            f'      continuous: false\n      A: {v["A"]}\n      B: [0.0, 1.0]\n'
            f'      C: [0.5, 0.0]\n      D: {v["D"]}\n      input_names: {v["names"]}\n'
            '      output_names: ["y"]\n'
            '    noise:\n      Q: [0.01, 0.0, 0.0, 0.0]\n      R: [0.001]\n'
            f'sysid:\n  ros__parameters:\n    K: {v["K"]}\n')


def _data(folder: Path) -> Path:
    """A 100-sample record at dt = 0.1 s (a square-wave input and a lagged output)."""
    t = np.arange(100) * 0.1
    u = np.sign(np.sin(2.0 * t)) + 1.0
    y = np.convolve(u, 0.2 * 0.8 ** np.arange(100))[:100]
    path = folder / 'data.csv'
    path.write_text('t,u,y\n' + ''.join(f'{a!r},{b!r},{c!r}\n' for a, b, c in
                                        zip(t.tolist(), u.tolist(), y.tolist())))
    return path


def show(text: str | bytes) -> Callable[[Path], list[str]]:
    """``sysid show`` on a model file of this text."""
    def write(folder: Path) -> list[str]:
        path = folder / 'model.yaml'
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        return ['show', str(path)]
    return write


def compare(text: str) -> Callable[[Path], list[str]]:
    """``sysid compare`` of the record and a model file of this text."""
    def write(folder: Path) -> list[str]:
        path = folder / 'model.yaml'
        path.write_text(text)
        return ['compare', str(_data(folder)), str(path), *IO]
    return write


def _fifo(folder: Path) -> list[str]:
    os.mkfifo(folder / 'model.yaml')
    return ['show', str(folder / 'model.yaml')]


def fit_entry(spec: str) -> Callable[[Path], list[str]]:
    """``sysid fit --model entry:SPEC`` on the record."""
    def write(folder: Path) -> list[str]:
        return ['fit', str(_data(folder)), *IO, '--model', f'entry:{spec}', '--free', 'a']
    return write


CASES = [
    Case('model_deep_list', show('[' * 5000 + ']' * 5000), 'nested more than 64'),
    Case('model_deep_map', show('a:\n' + ''.join(' ' * (i + 1) + f'k{i}:\n'
                                                 for i in range(3000))), 'nested more than 64'),
    Case('model_not_utf8', show(fopdt_text().replace('"u"', '"\xe4"').encode('latin-1')),
         'is not UTF-8 text'),
    Case('model_fifo', _fifo, 'is a FIFO'),
    Case('model_key_twice',
         show(fopdt_text().replace('      T: 5.0', '      T: 9.0\n      T: 5.0')),
         "the key 'T' is given twice"),
    Case('model_section_is_a_list', show('kalman:\n  ros__parameters: [1, 2]\n'),
         'kalman.ros__parameters must be a mapping'),
    Case('model_sysid_section_is_a_list',
         show(fopdt_text() + 'sysid:\n  ros__parameters: [1]\n'),
         'sysid.ros__parameters must be a mapping'),
    Case('model_gain_wrong_size', show(ss_text(K='[1.0, 2.0, 3.0]')), 'sysid.K must have 2'),
    Case('model_gain_text', show(ss_text(K='"abc"')), 'sysid.K must be a list of numbers'),
    Case('model_gain_nan', compare(ss_text(K='[.nan, 0.0]')), 'sysid.K has non-finite'),
    Case('fopdt_tiny_time_constant', show(fopdt_text(T='1.0e-300')), 'model.T'),
    Case('fopdt_huge_time_constant', show(fopdt_text(T='1.0e300')), 'model.T'),
    Case('fopdt_huge_gain', compare(fopdt_text(K='1.0e300')), 'model.K'),
    Case('fopdt_tiny_sample_period', show(fopdt_text(Ts='1.0e-300')), 'Ts must be in'),
    Case('fopdt_huge_sample_period', show(fopdt_text(Ts='1.0e300')), 'Ts must be in'),
    Case('fopdt_integer_beyond_float', show(fopdt_text(T='1' + '0' * 400)),
         'model.T must be a finite number'),
    Case('fopdt_huge_delay', show(fopdt_text(tau='1.0e300')), 'at most 5000'),
    Case('fopdt_huge_process_noise', show(fopdt_text(Q='[1.0e300]')),
         'noise.Q has a standard deviation'),
    Case('ss_unstable_compare', compare(ss_text(A='[1.5, 1.0, 0.0, 0.0]')), 'unstable'),
    Case('ss_ragged_feedthrough', show(ss_text(D='[[1.0, 2.0], [3.0]]')),
         'model.D must be a list of numbers'),
    Case('ss_feedthrough_beside_a_delay', show(ss_text(D='[1.0]'))),
    Case('ss_dotted_signal_name', show(ss_text(names='["plant.u"]'))),
    Case('model_ts_leaves_no_samples', compare(fopdt_text(Ts='100.0')), 'fewer than 10'),
    Case('model_ts_huge_downsampling', compare(fopdt_text(Ts='1.0e9')), 'fewer than 10'),
    Case('entry_os_system', fit_entry('os:system'), 'neither an entry point name'),
    Case('entry_this', fit_entry('this:d'), 'neither an entry point name'),
    Case('entry_subprocess_run', fit_entry('subprocess:run'), 'neither an entry point name'),
]
