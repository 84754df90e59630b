"""
sysid convert: data files into bags, bags into CSV and MAT files, and back; the sample
FOPDT bag through CSV and back fits to the same T, K, tau; sysid info/fit on files.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sysid import (
    align_io,
    bag_info,
    ConfigError,
    DataFileError,
    first_order_plus_dead_time,
    fit_fopdt,
    FopdtFit,
    make_excitation,
    read_raw_messages,
    read_signal,
    simulate,
    write_joint_state_bag,
)
from sysid.cli import main
from sysid.datafiles import read_file
from sysid.datafiles.convert import bag_to_file, file_to_bag, parse_topic_choice, topic_name

from support import REPO, SHARED

FOPDT_BAG = REPO / 'bags' / 'fopdt_prbs'
SAMPLES = SHARED / 'labview-samples'  # written by LabVIEW; ../shared beside the repo


def fit_bag(path: Path) -> FopdtFit:
    data = align_io(read_signal(path, 'plant/input'), read_signal(path, 'plant/measurement'))
    return fit_fopdt(data)


def test_fopdt_bag_to_csv_to_bag_fits_the_same(tmp_path: Path) -> None:
    csv = tmp_path / 'fopdt.csv'
    assert main(['convert', str(FOPDT_BAG), '--out', str(csv)]) == 0
    assert csv.read_text().splitlines()[0] == 'time [s],/plant/input:u,/plant/measurement:y'
    back = tmp_path / 'back'
    assert main(['convert', str(csv), '--out', str(back)]) == 0
    assert {t.name: t.count for t in bag_info(back).topics} == \
        {'/plant/input': 4000, '/plant/measurement': 4000}
    original, converted = fit_bag(FOPDT_BAG), fit_bag(back)
    for key in ('T', 'K', 'tau', 'dc_gain'):
        assert abs(getattr(converted, key) - getattr(original, key)) <= 1e-9, key
    # The stamps survived to the nanosecond, and so did every value.
    for topic in ('plant/input', 'plant/measurement'):
        a, b = read_signal(FOPDT_BAG, topic), read_signal(back, topic)
        assert np.array_equal(a.t, b.t) and np.array_equal(a.values, b.values)


def test_bag_to_mat_and_back(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    t = 1.7e9 + np.arange(50) * 0.5       # epoch stamps, exact at 0.5 s steps
    bag = write_joint_state_bag(tmp_path / 'bag', {
        'plant/input': (t, ['pump'], rng.normal(size=(50, 1))),
        'plant/measurement': (t[::2], ['h1', 'h2'], rng.normal(size=(25, 2)))})
    mat = tmp_path / 'run.mat'
    counts = bag_to_file(bag, mat)
    assert counts == {'/plant/input': 50, '/plant/measurement': 25}
    data = read_file(mat)
    assert data.groups == ('/plant/input', '/plant/measurement')
    for topic in ('/plant/input', '/plant/measurement'):
        a, b = read_signal(bag, topic), read_signal(mat, topic)
        assert a.names == b.names and np.array_equal(a.t, b.t)
        assert np.array_equal(a.values, b.values)
    with pytest.raises(DataFileError, match=r'run.mat exists already'):
        bag_to_file(bag, mat)
    with pytest.raises(DataFileError, match=r'must end in .csv or .mat$'):
        bag_to_file(bag, tmp_path / 'run.xlsx')


def test_csv_of_topics_with_different_stamps_reads_back_per_topic(tmp_path: Path) -> None:
    t = np.arange(10) * 0.25
    bag = write_joint_state_bag(tmp_path / 'bag', {
        'a': (t, ['x'], np.arange(10.0)), 'b': (t[1::3], ['y'], np.arange(3.0))})
    csv = tmp_path / 'ab.csv'
    bag_to_file(bag, csv)
    for topic in ('/a', '/b'):
        x, y = read_signal(bag, topic), read_signal(csv, topic)
        assert np.array_equal(x.t, y.t) and np.array_equal(x.values, y.values)


def test_lvm_to_bag_absolute_stamps_and_renamed_channels(tmp_path: Path) -> None:
    lvm = SAMPLES / 'short.lvm'
    if not lvm.exists():
        pytest.skip(f'{lvm} is not there')
    bag = tmp_path / 'bag'
    assert main(['convert', str(lvm), '--out', str(bag),
                 '--topic', 'plant/input:pump=Excitation (Trigger)',
                 '--topic', 'plant/measurement:level=Response (Trigger)']) == 0
    start = read_file(lvm).start_ns
    assert start == 1_361_267_500_727_189_064
    messages, _ = read_raw_messages(bag, ['/plant/input'])
    # Stamp k = start + round(k * 39062.5 ns): absolute, from the file's own Date/Time.
    assert [m.log_time_ns for m in messages] == [start + round(k * 39062.5) for k in range(10)]
    u = read_signal(bag, 'plant/input')
    assert u.names == ('pump',) and u.values[:, 0].tolist()[:2] == [0.914018, 0.537321]
    assert read_signal(bag, 'plant/measurement').values[-1, 0] == 1.212775
    # Default: one topic per group, named after the file.
    default = tmp_path / 'default'
    assert file_to_bag(read_file(lvm), default) == {'/short': 10}
    assert read_signal(default, 'short').names == ('Excitation (Trigger)', 'Response (Trigger)')


def test_convert_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"--topic 'plant/input' is malformed"):
        parse_topic_choice('plant/input')
    assert parse_topic_choice('m:h1=m_1,m_2').channels == (('h1', 'm_1'), ('m_2', 'm_2'))
    assert topic_name('short.lvm') == '/short_lvm' and topic_name('/plant/input') == \
        '/plant/input' and topic_name('1 run') == '/_1_run'
    path = tmp_path / 'x.lvm'
    path.write_text((SAMPLES / 'multi_time_column.lvm').read_text().replace(
        '1.953125E-5\t0.502991', '2.0E-5\t0.502991'))
    with pytest.raises(DataFileError, match=r"channels 'Voltage' and 'Acceleration' of .* "
                                            r'have different sample times; put them on '
                                            r'separate topics with --topic$'):
        file_to_bag(read_file(path), tmp_path / 'bag')
    with pytest.raises(DataFileError, match=r"has no channel 'nope'; its channels: 'Voltage', "
                                            r"'Acceleration'$"):
        file_to_bag(read_file(path), tmp_path / 'bag2', [parse_topic_choice('a:nope')])


def test_cli_info_of_each_format(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / 'run.csv'
    csv.write_text('time [s];pump [V];level [m]\n0,0;1,5;0,25\n0,5;2,5;\n1,0;3,5;0,75\n')
    assert main(['info', str(csv)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1] == 'format:         CSV'
    assert out[-2].split() == ['pump', 'V', '3', '3', '0', '1', '2']
    assert out[-1].split() == ['level', 'm', '2', '3', '0', '1', '2']
    assert main(['info', str(SAMPLES / 'long_single_header_multi_ch.lvm')]) == 0
    out = capsys.readouterr().out
    assert 'start:          2013-08-30T09:18:17.725Z' in out
    assert 'F        g      16384  16384          0  16.0062    1023.54' in out
    assert main(['info', str(tmp_path / 'missing.csv')]) == 1
    assert capsys.readouterr().err == \
        f'sysid: error: data file {tmp_path / "missing.csv"}: no such file\n'


def test_cli_fit_of_an_lvm_equals_the_fit_of_the_bag(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    dt, n = 0.1, 1500
    u = make_excitation('prbs', dt=dt, period=1.5, seed=4).signal(n).ravel()
    y = simulate(first_order_plus_dead_time(5.0, 2.0, 3.0, dt), u, [[0.0]], [[0.01]],
                 seed=4).y[:, 0]
    t = np.arange(n) * dt
    bag = write_joint_state_bag(tmp_path / 'bag', {'/plant/input': (t, ['u'], u),
                                                   '/plant/measurement': (t, ['y'], y)})
    rows = ''.join(f'\t{a!r}\t{b!r}\n'.replace('.', ',') for a, b in zip(u.tolist(), y.tolist()))
    lvm = tmp_path / 'run.lvm'
    lvm.write_text(
        'LabVIEW Measurement\t\nSeparator\tTab\nDecimal_Separator\t,\nMulti_Headings\tNo\n'
        'X_Columns\tNo\nDate\t2024/05/01\nTime\t12:00:00\n***End_of_Header***\t\n\n'
        f'Channels\t2\t\t\nSamples\t{n}\t{n}\t\nX0\t0,0\t0,0\t\nDelta_X\t0,1\t0,1\t\n'
        '***End_of_Header***\t\t\t\nX_Value\tpump\tlevel\tComment\n' + rows)
    assert main(['fit', str(lvm), '--input', 'run.lvm:pump', '--output', 'level']) == 0
    from_file = capsys.readouterr().out.splitlines()
    assert main(['fit', str(bag)]) == 0
    from_bag = capsys.readouterr().out.splitlines()
    assert from_file[1].split() == ['input', 'run.lvm:pump', 'output', 'run.lvm:level']
    # Everything after the data lines (T, K, tau, intervals, fit, noise) is identical.
    assert from_file[3:] == from_bag[3:]
