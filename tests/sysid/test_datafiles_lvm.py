"""
LabVIEW LVM files: every file LabVIEW wrote in ../shared/labview-samples/ read with the
values and times its own header and rows state (numbers typed here from the file text),
hand-made multi-segment files, and the one-line errors.
"""
from __future__ import annotations

from calendar import timegm
from pathlib import Path

import numpy as np
import pytest

from sysid import DataFileError, read_signal
from sysid.datafiles import read_file, read_file_signal

from support import SHARED

SAMPLES = SHARED / 'labview-samples'  # written by LabVIEW; ../shared beside the repo


def sample(name: str) -> Path:
    path = SAMPLES / name
    if not path.exists():
        pytest.skip(f'{path} is not there (it comes with the shared/ folder beside the repo)')
    return path


def stamp_ns(y: int, mo: int, d: int, h: int, mi: int, s: int, ns: int) -> int:
    """A header Date/Time as ns since the epoch (the file's local time, taken as UTC)."""
    return timegm((y, mo, d, h, mi, s, 0, 0, 0)) * 1_000_000_000 + ns


@pytest.mark.parametrize('name', ['short.lvm', 'short_new_line_end.lvm'])
def test_short_decimal_comma_no_x_column(name: str) -> None:
    data = read_file(sample(name))
    assert [ch.name for ch in data.channels] == ['Excitation (Trigger)', 'Response (Trigger)']
    assert [ch.unit for ch in data.channels] == ['Newtons', 'm/s^2']
    exc, resp = data.channels
    # X_Columns No: t = X0 + k Delta_X with X0 = 0,0 and Delta_X = 3,906250E-5.
    assert np.array_equal(exc.t, np.arange(10) * 3.90625e-5) and np.array_equal(resp.t, exc.t)
    assert exc.values.tolist() == [0.914018, 0.537321, 0.616905, 0.895449, 0.574460,
                                   0.516099, 1.046658, 0.394070, 0.741586, 0.680572]
    assert resp.values[0] == 1.204792 and resp.values[-1] == 1.212775
    # Channel Time 09:51:40,7271890640258789063 on 2013/02/19, to the nanosecond.
    assert data.start_ns == stamp_ns(2013, 2, 19, 9, 51, 40, 727_189_064)
    assert data.segments == 1 and data.problems == ()


def test_multi_time_column_reads_each_x_column_and_reports_the_short_file() -> None:
    data = read_file(sample('multi_time_column.lvm'))
    volt, acc = data.channels
    assert (volt.name, volt.unit, acc.name, acc.unit) == ('Voltage', 'Volts', 'Acceleration', 'g')
    assert volt.t.tolist() == [0.0, 1.953125e-5, 3.906250e-5] and acc.t.tolist() == volt.t.tolist()
    assert volt.values.tolist() == [-0.035229, -0.034882, -0.034191]
    assert acc.values.tolist() == [0.532608, 0.502991, 0.467541]
    # The header promises 51200 samples per channel; the file holds 3 rows.
    assert any('51200' in p and '3 rows' in p for p in data.problems)
    assert data.start_ns == stamp_ns(2016, 8, 23, 10, 45, 47, 35_255_731)


def test_comments_latin1_names_and_explicit_times() -> None:
    data = read_file(sample('with_comments.lvm'))
    assert [ch.name for ch in data.channels] == \
        ['Pressão ABS. (MPa)', 'Temperatura (°C)', 'Volume (ml)']
    assert [ch.unit for ch in data.channels] == ['MPa', '°C', 'ml']
    press, temp, volume = data.channels
    # X_Columns One: the X column gives the (irregular) times; the Comment column is text.
    assert press.t.tolist() == [0.0, 0.328878, 1.208397, 1.533401, 1.927769, 2.844771,
                                3.834297, 7.961557, 9.723275]
    assert press.values[0] == 1.833787 and temp.values[-1] == 5.407475
    assert volume.values[:2].tolist() == [0.0, 89.8214]
    assert read_signal(sample('with_comments.lvm'), 'Temperatura (°C)').values.shape == (9, 1)


def test_empty_fields_are_nan_and_empty_channels_reported() -> None:
    data = read_file(sample('with_empty_fields.lvm'))
    assert [ch.name for ch in data.channels] == ['Dev0/Ai0', 'Dev0/Ai2', 'Untitled',
                                                 'Untitled 1', 'Untitled 2', 'Untitled 3',
                                                 'Dev0/Ai0 1']
    ai0 = data.channels[0]
    assert ai0.t.tolist() == [0.0, 0.001, 0.002, 0.003, 0.004, 0.005, 0.006]
    assert ai0.values.tolist() == [-0.011923, -0.009206, -0.014640, -0.014640, -0.014640,
                                   -0.014640, -0.020074]
    assert data.channels[1].values[0] == 7.254639
    assert all(np.isnan(ch.values).all() for ch in data.channels[2:6])
    assert np.array_equal(data.channels[6].values, ai0.values)
    assert sum('is empty' in p for p in data.problems) == 4
    assert data.start_ns == stamp_ns(2016, 8, 11, 15, 37, 48, 375_000_000)


def test_no_decimal_separator_header_reads_points_and_comma_time() -> None:
    data = read_file(sample('no_decimal_separator.lvm'))
    assert [(ch.name, ch.unit) for ch in data.channels] == [('ax', 'g'), ('ay', 'g'), ('az', 'g')]
    assert data.channels[0].t.tolist() == [0.0, 0.00025, 0.0005, 0.00075]
    assert data.channels[0].values.tolist() == [-0.008807, -0.025979, -0.011987, 0.059248]
    assert data.channels[2].values.tolist() == [0.021503, -0.005606, 0.007789, -0.009433]
    # Time 09:54:07,483999 (decimal comma although the numbers use points).
    assert data.start_ns == stamp_ns(2016, 12, 12, 9, 54, 7, 483_999_000)


def test_long_impact_file_every_row() -> None:
    path = sample('long_single_header_multi_ch.lvm')
    data = read_file(path)
    force, m1, m2 = data.channels
    assert [(c.name, c.unit) for c in data.channels] == [('F', 'g'), ('m_1', 'm/s^2'),
                                                         ('m_2', 'm/s^2')]
    # 16384 rows under a header of 8192 samples per channel: two blocks, Delta_X 0.000977.
    assert force.t.size == 16384 and np.array_equal(force.t, np.arange(16384) * 0.000977)
    assert (force.values[0], m1.values[0], m2.values[0]) == (0.052530, 0.234571, 0.244440)
    assert (force.values[-1], m1.values[-1], m2.values[-1]) == (0.052073, 0.235689, 0.263686)
    assert (force.values[8192], m1.values[8192]) == (0.052115, 0.210231)
    assert force.values.max() == 2.75606 and int(np.argmax(force.values)) == 8275
    assert any('2 x 8192' in p for p in data.problems)
    # Every row against a plain split of the text (rows after the 22 header lines).
    rows = [line.split('\t')[1:] for line in path.read_text().splitlines()[22:]]
    table = np.array(rows, dtype=float)
    assert np.array_equal(np.column_stack([force.values, m1.values, m2.values]), table)


def _lvm(segments: list[tuple[str, str, list[str]]], decimal: str = ',') -> str:
    """A Multi_Headings LVM: per segment (Time, Delta_X, rows of 'u<TAB>y')."""
    head = ('LabVIEW Measurement\t\nWriter_Version\t2\nReader_Version\t2\nSeparator\tTab\n'
            f'Decimal_Separator\t{decimal}\nMulti_Headings\tYes\nX_Columns\tNo\n'
            'Time_Pref\tAbsolute\nDate\t2024/05/01\nTime\t12:00:00\n***End_of_Header***\t\n\n')
    parts = []
    for time, delta, rows in segments:
        parts.append(f'Channels\t2\t\t\nSamples\t{len(rows)}\t{len(rows)}\t\n'
                     f'Date\t2024/05/01\t2024/05/01\t\nTime\t{time}\t{time}\t\n'
                     'Y_Unit_Label\tV\tm\t\nX_Dimension\tTime\tTime\t\n'
                     f'X0\t0{decimal}0\t0{decimal}0\t\nDelta_X\t{delta}\t{delta}\t\n'
                     '***End_of_Header***\t\t\t\nX_Value\tpump\tlevel\tComment\n'
                     + ''.join(f'\t{row}\n' for row in rows))
    return head + '\n'.join(parts)


def test_segments_joined_at_their_start_times(tmp_path: Path) -> None:
    path = tmp_path / 'two.lvm'
    path.write_text(_lvm([('12:00:00,0', '0,5', ['1,0\t10,0', '2,0\t20,0']),
                          ('12:00:10,0', '0,5', ['3,0\t30,0', '4,0\t40,0', '5,0\t50,0'])]))
    data = read_file(path)
    assert data.segments == 2
    pump, level = data.channels
    assert pump.t.tolist() == [0.0, 0.5, 10.0, 10.5, 11.0]
    assert pump.values.tolist() == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert level.values.tolist() == [10.0, 20.0, 30.0, 40.0, 50.0] and level.unit == 'm'
    assert data.start_ns == stamp_ns(2024, 5, 1, 12, 0, 0, 0)


def test_segments_of_different_rates_refused(tmp_path: Path) -> None:
    path = tmp_path / 'rates.lvm'
    path.write_text(_lvm([('12:00:00,0', '0,5', ['1,0\t1,0']),
                          ('12:00:10,0', '0,25', ['1,0\t1,0'])]))
    with pytest.raises(DataFileError, match=r'^\S+rates.lvm: segment 2 samples channel '
                                            r"'pump' every 0.25 s, segment 1 every 0.5 s"):
        read_file(path)


@pytest.mark.parametrize(('row', 'match'), [
    ('1,0', r'line 24: 2 fields where the heading has 3 .*ragged rows'),
    ('1,0\tx,5', r"line 24: 'x,5' in column 'level' is not a number"),
])
def test_bad_rows_refused_with_line(tmp_path: Path, row: str, match: str) -> None:
    path = tmp_path / 'bad.lvm'
    path.write_text(_lvm([('12:00:00,0', '0,5', ['1,0\t10,0', row])]))
    with pytest.raises(DataFileError, match=match):
        read_file(path)


def test_times_going_back_refused(tmp_path: Path) -> None:
    text = sample('with_comments.lvm').read_bytes().replace(b'0.328878\t', b'5.328878\t')
    (tmp_path / 'back.lvm').write_bytes(text)
    with pytest.raises(DataFileError, match=r'times are not increasing \(sample 2 at 1.208397'):
        read_file(tmp_path / 'back.lvm')


def test_missing_channel_lists_channels_and_wrong_content_named() -> None:
    with pytest.raises(DataFileError, match=r"has no channel 'pump'; its channels: "
                                            r"'Excitation \(Trigger\)', 'Response \(Trigger\)'$"):
        read_file_signal(sample('short.lvm'), 'pump')
    with pytest.raises(DataFileError, match=r"has no channel 'pump'"):
        read_signal(sample('short.lvm'), 'short.lvm', ['pump'])


def test_text_that_is_not_lvm_refused(tmp_path: Path) -> None:
    (tmp_path / 'run.lvm').write_text('time,u\n0,1\n')
    with pytest.raises(DataFileError, match=r'run.lvm is not a LabVIEW LVM file as its '
                                            r'extension says: it looks like text'):
        read_file(tmp_path / 'run.lvm')


def test_file_colon_channel_spec_like_a_bag_topic() -> None:
    path = sample('short.lvm')
    sig = read_signal(path, 'short.lvm', ['Excitation (Trigger)', 'Response (Trigger)'])
    assert sig.topic == 'short.lvm' and sig.msgtype == 'file/lvm'
    assert sig.values.shape == (10, 2) and sig.values[0].tolist() == [0.914018, 1.204792]
    assert np.array_equal(read_signal(path, 'Response (Trigger)').values[:, 0],
                          sig.values[:, 1])


def test_comma_separated_lvm(tmp_path: Path) -> None:
    # The same file saved with Separator Comma: lvm-read takes the separator from the header.
    text = sample('multi_time_column.lvm').read_text().replace('\t', ',').replace(
        'Separator,Tab', 'Separator,Comma')
    (tmp_path / 'comma.lvm').write_text(text)
    volt, acc = read_file(tmp_path / 'comma.lvm').channels
    assert volt.t.tolist() == [0.0, 1.953125e-5, 3.906250e-5]
    assert acc.values.tolist() == [0.532608, 0.502991, 0.467541]
