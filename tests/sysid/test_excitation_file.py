"""Excitation 'file': CSV files played sample by sample, and their one-line errors."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sysid.cli import main
from sysid.errors import ConfigError
from sysid.io.config import excitation_from_params
from sysid.io.excitation_file import read_excitation_csv
from sysid.sim.excitation import make_excitation

DT = 0.1


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_plays_what_sysid_excite_wrote(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                       ) -> None:
    out = tmp_path / 'x.csv'
    assert main(['excite', '--type', 'prbs', '--dt', str(DT), '--samples', '300', '--bits',
                 '6', '--period', '0.3', '--level', '2.5', '--out', str(out)]) == 0
    capsys.readouterr()
    assert out.read_text().startswith('t,u\n')
    ref = make_excitation('prbs', dt=DT, prbs_bits=6, period=0.3, level=2.5).signal(300)
    played = make_excitation('file', dt=DT, file=str(out))
    assert played.ends_after == 300
    np.testing.assert_array_equal(played.signal(300), ref)  # +-1 around 2.5: exact in %.10g
    np.testing.assert_array_equal(played.value(299), ref[299])
    with pytest.raises(ConfigError, match='ends after 300 samples'):
        played.signal(301)


def test_plain_files_columns_and_inputs(tmp_path: Path) -> None:
    bare = write(tmp_path / 'bare.csv', '1.5\n2\n-3e-1\n')
    np.testing.assert_array_equal(read_excitation_csv(bare).values[:, 0], [1.5, 2.0, -0.3])
    two = write(tmp_path / 'two.csv', '# a comment\n0;1;10\n1;2;20\n')  # no header, ';'
    assert read_excitation_csv(two, '2').values[:, 0].tolist() == [10.0, 20.0]
    named = write(tmp_path / 'named.csv', 'time [ms],pump [V],valve\n0,1,5\n100,2,6\n200,3,7\n')
    f = read_excitation_csv(named, 'valve', dt=DT)
    assert f.values[:, 0].tolist() == [5.0, 6.0, 7.0] and f.time_step == pytest.approx(DT)
    assert read_excitation_csv(named, 'pump', dt=DT).columns == ('pump [V]',)
    assert read_excitation_csv(named, '1').values[:, 0].tolist() == [1.0, 2.0, 3.0]
    both = make_excitation('file', dt=DT, file=str(named), column='valve,pump', inputs=2)
    np.testing.assert_array_equal(both.signal(3), [[5, 1], [6, 2], [7, 3]])
    default = make_excitation('file', dt=DT, file=str(named), inputs=2)  # 2 data columns
    np.testing.assert_array_equal(default.signal(3), [[1, 5], [2, 6], [3, 7]])
    one = make_excitation('file', dt=DT, file=str(bare), inputs=2)  # one column: every input
    np.testing.assert_array_equal(one.signal(3), [[1.5, 1.5], [2, 2], [-0.3, -0.3]])


def test_what_happens_after_the_last_row(tmp_path: Path) -> None:
    path = str(write(tmp_path / 'u.csv', 'u\n1\n2\n3\n'))
    hold = make_excitation('file', dt=DT, file=path, at_end='hold')
    repeat = make_excitation('file', dt=DT, file=path, at_end='repeat')
    assert hold.ends_after is None and repeat.ends_after is None
    assert hold.signal(6)[:, 0].tolist() == [1, 2, 3, 3, 3, 3]
    assert repeat.signal(7)[:, 0].tolist() == [1, 2, 3, 1, 2, 3, 1]
    assert repeat.value(10)[0] == 2.0


def test_the_plant_parameters_reach_the_file(tmp_path: Path) -> None:
    path = write(tmp_path / 'u.csv', 't,a,b\n0,1,4\n0.1,2,5\n')
    params = {'excitation.type': 'file', 'excitation.file': str(path),
              'excitation.column': 'b', 'excitation.at_end': 'hold', 'excitation.level': 0.0}
    exc = excitation_from_params(params, DT, 1)
    assert exc is not None and exc.signal(3)[:, 0].tolist() == [4.0, 5.0, 5.0]
    # The design parameters that used to be fixed reach make_excitation too.
    prbs = excitation_from_params({'excitation.type': 'prbs', 'excitation.prbs_bits': 4,
                                   'excitation.period': 0.2}, DT, 1)
    assert prbs is not None and prbs.prbs_bits == 4
    ms = excitation_from_params({'excitation.type': 'multisine', 'excitation.period': 10.0,
                                 'excitation.harmonics': [1, 3, 5]}, DT, 1)
    assert ms is not None and ms.harmonics == (1, 3, 5)
    chirp = excitation_from_params({'excitation.type': 'chirp', 'excitation.f0': 0.1,
                                    'excitation.chirp_method': 'logarithmic'}, DT, 1)
    assert chirp is not None and chirp.chirp_method == 'logarithmic'


@pytest.mark.parametrize('text, column, message', [
    (None, '', "excitation.file {path}: no such file (a relative path is taken from the "
               "working directory"),
    ('t,u\n0,1\n0.1,2\n', 'v', "excitation.file {path} has no column 'v' (excitation.column); "
                              "its columns: 't', 'u', or a 0-based index below 2"),
    ('t,u\n0,1\n0.1,x\n', '', "excitation.file {path}, line 3, column 'u': 'x' is not a "
                              "number"),
    ('t,u\n0,1\n0.1,\n', '', "excitation.file {path}, line 3, column 'u': '' is not a finite "
                             "number (every sample needs a value)"),
    ('t,u\n0,1\n0.05,2\n', '', "excitation.file {path}: the time step is 0.05 s at line 3 but "
                               "Ts is 0.1 s; the file must hold one row per sample of Ts "
                               "(within 0.1%): resample it or set Ts"),
    ('t,u\n0,1\n0.1,2,3\n', '', "excitation.file {path}, line 3: 3 fields where the header "
                                "has 2 (separator ',')"),
    ('t,u\n', '', 'excitation.file {path} has a header but no data rows'),
    ('t,u\n0,1\n', '0', "excitation.file {path}: column '0' is the time column; set "
                        "excitation.column to a data column"),
    ('t,a,b\n0,1,2\n', '', "excitation.file {path} has 2 data columns ('t', 'a', 'b'); set "
                           "excitation.column to the one to play (a name or a 0-based index)"),
])
def test_errors_are_one_line(tmp_path: Path, text: str | None, column: str,
                             message: str) -> None:
    path = tmp_path / 'u.csv'
    if text is not None:
        path.write_text(text)
    with pytest.raises(ConfigError) as err:
        make_excitation('file', dt=DT, file=str(path), column=column)
    assert str(err.value).startswith(message.format(path=path)), str(err.value)
    assert '\n' not in str(err.value)


def test_parameter_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match='excitation.type file needs excitation.file'):
        make_excitation('file', dt=DT)
    path = str(write(tmp_path / 'u.csv', '1\n2\n'))
    with pytest.raises(ConfigError, match='excitation.at_end must be one of stop, hold, '
                                          "repeat; got 'loop'"):
        make_excitation('file', dt=DT, file=path, at_end='loop')
    with pytest.raises(ConfigError, match='excitation.column names 2 columns; the plant has 3'):
        make_excitation('file', dt=DT, file=str(write(tmp_path / 'v.csv', 'a,b\n1,2\n')),
                        column='a,b', inputs=3)
