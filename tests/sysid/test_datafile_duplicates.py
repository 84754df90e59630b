"""
A data file with a time given twice (issue 25, item 3): as in a bag, the first sample is
kept and the rest dropped and counted by every signal reader; before, the file was refused
("times are not increasing").
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sysid.bag.signals import read_signal
from sysid.cli import main


def _csv(path: Path) -> Path:
    t = np.arange(300) * 0.1
    u = np.sign(np.sin(t))
    y = np.cumsum(u) * 0.01
    rows = [(float(a), float(b), float(c)) for a, b, c in zip(t, u, y)]
    rows.insert(100, (rows[99][0], rows[99][1], rows[99][2] + 5.0))  # sample 99 again
    path.write_text('t,u,y\n' + ''.join(f'{a!r},{b!r},{c!r}\n' for a, b, c in rows))
    return path


def test_a_time_given_twice_keeps_the_first_sample(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    path = _csv(tmp_path / 'dup.csv')
    signal = read_signal(path, path.name, ('y',))
    assert signal.t.size == 300
    assert signal.values[99, 0] == pytest.approx(np.cumsum(np.sign(np.sin(
        np.arange(300) * 0.1)))[99] * 0.01)
    assert main(['fit', str(path), '--input', 'u', '--output', 'y', '--model', 'arx']) == 0
    out = capsys.readouterr().out
    assert 'problem: dup.csv: 1 duplicate stamps dropped (the first of each kept)' in out, out


def test_a_time_going_back_is_still_refused(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / 'back.csv'
    path.write_text('t,u,y\n0.0,1,0\n0.2,1,0\n0.1,1,0\n0.3,1,0\n')
    assert main(['info', str(path)]) == 1
    assert 'times are not increasing' in capsys.readouterr().err
