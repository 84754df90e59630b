"""
Data files under the reader contract (issue 25, item 12): every bad file is one line.

Each case is a file that once gave a traceback, a hang or a silently wrong result; each
must now raise one DataFileError (ConfigError for the plant's excitation file) line that
names the file and, where there is one, the field.
"""
from __future__ import annotations

import os
from pathlib import Path
import struct
from typing import Any

from nptdms import ChannelObject, TdmsWriter  # type: ignore[import-untyped]
import numpy as np
import pytest
import scipy.io

from sysid.datafiles import read_file, ReadOptions
from sysid.errors import ConfigError, DataFileError, SysidError
from sysid.io.excitation_file import read_excitation_csv
from sysid.timebase import iso_utc
from sysid.userfiles import MAX_CSV_FIELD

from support import within

N = 50
U = np.sin(np.arange(N) * 0.3)
Y = np.cos(np.arange(N) * 0.3)




def refused(path: Path, match: str, options: ReadOptions | None = None) -> str:
    """Read ``path``; assert one DataFileError line naming it and matching ``match``."""
    with within(20), pytest.raises(DataFileError, match=match) as err:
        read_file(path, options)
    message = str(err.value)
    assert '\n' not in message and str(path) in message, message
    return message


# --- MATLAB ---------------------------------------------------------------------------

@pytest.mark.parametrize(('field', 'value', 'match'), [
    ('Ts', 'abc', r'struct z: Ts must be a number; got'),
    ('Ts', np.zeros(0), r'struct z: Ts must be a number; got an array of shape \(0,\)'),
    ('Ts', np.array([0.1, 0.2]), r'struct z: Ts must be a number; got an array of shape'),
    ('Ts', 0.0, r'struct z: Ts must be in \[1e-09, '),
    ('Ts', 1e-300, r'struct z: Ts must be in \[1e-09, '),
    ('Tstart', 'abc', r'struct z: Tstart must be a number'),
    ('Tstart', np.zeros(0), r'struct z: Tstart must be a number'),
    ('Tstart', np.array([0.1, 0.2]), r'struct z: Tstart must be a number'),
    ('SamplingInstants', 'abc', r'struct z: SamplingInstants must be a list of numbers'),
    ('SamplingInstants', np.zeros(0), r'struct z: SamplingInstants must have 50 entries; '
                                      r'got 0'),
    ('SamplingInstants', np.array([0.1, 0.2]), r'SamplingInstants must have 50 entries'),
])
def test_mat_iddata_fields(tmp_path: Path, field: str, value: Any, match: str) -> None:
    struct_ = {'u': U, 'y': Y, 'Ts': 0.1, field: value}
    path = tmp_path / 'run.mat'
    scipy.io.savemat(path, {'z': struct_})
    refused(path, match)


def test_mat_scalar_ts_still_works(tmp_path: Path) -> None:
    """A 1x1 numeric Ts (what MATLAB saves for a scalar) keeps working."""
    path = tmp_path / 'run.mat'
    scipy.io.savemat(path, {'z': {'u': U, 'y': Y, 'Ts': np.array([[0.1]]), 'Tstart': 2.0}})
    data = read_file(path)
    assert data.channels[0].t[:2].tolist() == pytest.approx([2.0, 2.1])


@pytest.mark.parametrize('value', ['abc', np.array([[1.0, 2.0], [3.0, 4.0]])])
@pytest.mark.parametrize('layout', ['struct', 'sysid'])
def test_mat_time_vectors(tmp_path: Path, layout: str, value: Any) -> None:
    path = tmp_path / 'run.mat'
    if layout == 'struct':
        scipy.io.savemat(path, {'run': {'t': value, 'level': Y}})
    else:
        scipy.io.savemat(path, {'s': {'t': value, 'values': Y, 'names': 'a'}})
    refused(path, r't must be a list of numbers|values must be|holds no numeric data')


def test_mat_string_time_in_struct(tmp_path: Path) -> None:
    path = tmp_path / 'run.mat'
    scipy.io.savemat(path, {'run': {'t': 'abc', 'level': Y}})
    refused(path, r'run.mat, run: t must be a list of numbers')


def test_mat_sysid_struct_string_time(tmp_path: Path) -> None:
    path = tmp_path / 'run.mat'
    scipy.io.savemat(path, {'s': {'t': 'abc', 'values': Y, 'names': 'a'}})
    refused(path, r'struct s: t must be a list of numbers')


@pytest.mark.parametrize('cut', [10, 60, 127, 140, 200, -5])
def test_mat_truncated(tmp_path: Path, cut: int) -> None:
    good = tmp_path / 'good.mat'
    scipy.io.savemat(good, {'z': {'u': U, 'y': Y, 'Ts': 0.1}})
    path = tmp_path / 'cut.mat'
    path.write_bytes(good.read_bytes()[:cut])
    refused(path, r'MATLAB|holds no numeric data|truncated or damaged')


# --- TDMS ----------------------------------------------------------------------------

def write_tdms(path: Path, *channels: Any) -> Path:
    with TdmsWriter(path) as writer:
        writer.write_segment(list(channels))
    return path


WAVEFORM = {'wf_increment': 0.1, 'wf_start_offset': 0.0}


@pytest.mark.parametrize(('key', 'value', 'match'), [
    ('wf_increment', 'abc', r'channel g/y: wf_increment must be a number'),
    ('wf_start_offset', 'abc', r'channel g/y: wf_start_offset must be a number'),
    ('wf_increment', 0.0, r'channel g/y: wf_increment must be in \[1e-09, '),
    ('wf_increment', float('nan'), r'channel g/y: wf_increment must be a finite number'),
    ('wf_increment', 1e308, r'channel g/y: wf_increment must be in \[1e-09, '),
    ('wf_start_offset', float('inf'), r'channel g/y: wf_start_offset must be a finite'),
    ('wf_start_time', 'abc', r'channel g/y: wf_start_time must be a TDMS timestamp'),
    ('wf_start_time', 5.0, r'channel g/y: wf_start_time must be a TDMS timestamp'),
])
def test_tdms_waveform_properties(tmp_path: Path, key: str, value: Any, match: str) -> None:
    path = write_tdms(tmp_path / 'run.tdms', ChannelObject(
        'g', 'y', np.arange(20.0), properties={**WAVEFORM, key: value}))
    refused(path, match)


def test_tdms_missing_offset_starts_at_zero(tmp_path: Path) -> None:
    """A waveform without wf_start_offset starts at 0 (nptdms raises KeyError there)."""
    path = write_tdms(tmp_path / 'run.tdms', ChannelObject(
        'g', 'y', np.arange(5.0), properties={'wf_increment': 0.5}))
    assert read_file(path).channels[0].t.tolist() == [0.0, 0.5, 1.0, 1.5, 2.0]


@pytest.mark.parametrize('times', [np.array([str(i) for i in range(20)]),
                                   np.array(['a'] * 20)])
def test_tdms_string_time_channel(tmp_path: Path, times: Any) -> None:
    path = write_tdms(tmp_path / 'run.tdms', ChannelObject('g', 'time', times),
                      ChannelObject('g', 'y', np.arange(20.0)))
    refused(path, r"group g: time channel 'time' must be a list of numbers")


def test_tdms_empty_timestamp_channel(tmp_path: Path) -> None:
    """An empty timestamp channel gives an empty channel (it raised IndexError)."""
    path = write_tdms(tmp_path / 'run.tdms',
                      ChannelObject('g', 'time', np.zeros(0, 'datetime64[us]')),
                      ChannelObject('g', 'y', np.zeros(0)))
    assert read_file(path).channels[0].t.size == 0


@pytest.mark.parametrize('stamp', ['9999-12-31T00:00:00', '1000-01-01T00:00:00'])
def test_tdms_timestamps_beyond_the_time_base(tmp_path: Path, stamp: str) -> None:
    """A timestamp numpy's ns cannot hold was wrapped around silently before."""
    times = np.array(['2020-01-01T00:00:00', stamp], dtype='datetime64[us]')
    path = write_tdms(tmp_path / 'run.tdms', ChannelObject('g', 'time', times),
                      ChannelObject('g', 'y', np.arange(2.0)))
    refused(path, r'a timestamp is beyond the years 1677 to 2262')
    path = write_tdms(tmp_path / 'wf.tdms', ChannelObject(
        'g', 'y', np.arange(2.0), properties={**WAVEFORM, 'wf_start_time': np.datetime64(stamp)}))
    refused(path, r'wf_start_time: a timestamp is beyond the years 1677 to 2262')


def test_tdms_truncated_is_a_problem_not_silence(tmp_path: Path) -> None:
    """A truncated last segment is read as far as it goes, and the summary says so."""
    good = write_tdms(tmp_path / 'good.tdms', ChannelObject(
        'g', 'y', np.arange(20.0), properties=WAVEFORM))
    path = tmp_path / 'cut.tdms'
    path.write_bytes(good.read_bytes()[:-4])
    data = read_file(path)
    assert any('less data than expected' in problem for problem in data.problems), data


@pytest.mark.parametrize(('offset', 'value'), [(12, 2**40), (20, 2**40), (12, 2**63 + 5),
                                               (20, 2**62)])
def test_tdms_huge_lead_in_lengths(tmp_path: Path, offset: int, value: int) -> None:
    """A lead-in claiming gigabytes of segment or metadata: one line or what is there."""
    good = write_tdms(tmp_path / 'good.tdms', ChannelObject(
        'g', 'y', np.arange(20.0), properties=WAVEFORM))
    raw = bytearray(good.read_bytes())
    struct.pack_into('<Q', raw, offset, value)
    path = tmp_path / 'huge.tdms'
    path.write_bytes(bytes(raw))
    with within(20):
        try:
            data = read_file(path)
        except DataFileError as err:
            assert '\n' not in str(err) and str(path) in str(err)
        else:
            assert data.problems, 'a damaged lead-in read without a word'


# --- CSV and LVM ---------------------------------------------------------------------

@pytest.mark.parametrize(('text', 'match'), [
    ('t [ns],y\n1e300,1\n2e300,2\n', r'time|times'),
    ('t [ms],y\n1e30,1\n2e30,2\n', r'time|times'),
    ('t,y\n0,1\n1e300,2\n', r'time of sample 1, 1e\+300 s, is beyond'),
    ('t,y\n1e9,1\nnan,2\n', r'time of sample 1 is empty or not a number'),
    ('t,y\n1e9,1\ninf,2\n', r'time of sample 1 is empty or not a number'),
    ('t,y\n1e9,1\n1e400,2\n', r'time of sample 1 is empty or not a number'),
    ('t,y\n9999-12-31T23:59:59,1\n9999-12-31T23:59:59.5,2\n', r'beyond'),
    ('t,y\n0001-01-01T00:00:00,1\n0001-01-01T00:00:01,2\n', r'beyond'),
])
def test_csv_times_out_of_range(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / 'run.csv'
    path.write_text(text)
    refused(path, match)


def test_csv_field_over_the_csv_module_limit_is_read(tmp_path: Path) -> None:
    """A 200000-character field is within MAX_CSV_FIELD: it reaches the number check."""
    path = tmp_path / 'run.csv'
    path.write_text('t,y\n0,' + '1' * 200_000 + '\n1,2\n')
    data = read_file(path)
    assert data.channels[0].values[1] == 2.0


def test_csv_field_beyond_the_limit(tmp_path: Path) -> None:
    path = tmp_path / 'run.csv'
    path.write_text('t,y\n0,' + 'x' * (MAX_CSV_FIELD + 1) + '\n1,2\n')
    refused(path, rf'line 2 is longer than {MAX_CSV_FIELD} characters')


@pytest.mark.parametrize('dt', [float('nan'), -1.0, 0.0, 1e-300, float('inf')])
def test_dt_option_checked(tmp_path: Path, dt: float) -> None:
    path = tmp_path / 'run.csv'
    path.write_text('a,y\n0,1\n1,2\n')
    with pytest.raises(DataFileError, match=r'--dt must be') as err:
        read_file(path, ReadOptions(dt=dt))
    assert '\n' not in str(err.value)


LVM_HEADER = ('LabVIEW Measurement\t\nWriter_Version\t2\nReader_Version\t2\nSeparator\tTab\n'
              'Decimal_Separator\t.\nMulti_Headings\tNo\nX_Columns\tNo\nTime_Pref\tAbsolute\n'
              'Operator\tx\nDate\t2024/05/01\nTime\t{time}\n***End_of_Header***\t\n\n'
              'Channels\t1\t\nSamples\t3\t\nDate\t2024/05/01\t\nTime\t{time}\t\n'
              'Y_Unit_Label\tV\t\nX_Dimension\tTime\t\nX0\t{x0}\t\nDelta_X\t{dx}\t\n'
              '***End_of_Header***\t\t\nX_Value\ty\tComment\n\t1\n\t2\n\t3\n')


def lvm(tmp_path: Path, time: str = '12:00:00', x0: str = '0', dx: str = '0.1') -> Path:
    path = tmp_path / 'run.lvm'
    path.write_text(LVM_HEADER.format(time=time, x0=x0, dx=dx))
    return path


def test_lvm_fixture_reads(tmp_path: Path) -> None:
    data = read_file(lvm(tmp_path))
    assert data.channels[0].t.tolist() == pytest.approx([0.0, 0.1, 0.2])
    assert data.start_ns is not None


@pytest.mark.parametrize('time', ['99999999999999999999:00:00', '1e300:00:00',
                                  '12:00:1e400'])
def test_lvm_huge_hours(tmp_path: Path, time: str) -> None:
    """A start time beyond the time base: no start time, and a problem says why."""
    data = read_file(lvm(tmp_path, time=time))
    assert data.start_ns is None
    assert any('Date/Time' in problem for problem in data.problems), data.problems
    assert iso_utc(1e300)  # and the time base's formatting cannot overflow either


@pytest.mark.parametrize(('x0', 'dx'), [('nan', '0.1'), ('0', 'inf'), ('1e400', '0.1'),
                                        ('0', '1e300'), ('1e300', '0.1')])
def test_lvm_times_out_of_range(tmp_path: Path, x0: str, dx: str) -> None:
    refused(lvm(tmp_path, x0=x0, dx=dx), r'X0/Delta_X|beyond|not a number|malformed')


# --- special files -------------------------------------------------------------------

@pytest.mark.parametrize('suffix', ['.csv', '.mat', '.tdms', '.lvm'])
def test_special_files_refused_before_reading(tmp_path: Path, suffix: str) -> None:
    fifo = tmp_path / f'fifo{suffix}'
    os.mkfifo(fifo)
    refused(fifo, r'is a FIFO \(named pipe\); name a regular file')
    zero = tmp_path / f'zero{suffix}'
    zero.symlink_to('/dev/zero')
    refused(zero, r'is a character device; name a regular file')
    folder = tmp_path / f'folder{suffix}'
    folder.mkdir()
    refused(folder, r'is a directory; name a regular file', ReadOptions(format=suffix[1:]))


# --- the plant's excitation file -----------------------------------------------------

@pytest.mark.parametrize('target', ['/dev/zero', 'fifo', 'folder'])
def test_excitation_special_files_refused_at_once(tmp_path: Path, target: str) -> None:
    path = Path(target)
    if target == 'fifo':
        path = tmp_path / 'u.csv'
        os.mkfifo(path)
    elif target == 'folder':
        path = tmp_path / 'u.csv'
        path.mkdir()
    with within(5), pytest.raises(ConfigError, match=r'name a regular file') as err:
        read_excitation_csv(path)
    assert str(err.value).startswith(f'excitation.file {path}')


def test_excitation_field_over_the_csv_module_limit(tmp_path: Path) -> None:
    path = tmp_path / 'u.csv'
    path.write_text('t,u\n0,' + '1' * 200_000 + '\n0.1,2\n')
    with pytest.raises(ConfigError, match=r'line 2, column .u.: .* is not a finite number'):
        read_excitation_csv(path, dt=0.1)


def test_excitation_field_beyond_the_limit(tmp_path: Path) -> None:
    path = tmp_path / 'u.csv'
    path.write_text('t,u\n0,' + 'x' * (MAX_CSV_FIELD + 1) + '\n0.1,2\n')
    with pytest.raises(ConfigError, match=rf'line 2 is longer than {MAX_CSV_FIELD} '
                                          'characters') as err:
        read_excitation_csv(path, dt=0.1)
    assert str(err.value).startswith(f'excitation.file {path}')


def test_excitation_non_utf8(tmp_path: Path) -> None:
    path = tmp_path / 'u.csv'
    path.write_bytes(b't,u\n0,1\n0.1,\xff\n')
    with pytest.raises(ConfigError, match=r'is not UTF-8 text'):
        read_excitation_csv(path, dt=0.1)


def test_every_error_is_a_sysid_error() -> None:
    assert issubclass(DataFileError, SysidError) and issubclass(ConfigError, SysidError)


def test_csv_unclosed_quote_is_not_joined_to_the_next_line(tmp_path: Path) -> None:
    """csv joins a line with an open quote to the next; rows and lines then disagree."""
    path = tmp_path / 'run.csv'
    path.write_text('t,y\n0,"1\n1,2"\n2,3\n')
    refused(path, r'line 2: a quoted field is not closed on its line')
    excitation = tmp_path / 'u.csv'
    excitation.write_text('t,u\n0,"1\n0.1,2"\n0.2,3\n')
    with pytest.raises(ConfigError, match=r'line 2: a quoted field is not closed'):
        read_excitation_csv(excitation, dt=0.1)


def test_mat_corrupted_element_type_is_refused_not_a_crash(tmp_path: Path) -> None:
    """One bad type byte made scipy's compiled reader crash the process (SIGSEGV/SIGBUS)."""
    good = tmp_path / 'good.mat'
    scipy.io.savemat(good, {'z': {'u': U, 'y': Y, 'Ts': 0.1}})
    raw = bytearray(good.read_bytes())
    real_part = raw.index(struct.pack('<II', 9, 8 * N))  # the miDOUBLE tag of u
    raw[real_part] = 0xe8
    path = tmp_path / 'bad.mat'
    path.write_bytes(bytes(raw))
    refused(path, r'has type 232, which MAT-files do not have; the file is damaged')
