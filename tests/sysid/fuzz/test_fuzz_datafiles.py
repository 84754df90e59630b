"""
Fuzz the data-file readers: malformed .mat, .tdms, .lvm, .csv and excitation CSV files.

Each test writes a file that hypothesis made (wrong types in every field, non-finite and
huge numbers, empty and huge values, truncations and byte patches of a valid file, text
mutations of real LabVIEW files, non-UTF-8 text, ragged rows) into a temporary folder and
runs ``sysid info FILE`` on it, then ``sysid fit FILE --input u --output y`` when the file
was readable, under the fuzz contract of harness.py (exit 0, or one ``sysid: error:`` line,
within 20 s and 4 GiB). The plant's excitation reader is called directly: a SysidError of
one line or a valid signal. FUZZ_EXAMPLES examples per reader (200 in make test).
"""
from __future__ import annotations

from functools import lru_cache
import io
from pathlib import Path
import tempfile
from typing import Any, Callable

from harness import _bounded, assert_clean  # _bounded: the same time and memory bound
from hypothesis import given, HealthCheck, reject, settings
from hypothesis import strategies as st
from nptdms import ChannelObject, TdmsWriter  # type: ignore[import-untyped]
import numpy as np
import scipy.io

from sysid.errors import SysidError
from sysid.io.excitation_file import read_excitation_csv
from sysid.userfiles import MAX_CSV_FIELD

from support import FUZZ_EXAMPLES, SHARED

FUZZ = settings(max_examples=FUZZ_EXAMPLES, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
N = 50
DT = 0.1
_RNG = np.random.default_rng(25)
U = np.where(_RNG.random(N) < 0.5, -1.0, 1.0)  # PRBS-like: the fit has something to find
Y = np.convolve(U, 0.2 * 0.8 ** np.arange(N))[:N]
T = np.arange(N) * DT
FIT = ['--input', 'u', '--output', 'y']


def check(path: Path, fit: list[str] | None = FIT, extra: list[str] | None = None) -> None:
    """``sysid info PATH``, then ``sysid fit`` when it read, under the fuzz contract."""
    extra = extra or []
    outcome = assert_clean(['info', str(path), *extra])
    if outcome.code == 0 and fit is not None:
        assert_clean(['fit', str(path), *fit, *extra])


def in_folder(write: Callable[[Path], Path | None], fit: list[str] | None = FIT,
              extra: list[str] | None = None) -> None:
    """Write a file into a fresh temporary folder and check it."""
    with tempfile.TemporaryDirectory() as folder:
        path = write(Path(folder))
        if path is not None:
            check(path, fit, extra)


def patched(raw: bytes, cut: int, at: int, patch: bytes) -> bytes:
    """Overwrite ``patch`` at ``at``, then cut at ``cut`` (both taken modulo the length)."""
    data = bytearray(raw)
    at %= len(data)
    data[at:at + len(patch)] = patch
    return bytes(data[:cut % (len(data) + 1)])


# --- values of every type, for any field ---------------------------------------------

ODD_FLOATS = st.sampled_from([0.0, -0.0, 1.0, -1.0, float('nan'), float('inf'), -float('inf'),
                              1e300, -1e300, 1e-300, 5e-324, 1e9, 1.7e9, 2**63, 1e-9])
FLOATS = st.one_of(ODD_FLOATS, st.floats(-10, 10))


def float_arrays(rows: int) -> st.SearchStrategy[Any]:
    shapes = st.sampled_from([(rows,), (rows, 1), (1, rows), (rows, 2), (0,), (0, 0), (2, 2),
                              (rows + 1,), (1,), (1, 1), (3, 2, 2)])
    return shapes.flatmap(lambda shape: st.lists(
        FLOATS, min_size=int(np.prod(shape)), max_size=int(np.prod(shape))).map(
        lambda values: np.array(values, dtype=np.float64).reshape(shape)))


WRONG = st.one_of(
    st.text(max_size=6), FLOATS, st.integers(-2**62, 2**62), st.booleans(),
    float_arrays(N), st.just(np.zeros(0)), st.just(np.zeros((0, 3))),
    st.lists(st.text('abcuy', max_size=3), max_size=3),
    st.just({'a': 1.0, 'b': 'x'}), st.just(np.arange(N) + 1j), st.just(np.ones(N, bool)),
    st.just(np.arange(N, dtype=np.int8)), st.just(np.array(['1'] * N)))


def field(good: Any) -> st.SearchStrategy[Any]:
    """A field's good value, a wrong one, or absent (None)."""
    return st.one_of(st.just(good), WRONG, st.none())


def fields(good: dict[str, Any]) -> st.SearchStrategy[dict[str, Any]]:
    """A struct of the good fields, each kept, made wrong or left out."""
    return st.fixed_dictionaries({key: field(value) for key, value in good.items()}).map(
        lambda chosen: {key: value for key, value in chosen.items() if value is not None})


# --- MATLAB --------------------------------------------------------------------------

MAT_LAYOUTS: dict[str, dict[str, Any]] = {
    'iddata': {'u': U, 'y': Y, 'Ts': DT, 'Tstart': 0.0, 'SamplingInstants': T,
               'InputName': 'u', 'OutputName': 'y', 'InputUnit': 'V', 'OutputUnit': 'm'},
    'sysid': {'t': T, 'values': np.column_stack([U, Y]), 'names': ['u', 'y'],
              'topic': 'plant'},
    'timed': {'t': T, 'u': U, 'y': Y},
}


def mat_variables() -> st.SearchStrategy[dict[str, Any]]:
    structs = st.sampled_from(sorted(MAT_LAYOUTS)).flatmap(
        lambda layout: fields(MAT_LAYOUTS[layout]).map(lambda s: {'z': s}))
    top_level = fields({'t': T, 'u': U, 'y': Y, 'time': T})
    return st.one_of(structs, top_level)


def save_mat(path: Path, variables: dict[str, Any]) -> Path:
    try:
        scipy.io.savemat(path, variables)
    except Exception:  # noqa: BLE001 - a value scipy cannot write is not a test case
        reject()
    return path


@FUZZ
@given(variables=mat_variables(), dt=st.sampled_from([None, None, '0.1', 'nan', '1e-300']))
def test_mat_fields_of_every_type(variables: dict[str, Any], dt: str | None) -> None:
    in_folder(lambda folder: save_mat(folder / 'run.mat', variables),
              extra=['--dt', dt] if dt else None)


@lru_cache(maxsize=1)
def valid_mat() -> bytes:
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, {'z': MAT_LAYOUTS['iddata'], 't': T, 'y': Y})
    return buffer.getvalue()


@FUZZ
@given(cut=st.integers(0, 2**16), at=st.integers(0, 2**16), patch=st.binary(max_size=8))
def test_mat_truncated_and_patched(cut: int, at: int, patch: bytes) -> None:
    raw = patched(valid_mat(), cut, at, patch)
    in_folder(lambda folder: _write(folder / 'run.mat', raw))


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


# --- TDMS ----------------------------------------------------------------------------

PROPERTY_VALUES = st.one_of(
    st.text(max_size=6), FLOATS, st.integers(-2**31, 2**31 - 1), st.booleans(),
    st.sampled_from([np.datetime64('2024-05-01T12:00:00', 'us'),
                     np.datetime64('1904-01-01T00:00:00', 'us'),
                     np.datetime64('2262-04-12T00:00:00', 'us'),
                     np.datetime64('9999-12-31T00:00:00', 'us')]))
PROPERTY_KEYS = st.sampled_from(['wf_increment', 'wf_start_offset', 'wf_start_time',
                                 'wf_samples', 'unit_string', 'NI_UnitDescription'])
CHANNEL_DATA = st.one_of(
    st.just(U), st.just(Y), float_arrays(N).map(np.ravel), st.just(np.zeros(0)),
    st.just(np.arange(N, dtype=np.int32)), st.just(np.ones(N, bool)),
    st.just(np.array([str(i) for i in range(N)])), st.just(np.array(['a'] * N)),
    st.just(np.datetime64('2024-05-01T12:00:00', 'us') + np.arange(N).astype('timedelta64[ms]')),
    st.just(np.array(['2262-04-12T00:00:00'] * 2, dtype='datetime64[us]')))


def tdms_channels() -> st.SearchStrategy[list[Any]]:
    good = {'wf_increment': DT, 'wf_start_offset': 0.0}
    props = st.dictionaries(PROPERTY_KEYS, PROPERTY_VALUES, max_size=4).map(
        lambda odd: {**good, **odd})
    no_props: st.SearchStrategy[dict[str, Any]] = st.just({})
    channel = st.builds(
        lambda name, data, properties: ChannelObject('g', name, data, properties=properties),
        st.sampled_from(['u', 'y', 'time', 't', 'x']), CHANNEL_DATA,
        st.one_of(props, no_props))
    return st.lists(channel, min_size=1, max_size=4, unique_by=lambda c: c.channel)


def write_tdms(path: Path, channels: list[Any]) -> Path:
    try:
        with TdmsWriter(path) as writer:
            writer.write_segment(channels)
    except Exception:  # noqa: BLE001 - what nptdms cannot write is not a test case
        reject()
    return path


@FUZZ
@given(channels=tdms_channels(), dt=st.sampled_from([None, '0.1']))
def test_tdms_properties_of_every_type(channels: list[Any], dt: str | None) -> None:
    in_folder(lambda folder: write_tdms(folder / 'run.tdms', channels),
              extra=['--dt', dt] if dt else None)


@lru_cache(maxsize=1)
def valid_tdms() -> bytes:
    buffer = io.BytesIO()
    waveform = {'wf_increment': DT, 'wf_start_offset': 0.0,
                'wf_start_time': np.datetime64('2024-05-01T12:00:00', 'us')}
    with TdmsWriter(buffer) as writer:
        for half in (slice(0, N // 2), slice(N // 2, N)):  # two segments, two lead-ins
            writer.write_segment([ChannelObject('g', 'u', U[half], properties=waveform),
                                  ChannelObject('g', 'y', Y[half], properties=waveform)])
    return buffer.getvalue()


#: Lead-in fields of a segment: ToC (4 bytes at 4), version (4 at 8), next segment
#: offset (8 at 12), raw data offset (8 at 20); then the object count (4 at 28).
LEAD_IN_FIELDS = st.sampled_from([(4, 4), (8, 4), (12, 8), (20, 8), (28, 4)])
HUGE = st.sampled_from([0, 1, 2**31 - 1, 2**31, 2**32 - 1, 2**40, 2**62, 2**63, 2**64 - 1])


@FUZZ
@given(cut=st.integers(0, 2**14), at=st.integers(0, 2**14), patch=st.binary(max_size=8),
       lead_in=LEAD_IN_FIELDS, value=HUGE, second=st.booleans(), how=st.integers(0, 2))
def test_tdms_truncated_and_lead_in_lengths(cut: int, at: int, patch: bytes,
                                            lead_in: tuple[int, int], value: int,
                                            second: bool, how: int) -> None:
    raw = valid_tdms()
    if how == 0:  # a lead-in claiming up to 2^64 bytes (of the first or second segment)
        start = raw.index(b'TDSm', 4) if second else 0
        offset, size = lead_in
        data = bytearray(raw)
        data[start + offset:start + offset + size] = (value % 2**(8 * size)).to_bytes(
            size, 'little')
        raw = bytes(data)
    elif how == 1:
        raw = patched(raw, cut, at, patch)
    else:
        raw = raw[:cut % (len(raw) + 1)]
    in_folder(lambda folder: _write(folder / 'run.tdms', raw))


# --- LVM -----------------------------------------------------------------------------

LVM_SYNTHETIC = (
    'LabVIEW Measurement\t\nWriter_Version\t2\nReader_Version\t2\nSeparator\tTab\n'
    'Decimal_Separator\t.\nMulti_Headings\tNo\nX_Columns\tNo\nTime_Pref\tAbsolute\n'
    'Operator\tx\nDate\t2024/05/01\nTime\t12:00:00\n***End_of_Header***\t\n\n'
    f'Channels\t2\t\nSamples\t{N}\t{N}\t\nDate\t2024/05/01\t2024/05/01\t\n'
    'Time\t12:00:00\t12:00:00\t\nY_Unit_Label\tV\tm\t\nX_Dimension\tTime\tTime\t\n'
    f'X0\t0\t0\t\nDelta_X\t{DT}\t{DT}\t\n***End_of_Header***\t\t\t\nX_Value\tu\ty\tComment\n'
    + ''.join(f'\t{u:g}\t{y:.6g}\n' for u, y in zip(U, Y)))
SAMPLES = SHARED / 'labview-samples'


@lru_cache(maxsize=1)
def lvm_texts() -> list[tuple[bytes, list[str] | None]]:
    """Valid LVM files with the fit options that name two of their channels."""
    texts: list[tuple[bytes, list[str] | None]] = [(LVM_SYNTHETIC.encode(), FIT)]
    for path in sorted(SAMPLES.glob('*.lvm')):
        if path.stat().st_size < 20_000:  # the 16384-row file makes each case slow
            texts.append((path.read_bytes(), None))
    return texts


TOKENS = st.sampled_from(['nan', 'inf', '-inf', '1e400', '1e300', '-1e300', '', 'abc', '1,5',
                          '0', '-1', '99999999999999999999:00:00', '1e300:00:00', '9999/99/99',
                          '2024/05/01', '\t', 'X_Value', '***End_of_Header***', 'Segments',
                          '1e-300', 'Multi', 'No', 'Yes', '"', '\xff'])


def mutate_lines(text: str, edits: list[tuple[int, int, str]]) -> str:
    """Apply line edits: (kind, line, token); kind 0 replaces a cell, 1 deletes the line,
    2 duplicates it, 3 replaces the line with the token, 4 truncates the text there."""
    lines = text.split('\n')
    for kind, where, token in edits:
        index = where % len(lines)
        if kind == 0:
            cells = lines[index].split('\t')
            cells[where % len(cells)] = token
            lines[index] = '\t'.join(cells)
        elif kind == 1 and len(lines) > 1:
            del lines[index]
        elif kind == 2:
            lines.insert(index, lines[index])
        elif kind == 3:
            lines[index] = token
        elif kind == 4:
            lines = lines[:index]
            break
    return '\n'.join(lines)


EDITS = st.lists(st.tuples(st.integers(0, 4), st.integers(0, 10**6), TOKENS),
                 min_size=1, max_size=4)


@FUZZ
@given(which=st.integers(0, 100), edits=EDITS, encoding=st.sampled_from(
    ['utf-8', 'utf-8', 'cp1252', 'latin-1', 'utf-16']))
def test_lvm_text_mutations(which: int, edits: list[tuple[int, int, str]],
                            encoding: str) -> None:
    raw, fit = lvm_texts()[which % len(lvm_texts())]
    text = mutate_lines(raw.decode('latin-1'), edits)
    data = text.encode(encoding, errors='replace')
    in_folder(lambda folder: _write(folder / 'run.lvm', data), fit)


# --- CSV and the plant's excitation CSV ----------------------------------------------

CELL_TOKENS = st.sampled_from(['nan', 'inf', '-inf', '1e400', '1e300', '-1e300', '', 'abc',
                               '1,5', '"', '"a', '9' * 400, '2024-05-01T12:00:00Z',
                               '9999-12-31T23:59:59', '0001-01-01', '1e-300', '1.7e9',
                               '1e19', '\x00', '\ufeff'])
TIME_HEADERS = st.sampled_from(['t', 'time', 't [ms]', 't [ns]', 't [us]', 'timestamp',
                                't [h]', 'x', ''])


@st.composite
def csv_text(draw: Any, header: bool = True) -> bytes:
    """A CSV: a header (or none), N rows of t, u, y, with corrupted cells and rows."""
    sep = draw(st.sampled_from([',', ';', '\t', '|']))
    rows = draw(st.integers(0, N))
    offset = draw(st.sampled_from([0.0, 0.0, 1.7e9, 1e300]))
    table = [[f'{offset + k * DT:.10g}', f'{U[k]:g}', f'{Y[k]:.6g}'] for k in range(rows)]
    for _ in range(draw(st.integers(0, 6))):
        if table:
            row = draw(st.integers(0, len(table) - 1))
            col = draw(st.integers(0, 2))
            table[row][col] = draw(CELL_TOKENS)
    if table and draw(st.booleans()):  # a ragged row
        row = draw(st.integers(0, len(table) - 1))
        table[row] = table[row][:draw(st.integers(0, 4))] or ['']
    if table and len(table[0]) > 1 and draw(st.integers(0, 20)) == 0:  # a huge field
        table[0][1] = draw(st.sampled_from(['1' * 200_000, 'x' * (MAX_CSV_FIELD + 1)]))
    lines = [sep.join(row) for row in table]
    if header:
        names = [draw(TIME_HEADERS), draw(st.sampled_from(['u', 'g:u', 'u [V]', 'y'])), 'y']
        lines.insert(0, sep.join(names))
    if draw(st.booleans()):
        lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(['# c', '', ' '])))
    text = '\n'.join(lines)
    encoding = draw(st.sampled_from(['utf-8', 'utf-8', 'utf-8-sig', 'latin-1', 'utf-16']))
    data = text.encode(encoding, errors='replace')
    if draw(st.integers(0, 5)) == 0:
        at = draw(st.integers(0, max(len(data) - 1, 0)))
        data = data[:at] + b'\xff\xfe' + data[at:]
    return data


CSV_OPTIONS = st.sampled_from([[], [], ['--dt', '0.1'], ['--time-column', 'y'],
                               ['--separator', ';'], ['--decimal', ','], ['--format', 'csv'],
                               ['--separator', 'ab'], ['--dt', '1e-300'], ['--dt', 'inf']])


@FUZZ
@given(data=csv_text(), options=CSV_OPTIONS)
def test_csv_of_every_fault(data: bytes, options: list[str]) -> None:
    in_folder(lambda folder: _write(folder / 'run.csv', data), extra=options)


@FUZZ
@given(data=st.one_of(csv_text(), csv_text(header=False)),
       column=st.sampled_from(['', '', '0', '1', '2', 'u', 't', 'y', 'u,y', '7', 'x', ' ']),
       dt=st.sampled_from([None, DT, 1.0]), inputs=st.integers(1, 3))
def test_excitation_csv(data: bytes, column: str, dt: float | None, inputs: int) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / 'u.csv'
        path.write_bytes(data)
        try:
            with _bounded():
                played = read_excitation_csv(path, column, dt=dt, inputs=inputs)
        except SysidError as err:
            # One line naming the file, or the column option that does not fit it.
            assert '\n' not in str(err) and str(err).startswith('excitation.'), err
            return
    assert played.values.ndim == 2 and played.values.shape[1] in (1, inputs)
    assert played.values.shape[1] == len(played.columns)
    assert np.all(np.isfinite(played.values))
    assert played.time_step is None or np.isfinite(played.time_step)
