"""
Data-file cases that once failed (issue 25, item 12, and what the fuzz suite found).

Each writes one small file and runs ``sysid info`` on it; before the fixes each gave a
traceback (or crashed the process: ``mat_bad_element_type``), now each is one line.
"""
from __future__ import annotations

import io
from pathlib import Path
import struct
from typing import Any, Callable

from corpus import Case
from nptdms import ChannelObject, TdmsWriter  # type: ignore[import-untyped]
import numpy as np
import scipy.io

N = 50
U = np.sin(np.arange(N) * 0.3)
Y = np.cos(np.arange(N) * 0.3)
WAVEFORM = {'wf_increment': 0.1, 'wf_start_offset': 0.0}


def _mat(name: str, variables: dict[str, Any]) -> Callable[[Path], list[str]]:
    def write(folder: Path) -> list[str]:
        path = folder / f'{name}.mat'
        scipy.io.savemat(path, variables)
        return ['info', str(path)]
    return write


def _iddata(**fields: Any) -> dict[str, Any]:
    return {'z': {'u': U, 'y': Y, 'Ts': 0.1, **fields}}


def _mat_bytes(name: str, edit: Callable[[bytes], bytes]) -> Callable[[Path], list[str]]:
    def write(folder: Path) -> list[str]:
        buffer = io.BytesIO()
        scipy.io.savemat(buffer, _iddata())
        path = folder / f'{name}.mat'
        path.write_bytes(edit(buffer.getvalue()))
        return ['info', str(path)]
    return write


def _bad_element_type(raw: bytes) -> bytes:
    data = bytearray(raw)
    data[data.index(struct.pack('<II', 9, 8 * N))] = 0xe8  # u's miDOUBLE tag
    return bytes(data)


def _tdms(name: str, *channels: Any) -> Callable[[Path], list[str]]:
    def write(folder: Path) -> list[str]:
        path = folder / f'{name}.tdms'
        with TdmsWriter(path) as writer:
            writer.write_segment(list(channels))
        return ['info', str(path)]
    return write


def _text(name: str, text: str, *options: str) -> Callable[[Path], list[str]]:
    def write(folder: Path) -> list[str]:
        path = folder / name
        path.write_text(text)
        return ['info', str(path), *options]
    return write


LVM = ('LabVIEW Measurement\t\nWriter_Version\t2\nReader_Version\t2\nSeparator\tTab\n'
       'Decimal_Separator\t.\nMulti_Headings\tNo\nX_Columns\tNo\nTime_Pref\tAbsolute\n'
       'Operator\tx\nDate\t2024/05/01\nTime\t{time}\n***End_of_Header***\t\n\n'
       'Channels\t1\t\nSamples\t3\t\nDate\t2024/05/01\t\nTime\t{time}\t\n'
       'Y_Unit_Label\tV\t\nX_Dimension\tTime\t\nX0\t0\t\nDelta_X\t0.1\t\n'
       '***End_of_Header***\t\t\nX_Value\ty\tComment\n\t1\n\t2\n\t3\n')

def _lvm_nan_cells(folder: Path) -> list[str]:
    """'nan' in two cells of the synthetic LVM: the FOPDT refinement met T below dt/745."""
    from test_fuzz_datafiles import FIT, lvm_texts, mutate_lines
    raw, _ = lvm_texts()[0]
    path = folder / 'run.lvm'
    path.write_text(mutate_lines(raw.decode('latin-1'), [(0, 325, 'nan'), (2, 319, 'nan')]))
    return ['fit', str(path), *FIT]


CASES = [
    # math domain error in the FOPDT Jacobian (log of exp(-dt/T) = 0), found in a
    # fresh-clone run of the fuzz suite.
    Case('lvm_nan_cells_fopdt_fit', _lvm_nan_cells),
    Case('mat_ts_string', _mat('ts', _iddata(Ts='abc')), 'Ts must be a number'),
    Case('mat_ts_empty', _mat('ts', _iddata(Ts=np.zeros(0))), 'Ts must be a number'),
    Case('mat_ts_vector', _mat('ts', _iddata(Ts=np.array([0.1, 0.2]))), 'Ts must be a number'),
    Case('mat_tstart_string', _mat('t0', _iddata(Tstart='abc')), 'Tstart must be a number'),
    Case('mat_tstart_empty', _mat('t0', _iddata(Tstart=np.zeros(0))),
         'Tstart must be a number'),
    Case('mat_sampling_instants_string', _mat('si', _iddata(SamplingInstants='abc')),
         'SamplingInstants must be a list of numbers'),
    Case('mat_t_string', _mat('t', {'run': {'t': 'abc', 'level': Y}}),
         't must be a list of numbers'),
    Case('mat_truncated_header', _mat_bytes('cut', lambda raw: raw[:10]), ''),
    Case('mat_truncated_tag', _mat_bytes('cut', lambda raw: raw[:60]), ''),
    Case('mat_bad_element_type', _mat_bytes('bad', _bad_element_type),
         'which MAT-files do not have'),
    Case('tdms_wf_increment_string', _tdms('wf', ChannelObject(
        'g', 'y', U, properties={**WAVEFORM, 'wf_increment': 'abc'})),
        'wf_increment must be a number'),
    Case('tdms_wf_start_offset_string', _tdms('wf', ChannelObject(
        'g', 'y', U, properties={**WAVEFORM, 'wf_start_offset': 'abc'})),
        'wf_start_offset must be a number'),
    Case('tdms_wf_start_time_string', _tdms('wf', ChannelObject(
        'g', 'y', U, properties={**WAVEFORM, 'wf_start_time': 'abc'})),
        'wf_start_time must be a TDMS timestamp'),
    Case('tdms_missing_offset', _tdms('wf', ChannelObject(
        'g', 'y', U, properties={'wf_increment': 0.1})), ''),
    Case('tdms_string_time_channel', _tdms('st', ChannelObject('g', 'time', np.array(['a'] * N)),
                                           ChannelObject('g', 'y', U)),
         "time channel 'time' must be a list of numbers"),
    Case('tdms_empty_timestamp_channel', _tdms(
        'et', ChannelObject('g', 'time', np.zeros(0, 'datetime64[us]')),
        ChannelObject('g', 'y', np.zeros(0))), ''),
    Case('csv_time_ns_1e300', _text('run.csv', 't [ns],y\n1e300,1\n2e300,2\n'), 'beyond'),
    Case('csv_iso_year_9999', _text('run.csv', 't,y\n9999-12-31T23:59:59,1\n'
                                               '9999-12-31T23:59:59.5,2\n'), 'beyond'),
    Case('csv_field_over_131072', _text('run.csv', 't,y\n0,' + 'x' * 200_000 + '\n1,2\n'),
         "'x"),
    Case('lvm_huge_hours', _text('run.lvm', LVM.format(time='99999999999999999999:00:00')),
         ''),
    Case('lvm_no_numbers', _text('run.lvm', LVM.format(time='12:00:00').split('X_Value')[0]
                                 + 'X_Value\ty\tComment\n\t\n'), ''),
]
