"""
CSV (and other delimited text) files: a header row, then one row per sample.

The standard library does the text work: ``csv.Sniffer`` guesses the separator among tab,
``;``, ``,`` and ``|`` (or ``--separator`` says it) and ``csv.reader`` splits the rows,
quotes included. What it has no notion of is done here:

- the decimal mark: ``','`` when the separator is not a comma and the numbers are written
  with a decimal comma (``1,5``), else ``'.'`` (or ``--decimal``);
- the time column: ``--time-column NAME``, else the first column named ``time``, ``t``,
  ``timestamp``, ``seconds`` or ``x_value`` (case and a ``[unit]`` suffix ignored), else
  ``--dt``; a ``[ms]``/``[us]``/``[ns]`` unit scales it to seconds; times of 1e9 s and
  more are seconds since the epoch (2001 or later) and become the start time, read to the
  nanosecond; ISO 8601 date-times (``2024-05-01T12:00:00.5Z``) are read as UTC;
- units: a ``[unit]`` suffix of the column name (``level [m]``);
- groups: a column named ``GROUP:NAME`` (what ``sysid convert BAG --out x.csv`` writes,
  ``/plant/input:pump``) belongs to group GROUP; in a group, rows where all its columns
  are empty are not samples of that group (another group's stamp) and are left out.

Lines starting with ``#`` before the header are comments. Empty cells are NaN.

Limits (the reader contract, :mod:`sysid.userfiles`): a file of at most
:data:`~sysid.datafiles.channels.MAX_TEXT_DATA_BYTES`, lines of at most
:data:`~sysid.userfiles.MAX_CSV_FIELD` characters (Python's csv module stops at 131072 by
default), times within the time base (:data:`sysid.timebase.MAX_TIME_S`, years 1677 to
2262 for absolute ones).
"""
from __future__ import annotations

from collections.abc import Iterable, Iterator
import contextlib
import csv
from datetime import datetime, timezone
from decimal import Decimal, InvalidOperation
import math
from pathlib import Path
import re

import numpy as np
from numpy.typing import NDArray

from sysid.datafiles.channels import (
    Channel,
    DataFile,
    MAX_TEXT_DATA_BYTES,
    ReadOptions,
    times_checked,
)
from sysid.datafiles.lvm import decode_text
from sysid.errors import DataFileError, SysidError
from sysid.timebase import in_time_range, NS_PER_S, to_ns, to_seconds
from sysid.userfiles import library_errors, MAX_CSV_FIELD, read_bytes

__all__ = ['TIME_NAMES', 'read_csv', 'sniff_sample', 'split_rows',
           'split_unit']

#: Most characters of the first lines that csv.Sniffer looks at (its regular expressions
#: are slow on long lines).
_SNIFF_CHARS = 2**16

Array = NDArray[np.float64]
#: Column names (lower case, unit removed) taken as the time column.
TIME_NAMES = ('time', 't', 'timestamp', 'seconds', 'x_value')
_SCALE = {'': 1.0, 's': 1.0, 'sec': 1.0, 'ms': 1e-3, 'us': 1e-6, 'µs': 1e-6, 'ns': 1e-9}
_UNIT = re.compile(r'^(.*?)\s*\[([^\]]*)\]\s*$')
_DECIMAL_COMMA = re.compile(r'^[+-]?\d+,\d+([eE][+-]?\d+)?$')
_EPOCH_S = 1e9


def split_unit(header: str) -> tuple[str, str]:
    """Split ``'level [m]'`` into ``('level', 'm')``; ``('level', '')`` without a unit."""
    match = _UNIT.match(header)
    return (match.group(1).strip(), match.group(2).strip()) if match else (header.strip(), '')


def sniff_sample(lines: list[str], count: int = 20) -> str:
    """Join the first ``count`` lines, cut to what csv.Sniffer reads in bounded time."""
    return '\n'.join(lines[:count])[:_SNIFF_CHARS]


@contextlib.contextmanager
def _field_limit() -> Iterator[None]:
    """Let csv read fields up to MAX_CSV_FIELD characters (its default is 131072)."""
    previous = csv.field_size_limit(MAX_CSV_FIELD)
    try:
        yield
    finally:
        csv.field_size_limit(previous)


def split_rows(numbered: Iterable[tuple[int, str]], delimiter: str, source: str,
               error: type[SysidError] = DataFileError) -> list[list[str]]:
    """
    Split text lines into fields with csv.reader, one row per line of MAX_CSV_FIELD at most.

    Parameters
    ----------
    numbered : iterable of (int, str)
        The lines with their line numbers in the file (for the message).
    delimiter : str
        The field separator.
    source : str
        The file as the message names it ('data file run.csv').
    error : type
        The SysidError subclass raised.

    """
    numbered = list(numbered)
    for number, line in numbered:
        if len(line) > MAX_CSV_FIELD:
            raise error(f'{source}, line {number} is longer than {MAX_CSV_FIELD} characters, '
                        'the most read from one line; is it the right file?')
    rows: list[list[str]] = []
    with _field_limit(), library_errors(source, 'splitting it into fields', error):
        reader = csv.reader([line for _, line in numbered], delimiter=delimiter)
        for row in reader:
            # One row per line: csv would join a line with an unclosed quote to the next.
            if reader.line_num != len(rows) + 1:
                raise error(f'{source}, line {numbered[len(rows)][0]}: a quoted field is not '
                            'closed on its line; close the quote or remove it')
            rows.append(row)
    return rows


def _separator(sample: str, path: Path) -> str:
    """Guess the field separator of the first lines."""
    try:
        return csv.Sniffer().sniff(sample, delimiters='\t;,|').delimiter
    except csv.Error:
        first = sample.splitlines()[0] if sample else ''
        found = [sep for sep in '\t;,|' if sep in first]
        if len(found) == 1:
            return found[0]
        raise DataFileError(f'{path}: cannot tell the field separator of the header '
                            f'{first[:60]!r}; give --separator') from None


def _decimal(rows: list[list[str]], sep: str) -> str:
    """Tell the decimal mark from the data cells."""
    if sep == ',':
        return '.'
    cells = (cell.strip() for row in rows[:50] for cell in row)
    return ',' if any(_DECIMAL_COMMA.match(cell) for cell in cells) else '.'


def _number(cell: str, decimal: str, where: str) -> float:
    """Parse one cell; NaN when empty; DataFileError naming the cell otherwise."""
    text = cell.strip()
    if not text:
        return math.nan
    try:
        return float(text.replace(decimal, '.') if decimal != '.' else text)
    except ValueError:
        raise DataFileError(f'{where}: {cell!r} is not a number (decimal mark '
                            f'{decimal!r}; give --decimal if that is wrong)') from None


def _time_index(names: list[str], options: ReadOptions, path: Path) -> int | None:
    """Return the index of the time column, None when there is none (times from dt)."""
    bare = [split_unit(name)[0] for name in names]
    if options.time_column is not None:
        for index, (name, base) in enumerate(zip(names, bare)):
            if options.time_column in (name, base):
                return index
        raise DataFileError(f'{path} has no column {options.time_column!r} for the times; its '
                            f'columns: {", ".join(repr(n) for n in names)}')
    if options.dt is not None:
        return None
    for index, base in enumerate(bare):
        if base.lower() in TIME_NAMES:
            return index
    raise DataFileError(f'{path} has no time column (named {", ".join(TIME_NAMES)}); give '
                        f'--time-column NAME or --dt S; its columns: '
                        f'{", ".join(repr(n) for n in names)}')


def _times(cells: list[str], header: str, decimal: str,
           path: Path) -> tuple[Array, int | None, str]:
    """Return relative times [s], the start [ns since the epoch] or None, and a note."""
    unit = split_unit(header)[1].lower()
    if unit not in _SCALE:
        raise DataFileError(f'{path}: time column {header!r} has unit {unit!r}; use s, ms, '
                            'us or ns')
    first = cells[0].strip() if cells else ''
    try:
        _number(first, decimal, '')
    except DataFileError:
        return _iso_times(cells, header, path)
    scale = _SCALE[unit]
    t = np.array([_number(c, decimal, f'{path}, column {header!r}, row {i + 1}') * scale
                  for i, c in enumerate(cells)], dtype=np.float64)
    if t.size and math.isfinite(t[0]) and t[0] >= _EPOCH_S:
        # Seconds since the epoch: read to the ns exactly (a float of 1.7e9 s resolves
        # only ~0.2 us) and keep the first as the start; first checked to be finite
        # times within the time base, which the exact reading below relies on.
        times_checked(t, f'{path}, column {header!r}')
        try:
            ns = [int(Decimal(c.strip().replace(decimal, '.')) * Decimal(scale) * NS_PER_S)
                  for c in cells]
        except InvalidOperation:
            ns = [to_ns(x) for x in t.tolist()]
        start = ns[0]
        return (np.array([to_seconds(x - start) for x in ns], dtype=np.float64), start,
                f'the time column {header!r} read as seconds since the epoch (UTC)')
    return t, None, ''


def _iso_times(cells: list[str], header: str, path: Path) -> tuple[Array, int | None, str]:
    """Read ISO 8601 date-times (UTC unless they state a zone) as relative times and start."""
    ns = []
    for row, cell in enumerate(cells, 1):
        try:
            stamp = datetime.fromisoformat(cell.strip().replace('Z', '+00:00'))
        except ValueError:
            raise DataFileError(f'{path}, column {header!r}, row {row}: {cell!r} is neither a '
                                'number nor an ISO 8601 date-time') from None
        if stamp.tzinfo is None:
            stamp = stamp.replace(tzinfo=timezone.utc)
        delta = stamp - datetime(1970, 1, 1, tzinfo=timezone.utc)
        ns.append((delta.days * 86400 + delta.seconds) * NS_PER_S + delta.microseconds * 1000)
        if not in_time_range(ns[-1]):
            raise DataFileError(f'{path}, column {header!r}, row {row}: {cell.strip()!r} is '
                                'beyond the years 1677 to 2262 that the time base (int64 ns) '
                                'holds')
    start = ns[0]
    return (np.array([to_seconds(x - start) for x in ns], dtype=np.float64), start,
            f'the time column {header!r} read as ISO 8601 date-times (UTC unless stated)')


def read_csv(path: Path, options: ReadOptions) -> DataFile:
    """
    Read a CSV file with a header row.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    options : ReadOptions
        ``separator``, ``decimal``, ``time_column`` and ``dt`` [s] override detection.

    Returns
    -------
    DataFile
        One channel per column but the time column; group from a ``GROUP:`` prefix, else
        the file name.

    Raises
    ------
    DataFileError
        No header or no rows, ragged rows, cells that are not numbers, no time column and
        no ``dt``, or times that do not increase.

    """
    text = decode_text(read_bytes(path, 'data file', MAX_TEXT_DATA_BYTES))
    numbered = [(number, line) for number, line in enumerate(text.splitlines(), 1)
                if line.strip()]
    while numbered and numbered[0][1].lstrip().startswith('#'):
        numbered.pop(0)
    if len(numbered) < 2:
        raise DataFileError(f'{path} has no header row and data rows')
    lines = [line for _, line in numbered]
    sep = options.separator or _separator(sniff_sample(lines), path)
    rows = split_rows(numbered, sep, str(path))
    header = [name.strip() for name in rows[0]]
    data = rows[1:]
    for number, row in enumerate(data, 2):
        if len(row) != len(header):
            raise DataFileError(f'{path}, data line {number}: {len(row)} fields where the '
                                f'header has {len(header)} (separator {sep!r}): ragged rows')
    decimal = options.decimal or _decimal(data, sep)
    time_index = _time_index(header, options, path)
    start: int | None = None
    note = ''
    if time_index is None:
        t_all = np.arange(len(data)) * float(options.dt)  # type: ignore[arg-type]
    else:
        t_all, start, note = _times([row[time_index] for row in data], header[time_index],
                                    decimal, path)
    columns: list[tuple[str, str, str, Array]] = []
    for index, name in enumerate(header):
        if index == time_index:
            continue
        group, sep_found, channel = name.partition(':')
        if not sep_found:
            group, channel = path.name, name
        base, unit = split_unit(channel)
        values = np.array([_number(row[index], decimal, f'{path}, column {name!r}, row '
                                                         f'{number}')
                           for number, row in enumerate(data, 1)], dtype=np.float64)
        columns.append((group, base, unit, values))
    if not columns:
        raise DataFileError(f'{path} has only a time column')
    channels = []
    for group in dict.fromkeys(c[0] for c in columns):
        members = [c for c in columns if c[0] == group]
        rows_of_group = np.ones(len(data), dtype=bool)
        if group != path.name:
            rows_of_group = np.any(np.isfinite(np.column_stack([c[3] for c in members])), axis=1)
        t = times_checked(t_all[rows_of_group], f'{path}, group {group!r}')
        channels += [Channel(base, group, unit, t, values[rows_of_group])
                     for _, base, unit, values in members]
    return DataFile(path, 'csv', tuple(channels), start_ns=start, start_note=note)
