"""
MATLAB ``.mat`` files (v4 to v7), read with ``scipy.io.loadmat``.

What is recognized, per variable:

- a struct with ``t``, ``values`` (N, k) and ``names`` (k strings), optionally ``topic``:
  what ``sysid convert BAG --out x.mat`` writes, one struct per topic;
- an ``iddata``-like struct with ``y`` (and usually ``u``) and ``Ts``: channels from
  ``OutputName``/``InputName`` (else ``y``, ``u``, or ``y1``, ``y2``... for several
  columns), units from ``OutputUnit``/``InputUnit``, times ``Tstart + k * Ts`` (``Tstart``
  0 when absent) or ``SamplingInstants``. A real MATLAB ``iddata`` object is a class
  instance that scipy cannot read; ``s = struct(z)`` or saving ``z.u``, ``z.y``, ``z.Ts``
  makes it readable;
- any other struct with a ``t``/``time`` field: its numeric fields of the same length;
- top-level numeric vectors and (N, k) arrays of the same length, with a top-level
  ``t``/``time`` variable (or ``--time-column``); or, with a sample period (a top-level
  1x1 ``Ts``, as identification benchmark files store it, or ``--dt``), vectors of any
  lengths, each timed from 0 (``uEst``, ``yEst``, ``uVal``, ``yVal``: two records in one
  file).

MATLAB v7.3 files are HDF5 files that scipy does not read; they are refused with a message
(h5py, which could read them, is not a dependency of this package).

Before scipy reads a level-5 file, :func:`_check_tags` walks its data elements: scipy's
compiled reader (1.17) indexes a table by the element type without a bounds check, so one
corrupted type byte crashed the process (SIGSEGV or SIGBUS, found by the fuzz suite).
"""
from __future__ import annotations

from dataclasses import replace
import io
from pathlib import Path
import struct
from typing import Any
import zlib

import numpy as np
from numpy.typing import NDArray
import scipy.io

from sysid.datafiles.channels import (
    Channel,
    DataFile,
    MIN_TIME_STEP_S,
    ReadOptions,
    times_checked,
)
from sysid.errors import DataFileError
from sysid.timebase import MAX_TIME_S
from sysid.userfiles import field_number, field_vector, library_errors, read_bytes

__all__ = ['MAGIC', 'read_mat']

#: The text header of a level-5 MAT-file (v5, v6, v7 and the v7.3 HDF5 variant) starts so.
MAGIC = b'MATLAB '
Array = NDArray[np.float64]
TIME_NAMES = ('t', 'time', 'Time', 'T')
#: The data element types of a level-5 MAT-file (miINT8 ... miUTF32; 8, 10 and 11 unused).
_ELEMENT_TYPES = frozenset({1, 2, 3, 4, 5, 6, 7, 9, 12, 13, 14, 15, 16, 17, 18})
_MATRIX, _COMPRESSED = 14, 15
#: Largest compressed variable unpacked to check it [bytes].
MAX_UNPACKED_BYTES = 2**30


def _check_tags(data: bytes, order: str, source: str, depth: int = 0) -> None:
    """Raise DataFileError at the first element whose type or length is not MAT-file."""
    at = 0
    while at + 8 <= len(data):
        mdtype, nbytes = struct.unpack_from(order + 'II', data, at)
        if mdtype >> 16:  # a small data element: its length and type in one word
            mdtype, nbytes, size = mdtype & 0xFFFF, mdtype >> 16, 8
        else:  # padded to 8 bytes, but for compressed elements
            size = 8 + nbytes + (0 if mdtype == _COMPRESSED else -nbytes % 8)
        if mdtype not in _ELEMENT_TYPES:
            raise DataFileError(f'{source}: the data element at byte {at} has type {mdtype}, '
                                'which MAT-files do not have; the file is damaged')
        if size - (-nbytes % 8 if size > 8 else 0) > len(data) - at:  # its padding may be cut
            raise DataFileError(f'{source}: the data element at byte {at} claims {nbytes} '
                                f'bytes, {len(data) - at - 8} follow; the file is truncated '
                                'or damaged')
        body = data[at + 8:at + 8 + nbytes] if size > 8 else b''
        if mdtype == _COMPRESSED:
            unpack = zlib.decompressobj()
            try:
                body = unpack.decompress(body, MAX_UNPACKED_BYTES)
            except zlib.error as err:
                raise DataFileError(f'{source}: the compressed element at byte {at} is '
                                    f'damaged ({err})') from err
            if unpack.unconsumed_tail:
                raise DataFileError(f'{source}: a compressed variable unpacks to more than '
                                    f'{MAX_UNPACKED_BYTES >> 20} MiB')
        if mdtype in (_MATRIX, _COMPRESSED) and depth < 64:
            _check_tags(body, order, source, depth + 1)
        elif mdtype in (_MATRIX, _COMPRESSED):
            raise DataFileError(f'{source}: variables nested more than 64 deep')
        at += size


def _check_level5(raw: bytes, source: str) -> None:
    """Check the data elements of a level-5 file (header 'IM' or 'MI' at byte 126)."""
    marker = raw[126:128]
    if len(raw) >= 128 and marker in (b'IM', b'MI') and raw[124:126] in (b'\x00\x01',
                                                                          b'\x01\x00'):
        _check_tags(raw[128:], '<' if marker == b'IM' else '>', source)


def _strings(value: Any) -> list[str]:
    """Return a MATLAB char or cellstr as a list of str."""
    if isinstance(value, str):
        return [value]
    return [str(v) for v in np.ravel(np.asarray(value, dtype=object))]


def _columns(value: Any) -> Array | None:
    """Return a real numeric array as (N, k) floats, None when it is not real numbers."""
    array = np.asarray(value)
    # Complex data are not real numbers: their imaginary part would be dropped silently.
    if array.dtype.kind not in 'biuf':
        return None
    array = array.astype(np.float64)
    if array.ndim <= 1:
        return array.reshape(-1, 1)
    return array.reshape(array.shape[0], int(np.prod(array.shape[1:])))


def _names(base: str, k: int, given: Any) -> list[str]:
    """Channel names: the given ones when there are k, else base, base1, base2..."""
    if given is not None:
        names = _strings(given)
        if len(names) == k and all(names):
            return names
    return [base] if k == 1 else [f'{base}{i + 1}' for i in range(k)]


def _read(path: Path) -> dict[str, Any]:
    """Load the variables; DataFileError for v7.3 and for files scipy cannot read."""
    raw = read_bytes(path, 'data file')
    if raw.startswith(b'MATLAB 7.3') or raw[:8] == b'\x89HDF\r\n\x1a\n':
        raise DataFileError(f'{path} is a MATLAB v7.3 (HDF5) file, which scipy.io cannot '
                            "read; save it again with save(FILE, '-v7') in MATLAB")
    _check_level5(raw, str(path))
    try:
        with library_errors(str(path), 'reading it as a MATLAB .mat file'):
            data = scipy.io.loadmat(io.BytesIO(raw), simplify_cells=True)
    except DataFileError as err:
        if isinstance(err.__cause__, NotImplementedError):
            raise DataFileError(f'{path}: {err.__cause__}; save it again with -v7') from err
        raise
    return {name: value for name, value in data.items() if not name.startswith('__')}


def _sysid_struct(name: str, s: dict[str, Any], path: Path) -> list[Channel]:
    """Channels of a struct written by sysid convert: t, values (N, k), names, topic."""
    values = _columns(s['values'])
    t = field_vector(f'{path}, struct {name}', 't', s['t'])
    if values is None or values.shape[0] != t.size:
        raise DataFileError(f'{path}, struct {name}: values must be (N, k) numbers with N = '
                            f'len(t) = {t.size}')
    group = str(s.get('topic', name)) or name
    names = _names('data', values.shape[1], s.get('names'))
    t = times_checked(t, f'{path}, struct {name}')
    return [Channel(n, group, '', t, values[:, i]) for i, n in enumerate(names)]


def _iddata(name: str, s: dict[str, Any], options: ReadOptions, path: Path) -> list[Channel]:
    """Channels of an iddata-like struct: y, u, Ts, Tstart, names and units."""
    parts = []
    for key, base, names_key, units_key in (('u', 'u', 'InputName', 'InputUnit'),
                                            ('y', 'y', 'OutputName', 'OutputUnit')):
        if key in s:
            array = _columns(s[key])
            if array is None:
                raise DataFileError(f'{path}, struct {name}: field {key} is not real '
                                    'numbers')
            names = _names(base, array.shape[1], s.get(names_key))
            units = _strings(s[units_key]) if units_key in s else []
            units = units if len(units) == len(names) else [''] * len(names)
            parts += [(n, unit, array[:, i]) for i, (n, unit) in enumerate(zip(names, units))]
    rows = parts[0][2].size
    if any(values.size != rows for _, _, values in parts):
        raise DataFileError(f'{path}, struct {name}: u and y have different lengths')
    where = f'{path}, struct {name}'
    if 'SamplingInstants' in s:
        t = field_vector(where, 'SamplingInstants', s['SamplingInstants'], rows)
    else:
        if 'Ts' not in s and options.dt is None:
            raise DataFileError(f'{where} has u, y but no Ts; give --dt')
        ts = field_number(where, 'Ts', s.get('Ts', options.dt), MIN_TIME_STEP_S, MAX_TIME_S)
        t0 = field_number(where, 'Tstart', s.get('Tstart', 0.0), -MAX_TIME_S, MAX_TIME_S)
        t = (t0 + np.arange(rows) * ts).astype(np.float64)
    t = times_checked(t, where)
    return [Channel(n, name, unit, t, values) for n, unit, values in parts]


def _with_time(group: str, variables: dict[str, Any], t_key: str | None,
               options: ReadOptions, path: Path, problems: list[str]) -> list[Channel]:
    """Channels of numeric variables (or struct fields) that share a time vector or dt."""
    if t_key is not None:
        t = field_vector(f'{path}, {group}', t_key, variables[t_key])
    elif options.dt is not None:
        lengths = [a.shape[0] for a in map(_columns, variables.values()) if a is not None]
        t = np.arange(max(lengths, default=0)) * options.dt
    else:
        raise DataFileError(f'{path}: {group} has no time vector (t or time) and no Ts; give '
                            f'--dt or --time-column; its variables: {", ".join(variables)}')
    t = times_checked(t, f'{path}, {group} time {t_key or "from the sample period"}')
    channels = []
    for key, value in variables.items():
        if key == t_key:
            continue
        array = _columns(value)
        if array is None:
            continue
        times = t
        if array.shape[0] != t.size and t_key is None:  # a sample period: its own time
            times = t[:array.shape[0]]
        elif array.shape[0] != t.size:
            problems.append(f'{key} has {array.shape[0]} rows, the time {t.size}; skipped')
            continue
        names = _names(key, array.shape[1], None)
        channels += [Channel(n, group, '', times, array[:, i]) for i, n in enumerate(names)]
    return channels


def _sample_period(plain: dict[str, Any], options: ReadOptions, path: Path,
                   problems: list[str]) -> ReadOptions:
    """Take a top-level 1x1 ``Ts`` as the sample period (``--dt`` wins, said)."""
    value = plain.get('Ts')
    if value is None or np.size(value) != 1:
        return options
    del plain['Ts']
    ts = field_number(str(path), 'Ts', value, MIN_TIME_STEP_S, MAX_TIME_S)
    if options.dt is not None:
        if options.dt != ts:
            problems.append(f'--dt {options.dt:g} s used, not the file\'s Ts {ts:g} s')
        return options
    return replace(options, dt=ts)


def _time_key(variables: dict[str, Any], options: ReadOptions) -> str | None:
    """Return the name of the time variable or field, None when there is none."""
    if options.time_column is not None and options.time_column in variables:
        return options.time_column
    return next((key for key in TIME_NAMES if key in variables), None)


def read_mat(path: Path, options: ReadOptions) -> DataFile:
    """
    Read a MATLAB ``.mat`` file (v4 to v7).

    Parameters
    ----------
    path : pathlib.Path
        The file.
    options : ReadOptions
        ``dt`` [s] for data without times; ``time_column`` names the time variable.

    Returns
    -------
    DataFile
        Channels grouped by struct (the struct's name, or its ``topic`` field); top-level
        arrays in the group named after the file.

    Raises
    ------
    DataFileError
        A v7.3 file, a file scipy cannot read, data without times, or no numeric data.

    """
    variables = _read(path)
    channels: list[Channel] = []
    problems: list[str] = []
    plain: dict[str, Any] = {}
    for name, value in variables.items():
        if isinstance(value, dict):
            if {'t', 'values'} <= value.keys():
                channels += _sysid_struct(name, value, path)
            elif 'y' in value and ('Ts' in value or 'u' in value):
                channels += _iddata(name, value, options, path)
            elif (key := _time_key(value, options)) is not None:
                channels += _with_time(name, value, key, options, path, problems)
            else:
                problems.append(f'struct {name} has no t, values or iddata fields (u, y, Ts); '
                                'skipped')
        elif _columns(value) is not None:
            plain[name] = value
        else:
            problems.append(f'variable {name} is not real numbers; skipped')
    options = _sample_period(plain, options, path, problems)
    if plain and (list(plain) != [_time_key(plain, options)]):
        channels += _with_time(path.name, plain, _time_key(plain, options), options, path,
                               problems)
    if not channels:
        raise DataFileError(f'{path} holds no numeric data sysid can use; its variables: '
                            f'{", ".join(variables) or "none"}')
    return DataFile(path, 'mat', tuple(channels), problems=tuple(problems))
