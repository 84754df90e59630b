"""
TDMS, CSV and MATLAB files read to the same arrays as a bag written from the same data, the
format table's sniffing, and the one-line errors of each reader.

The data: two channels, 64 samples every 0.125 s (exact in binary and in whole ns, so the
bag's integer-ns stamps and the files' float times are the same numbers) and seeded
random values (written with repr, so every text format reads back the same floats).
"""
from __future__ import annotations

from pathlib import Path

from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter
import numpy as np
import pytest
import scipy.io

from sysid import DataFileError, read_signal, Signal, write_joint_state_bag
from sysid.datafiles import file_info, read_file, read_file_signal, ReadOptions, sniff

N, DT = 64, 0.125
T = np.arange(N) * DT
VALUES = np.random.default_rng(12).normal(size=(N, 2))


@pytest.fixture(scope='module')
def bag_signal(tmp_path_factory: pytest.TempPathFactory) -> Signal:
    """The same data as a JointState bag, read back."""
    bag = write_joint_state_bag(tmp_path_factory.mktemp('bag') / 'bag',
                                {'/data': (T, ['pump', 'level'], VALUES)})
    return read_signal(bag, '/data')


def same_arrays(sig: Signal, bag_signal: Signal) -> None:
    assert sig.names == bag_signal.names
    assert np.array_equal(sig.t, bag_signal.t)
    assert np.array_equal(sig.values, bag_signal.values)


def test_tdms_from_nptdms_writer_with_time_channel(tmp_path: Path, bag_signal: Signal) -> None:
    path = tmp_path / 'run.tdms'
    with TdmsWriter(path) as writer:
        writer.write_segment([
            RootObject({'name': 'run'}), GroupObject('data'),
            ChannelObject('data', 'time', T),
            ChannelObject('data', 'pump', VALUES[:, 0], properties={'unit_string': 'V'}),
            ChannelObject('data', 'level', VALUES[:, 1], properties={'unit_string': 'm'})])
    same_arrays(read_signal(path, 'data'), bag_signal)
    same_arrays(read_signal(path, 'data', ['pump', 'level']), bag_signal)
    info = file_info(path)
    assert [(c.group, c.name, c.unit, c.count) for c in info.channels] == \
        [('data', 'pump', 'V', N), ('data', 'level', 'm', N)]
    assert info.channels[0].rate_hz == 8.0 and info.start_ns is None


def test_tdms_waveform_timing(tmp_path: Path, bag_signal: Signal) -> None:
    path = tmp_path / 'wave.tdms'
    start = np.datetime64('2024-05-01T12:00:00.250000', 'us')
    props = {'wf_start_time': start, 'wf_start_offset': 0.0, 'wf_increment': DT}
    with TdmsWriter(path) as writer:
        # Two segments, as DAQ loops append them; nptdms joins them.
        for part in (slice(0, 40), slice(40, N)):
            writer.write_segment([
                ChannelObject('data', 'pump', VALUES[part, 0], properties=props),
                ChannelObject('data', 'level', VALUES[part, 1],
                              properties={**props, 'unit_string': 'm'})])
    data = read_file(path)
    assert data.start_ns == 1_714_564_800_250_000_000
    same_arrays(read_signal(path, 'data'), bag_signal)
    # An offset moves the times: t = wf_start_offset + k wf_increment.
    offset = tmp_path / 'offset.tdms'
    with TdmsWriter(offset) as writer:
        writer.write_segment([ChannelObject('g', 'x', VALUES[:, 0], properties={
            'wf_start_offset': 2.0, 'wf_increment': 0.5})])
    assert read_file(offset).channels[0].t.tolist() == (2.0 + np.arange(N) * 0.5).tolist()


def test_tdms_without_timing_needs_dt(tmp_path: Path, bag_signal: Signal) -> None:
    path = tmp_path / 'plain.tdms'
    with TdmsWriter(path) as writer:
        writer.write_segment([ChannelObject('data', 'pump', VALUES[:, 0]),
                              ChannelObject('data', 'level', VALUES[:, 1])])
    with pytest.raises(DataFileError, match=r'channel data/pump has no waveform timing '
                                            r'\(wf_increment\) and its group no time channel; '
                                            r'give --dt$'):
        read_file(path)
    same_arrays(read_signal(path, 'data', options=ReadOptions(dt=DT)), bag_signal)


def _comma(x: float) -> str:
    return repr(x).replace('.', ',')


def test_csv_decimal_comma_semicolon_detected(tmp_path: Path, bag_signal: Signal) -> None:
    path = tmp_path / 'export.csv'
    lines = ['# exported by a spreadsheet', 'Time [s];pump [V];level [m]']
    lines += [f'{_comma(t)};{_comma(u)};{_comma(y)}' for t, (u, y) in zip(T.tolist(),
                                                                        VALUES.tolist())]
    path.write_text('\n'.join(lines) + '\n')
    same_arrays(read_signal(path, 'export.csv', ['pump', 'level']), bag_signal)
    assert [c.unit for c in read_file(path).channels] == ['V', 'm']
    # Given instead of detected: the same.
    same_arrays(read_file_signal(path, 'export', ['pump', 'level'],
                                 ReadOptions(separator=';', decimal=',')), bag_signal)


def test_csv_without_time_column_uses_dt(tmp_path: Path, bag_signal: Signal) -> None:
    path = tmp_path / 'plain.csv'
    path.write_text('pump\tlevel\n' + ''.join(f'{u!r}\t{y!r}\n' for u, y in VALUES.tolist()))
    with pytest.raises(DataFileError, match=r'has no time column .*give --time-column NAME or '
                                            r"--dt S; its columns: 'pump', 'level'$"):
        read_file(path)
    same_arrays(read_signal(path, 'plain.csv', ['pump', 'level'], ReadOptions(dt=DT)),
                bag_signal)


def test_csv_epoch_and_iso_times_become_the_start(tmp_path: Path) -> None:
    epoch = tmp_path / 'epoch.csv'
    epoch.write_text('time,x\n1714564800.250000001,1\n1714564800.750000001,2\n')
    data = read_file(epoch)
    assert data.start_ns == 1_714_564_800_250_000_001
    assert data.channels[0].t.tolist() == [0.0, 0.5]
    iso = tmp_path / 'iso.csv'
    iso.write_text('timestamp;x\n2024-05-01T12:00:00.25Z;1\n2024-05-01T12:00:01.25Z;2\n')
    data = read_file(iso)
    assert data.start_ns == 1_714_564_800_250_000_000
    assert data.channels[0].t.tolist() == [0.0, 1.0]


@pytest.mark.parametrize(('text', 'match'), [
    ('t;x\n0;1\n1;2;3\n', r'data line 3: 3 fields where the header has 2 .*ragged rows$'),
    ('t;x\n1;1\n0;2\n', r'times are not increasing \(sample 1 at 0.0 s follows 1.0 s\)'),
    ('t;x\n0;1\n1;abc\n', r"column 'x', row 2: 'abc' is not a number"),
])
def test_csv_errors_are_one_line(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / 'bad.csv'
    path.write_text(text)
    with pytest.raises(DataFileError, match=match) as err:
        read_file(path)
    assert '\n' not in str(err.value)


def test_mat_iddata_struct(tmp_path: Path, bag_signal: Signal) -> None:
    path = tmp_path / 'run.mat'
    scipy.io.savemat(path, {'z': {'u': VALUES[:, 0], 'y': VALUES[:, 1], 'Ts': DT,
                                  'InputName': np.array(['pump'], dtype=object),
                                  'OutputName': np.array(['level'], dtype=object),
                                  'OutputUnit': np.array(['m'], dtype=object)}})
    same_arrays(read_signal(path, 'z'), bag_signal)
    assert [(c.group, c.name, c.unit) for c in read_file(path).channels] == \
        [('z', 'pump', ''), ('z', 'level', 'm')]


def test_mat_top_level_vectors_with_t(tmp_path: Path, bag_signal: Signal) -> None:
    path = tmp_path / 'vectors.mat'
    scipy.io.savemat(path, {'t': T, 'pump': VALUES[:, 0], 'level': VALUES[:, 1]})
    same_arrays(read_signal(path, 'vectors.mat', ['pump', 'level']), bag_signal)


def test_mat_v73_refused(tmp_path: Path) -> None:
    path = tmp_path / 'big.mat'
    path.write_bytes(b'MATLAB 7.3 MAT-file, Platform: GLNXA64'.ljust(512, b' ')
                     + b'\x89HDF\r\n\x1a\n' + bytes(64))
    with pytest.raises(DataFileError, match=r"is a MATLAB v7.3 \(HDF5\) file, which scipy.io "
                                            r"cannot read; save it again with save\(FILE, "
                                            r"'-v7'\) in MATLAB$"):
        read_file(path)


@pytest.mark.parametrize(('name', 'content', 'looks'), [
    ('a.tdms', b'time,x\n0,1\n', 'text'),
    ('a.mat', b'time,x\n0,1\n', 'text'),
    ('a.csv', b'TDSm\x00\x00\x00\x00', 'a TDMS file'),
    ('a.csv', b'\x89MCAP0\r\n', 'an MCAP bag file'),
])
def test_content_that_contradicts_the_extension(tmp_path: Path, name: str, content: bytes,
                                                looks: str) -> None:
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(DataFileError, match=rf'is not a .* file as its extension says: it '
                                            rf'looks like {looks}; rename it or give --format$'):
        read_file(path)


def test_sniffing_and_forced_format(tmp_path: Path) -> None:
    path = tmp_path / 'data.log'
    path.write_text('t,x\n0,1\n1,2\n')
    assert sniff(path) == 'csv'
    assert read_file(path).channels[0].values.tolist() == [1.0, 2.0]
    assert read_file(path, ReadOptions(format='csv')).format == 'csv'
    with pytest.raises(DataFileError, match=r"format 'xls' is unknown; use one of lvm, tdms, "
                                            r'csv, mat$'):
        read_file(path, ReadOptions(format='xls'))
