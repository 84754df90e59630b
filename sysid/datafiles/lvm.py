"""
LabVIEW Measurement (``.lvm``) files: text with a file header, then segments of channels.

The ``lvm-read`` package (``lvm_read.read_str``) splits the file into its header, its
segments, their channel headings, per-channel header rows (Samples, Date, Time,
Y_Unit_Label, X0, Delta_X) and the numbers, with the decimal mark the header states. It
reads every LabVIEW-written sample file of the project (decimal comma, multi headings,
one X column per channel, comments, empty cells), so it is used for all of that. Three
things it does not do are done here, by hand, because the library has no option for them:

- It opens files as UTF-8 and drops what does not decode, so the Latin-1/cp1252 text that
  LabVIEW writes on Windows loses characters ("Temperatura (°C)" becomes "Temperatura
  (C)"). This module decodes the bytes itself (UTF-8, else cp1252, else Latin-1) and hands
  the text to ``read_str``.
- It turns any cell it cannot parse into NaN and pads short rows with NaN, silently. The
  issue asks for a one-line error on ragged rows and on cells that are not numbers, so
  :func:`_check_rows` checks the data lines once more.
- It leaves times to the caller: here they come from the X column(s) when the file has
  them (``X_Columns`` One or Multi) and from ``X0 + k * Delta_X`` otherwise (``No``);
  segments are joined in time order, offset by their start times, and refused when their
  ``Delta_X`` differ.

Start time: the first segment's channel ``Date``/``Time`` (the waveform's t0), else the
file header's. LabVIEW writes the writing PC's local time without a zone, so it is taken
as UTC and ``start_note`` says so.
"""
from __future__ import annotations

from dataclasses import dataclass
from datetime import date as calendar_date
from decimal import Decimal, InvalidOperation, ROUND_HALF_EVEN
import math
from pathlib import Path
from typing import Any, Sequence

import lvm_read  # type: ignore[import-untyped]  # no py.typed
import numpy as np
from numpy.typing import NDArray

from sysid.datafiles.channels import (
    Channel,
    DataFile,
    MAX_TEXT_DATA_BYTES,
    ReadOptions,
    times_checked,
)
from sysid.errors import DataFileError
from sysid.timebase import in_time_range, NS_PER_S, to_seconds
from sysid.userfiles import library_errors, read_bytes

__all__ = ['MAGIC', 'decode_text', 'read_lvm']

#: Every LVM file starts with this line.
MAGIC = 'LabVIEW Measurement'
Array = NDArray[np.float64]
_EPOCH_DAY = calendar_date(1970, 1, 1).toordinal()
_START_NOTE = ("the writing PC's local time (LVM files state no time zone), taken as UTC")


def decode_text(raw: bytes) -> str:
    """Decode a text file as UTF-8, else cp1252 (LabVIEW on Windows), else Latin-1."""
    for encoding in ('utf-8-sig', 'cp1252'):
        try:
            return raw.decode(encoding)
        except UnicodeDecodeError:
            continue
    return raw.decode('latin-1')


def _number(cell: Any) -> float:
    """Return a header number lvm_read parsed (NaN for an empty cell)."""
    try:
        return float(cell)
    except (TypeError, ValueError):
        return math.nan


def _start_ns(date: str, time: str) -> int | None:
    """
    Parse LVM ``Date`` (YYYY/MM/DD) and ``Time`` (HH:MM:SS,frac) to ns since the epoch.

    None when they are not a date and time, or one beyond the time base (int64 ns).

    """
    try:
        year, month, day = (int(part) for part in date.strip().split('/'))
        hours, minutes, seconds = time.strip().replace(',', '.').split(':')
        days = calendar_date(year, month, day).toordinal() - _EPOCH_DAY
        whole = (days * 86400 + int(hours) * 3600 + int(minutes) * 60) * NS_PER_S
        second = Decimal(seconds)
        # A huge exponent (1e999999999) would make int() build a number of that many digits.
        if not second.is_finite() or second.adjusted() > 20:
            return None
        # Decimal: the header's fraction has up to 19 digits; read it to the ns exactly.
        frac = (second * NS_PER_S).to_integral_value(ROUND_HALF_EVEN)
        start = whole + int(frac)
    except (ValueError, InvalidOperation):
        return None
    return start if in_time_range(start) else None


def _check_rows(lines: Sequence[str], sep: str, decimal: str, path: Path) -> None:
    """Raise DataFileError for a ragged data row or a cell that is not a number."""
    heading: list[str] = []
    width = 0
    comment = False
    for number, line in enumerate(lines, 1):
        text = line.rstrip('\r\n')
        fields = text.split(sep)
        if fields[0] == 'X_Value':
            heading = fields
            comment = fields[-1] == 'Comment'
            width = len(fields) - comment
            continue
        if not heading or fields[0] in ('***End_of_Header***', MAGIC):
            continue
        if text in ('', sep):
            heading = []    # end of the segment, as lvm_read reads it
            continue
        extra = len(fields) - width
        if extra < 0 or extra > 1 or (extra == 1 and not comment and fields[-1].strip()):
            raise DataFileError(f'{path}, line {number}: {len(fields)} fields where the '
                                f'heading has {width} (plus an optional comment): ragged '
                                'rows; fix or remove that line')
        for column, cell in enumerate(fields[:width]):
            if cell.strip():
                try:
                    float(cell.replace(decimal, '.'))
                except ValueError:
                    raise DataFileError(f'{path}, line {number}: {cell!r} in column '
                                        f'{heading[column]!r} is not a number') from None


@dataclass
class _Column:
    """One channel of one segment: heading, unit, times and values."""

    name: str
    unit: str
    t: Array
    values: Array
    delta_x: float


def _segment_columns(seg: dict[Any, Any], x_columns: str, multi: str, path: Path,
                     problems: list[str]) -> list[_Column]:
    """Return the channels of one lvm_read segment with their times."""
    with library_errors(str(path), 'reading the numbers of a segment'):
        data = np.asarray(seg.get('data', np.zeros((0, 0))), dtype=np.float64)
    if data.ndim != 2:
        # Rows of one number each; no rows at all: no columns either.
        data = data.reshape(len(data), -1) if data.size else np.zeros((len(data), 0))
    names = list(seg.get('Channel names', []))
    # lvm_read starts its columns after the (empty) X field when X_Columns is No; the
    # per-channel header rows start at the file's second field in every mode.
    offset = 1 if x_columns == 'No' else 0

    def header(key: str, col: int) -> Any:
        row = seg.get(key, [])
        return row[col - 1] if isinstance(row, list) and 0 < col <= len(row) else ''

    rows = data.shape[0]
    counts: dict[tuple[int, int], list[str]] = {}
    columns = []
    x_col: int | None = None
    for index, name in enumerate(names):
        col = index + offset
        if name == 'X_Value':
            x_col = index
            continue
        if name == 'Comment' and index == len(names) - 1:
            continue
        values = data[:, index] if index < data.shape[1] else np.full(rows, np.nan)
        x0 = _number(header('X0', col))
        delta = _number(header('Delta_X', col))
        if x_columns == 'No' or x_col is None:
            if not (math.isfinite(x0) and math.isfinite(delta) and delta > 0):
                raise DataFileError(f'{path}: channel {name!r} has no X column and no usable '
                                    f'X0/Delta_X ({x0!r}, {delta!r}); the file cannot give '
                                    'its times')
            t = (x0 + np.arange(rows) * delta).astype(np.float64)
        else:
            t = data[:, x_col] if x_col < data.shape[1] else np.full(rows, np.nan)
        stated = _number(header('Samples', col))
        if math.isfinite(stated) and int(stated) != rows and (stated or np.any(
                np.isfinite(values))):
            counts.setdefault((int(stated), rows), []).append(name)
        columns.append(_Column(name, str(header('Y_Unit_Label', col)).strip(), t, values,
                               delta))
    for (stated, held), which in counts.items():
        why = ''
        if stated and held % stated == 0 and held > stated and multi == 'No' \
                and x_columns == 'No':
            why = (f' ({held // stated} x {stated}: with Multi_Headings No, LabVIEW writes '
                   'later segments without a heading; their times are taken to continue '
                   'at the same step)')
        problems.append(f'the header states {stated} samples for {", ".join(which)}; the '
                        f'segment holds {held} rows{why}')
    return columns


def read_lvm(path: Path, options: ReadOptions) -> DataFile:
    """
    Read a LabVIEW ``.lvm`` file.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    options : ReadOptions
        Unused (an LVM states its own separator, decimal mark and times); accepted so that
        every reader has the same signature.

    Returns
    -------
    DataFile
        One group (the file name) with one channel per heading; times [s] from the X
        column(s) or ``X0 + k * Delta_X``; ``start_ns`` from the header's Date/Time.

    Raises
    ------
    DataFileError
        Not an LVM file, ragged rows, a cell that is not a number, segments with different
        channels or rates, or times that do not increase.

    """
    del options
    text = decode_text(read_bytes(path, 'data file', MAX_TEXT_DATA_BYTES))
    if not text.lstrip().startswith(MAGIC):
        raise DataFileError(f'{path} is not a LabVIEW LVM file: it does not start with '
                            f'{MAGIC!r}')
    lines = text.splitlines(keepends=True)
    with library_errors(str(path), 'reading its LVM header and data'):
        lvm = lvm_read.read_str(text)
        sep = lvm_read._get_separator(lines)  # noqa: SLF001 -- the library's header rule
        segments = [lvm[i] for i in range(int(lvm['Segments'])) if 'data' in lvm[i]]
    decimal = str(lvm.get('Decimal_Separator', '.')) or '.'
    _check_rows(lines, sep, decimal, path)
    x_columns = str(lvm.get('X_Columns', 'One'))
    problems: list[str] = []
    if not segments:
        raise DataFileError(f'{path} holds no data segment (no X_Value heading line)')
    multi = str(lvm.get('Multi_Headings', 'Yes'))
    per_segment = [_segment_columns(seg, x_columns, multi, path, problems) for seg in segments]
    starts = [_segment_start(seg) for seg in segments]
    date, time = str(lvm.get('Date', '')), str(lvm.get('Time', ''))
    start = starts[0] if starts[0] is not None else _start_ns(date, time)
    if start is None and (date.strip() or time.strip()):
        problems.append(f"the header's Date/Time {date[:40]!r} {time[:40]!r} is not a date and "
                        'time within the years 1677 to 2262; the start time is left out')
    channels = _join_segments(per_segment, starts, path)
    group = path.name
    for ch in channels:
        if not np.any(np.isfinite(ch.values)):
            problems.append(f'channel {ch.name!r} is empty (no number in any row)')
    return DataFile(path, 'lvm',
                    tuple(Channel(c.name, group, c.unit, c.t, c.values) for c in channels),
                    start_ns=start, start_note=_START_NOTE if start is not None else '',
                    segments=len(segments), problems=tuple(dict.fromkeys(problems)))


def _segment_start(seg: dict[Any, Any]) -> int | None:
    """Return the first channel's Date/Time of a segment [ns], None when it has none."""
    dates, times = seg.get('Date', []), seg.get('Time', [])
    for date, time in zip(dates if isinstance(dates, list) else [],
                          times if isinstance(times, list) else []):
        if date and time:
            return _start_ns(str(date), str(time))
    return None


def _join_segments(per_segment: list[list[_Column]], starts: list[int | None],
                   path: Path) -> list[_Column]:
    """Concatenate the segments channel by channel, each shifted by its start time."""
    first = per_segment[0]
    names = [c.name for c in first]
    for number, columns in enumerate(per_segment[1:], 2):
        if [c.name for c in columns] != names:
            raise DataFileError(f'{path}: segment {number} has channels '
                                f'{[c.name for c in columns]!r}, segment 1 {names!r}; split '
                                'the file')
        for a, b in zip(first, columns):
            if a.delta_x != b.delta_x and not (math.isnan(a.delta_x) and math.isnan(b.delta_x)):
                raise DataFileError(f'{path}: segment {number} samples channel {b.name!r} '
                                    f'every {b.delta_x!r} s, segment 1 every {a.delta_x!r} s; '
                                    'segments of different rates cannot form one signal, '
                                    'split the file')
    joined = []
    for index, column in enumerate(first):
        parts_t: list[Array] = []
        parts_v: list[Array] = []
        for number, columns in enumerate(per_segment):
            shift = 0.0
            if number and starts[number] is not None and starts[0] is not None:
                shift = to_seconds(starts[number] - starts[0])  # type: ignore[operator]
            elif number and parts_t and parts_t[-1].size:
                # A segment without a start time continues one step after the last.
                shift = float(parts_t[-1][-1]) + column.delta_x - float(
                    columns[index].t[0] if columns[index].t.size else 0.0)
            parts_t.append(columns[index].t + shift)
            parts_v.append(columns[index].values)
        t = times_checked(np.concatenate(parts_t), f'{path}, channel {column.name!r}')
        joined.append(_Column(column.name, column.unit, t, np.concatenate(parts_v),
                              column.delta_x))
    return joined
