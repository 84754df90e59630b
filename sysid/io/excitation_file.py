"""
Input signals read from a CSV file: what the plant plays with ``excitation.type: file``.

Reads the file ``sysid excite --out x.csv`` writes (a header ``t,u``, then one row per
sample) and plain CSV files: with a header and a time column, with a header and no time
column, or without a header (one value per sample; columns are then known by their
0-based index). The time column is the first one named like a time in
:data:`sysid.datafiles.csvfile.TIME_NAMES` (``t``, ``time``, ...; a ``[s]`` or ``[ms]``
unit suffix allowed); its step must equal the plant's Ts, because row k is played as
sample k. Lines starting with ``#`` and blank lines are skipped; the separator is a comma,
semicolon, tab or bar (``csv.Sniffer``), the decimal mark a point. The general data-file
reader (:mod:`sysid.datafiles.csvfile`) needs a header and a time base; this one reads a
bare column of values too and words its errors for the node's parameters.

It reads under the reader contract (:mod:`sysid.userfiles`), with the CSV reader's limits:
a regular file only (``/dev/zero`` or a FIFO is refused before anything is read), UTF-8,
at most :data:`~sysid.datafiles.channels.MAX_TEXT_DATA_BYTES`, lines of at most
:data:`~sysid.userfiles.MAX_CSV_FIELD` characters.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
import math
import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from sysid.datafiles.channels import MAX_TEXT_DATA_BYTES
from sysid.datafiles.csvfile import sniff_sample, split_rows, split_unit, TIME_NAMES
from sysid.errors import ConfigError
from sysid.userfiles import read_text

__all__ = ['PlayedFile', 'STEP_TOLERANCE', 'read_excitation_csv']

Array = NDArray[np.float64]

#: Largest relative difference between the file's time step and Ts (a %.10g round-off of
#: the times is far below it; a file at another rate is far above it).
STEP_TOLERANCE = 1e-3
_TIME_SCALE = {'': 1.0, 's': 1.0, 'ms': 1e-3, 'us': 1e-6, 'ns': 1e-9}


@dataclass(frozen=True)
class PlayedFile:
    """
    The columns of a CSV file chosen to be played.

    Attributes
    ----------
    values : (L, c) ndarray
        One row per sample, one column per chosen column.
    columns : tuple of str
        Names of the chosen columns (their index as text in a file without a header).
    time_step : float or None
        Step of the file's time column [s], None when it has none.

    """

    values: Array
    columns: tuple[str, ...]
    time_step: float | None


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _separator(lines: list[str]) -> str:
    try:
        return csv.Sniffer().sniff(sniff_sample(lines), delimiters=',;\t|').delimiter
    except csv.Error:
        return ','  # one column: no separator to find


def _time_index(header: list[str] | None) -> int | None:
    if header is None:
        return None
    for index, name in enumerate(header):
        if split_unit(name)[0].lower() in TIME_NAMES:
            return index
    return None


def _pick(column: str, names: list[str], has_header: bool, time_index: int | None,
          inputs: int, where: str) -> list[int]:
    """Return the indices of the columns to play (``column``: names or indices)."""
    data = [i for i in range(len(names)) if i != time_index]
    listing = ', '.join(repr(n) for n in names) if has_header else f'{len(names)} unnamed'
    if not column.strip():
        if len(data) in (1, inputs):
            return data
        raise ConfigError(f'{where} has {len(data)} data columns ({listing}); set '
                          'excitation.column to the one to play (a name or a 0-based index)')
    picked = []
    for token in (part.strip() for part in column.split(',')):
        bare = [split_unit(name)[0] for name in names]
        if has_header and (token in names or token in bare):
            index = names.index(token) if token in names else bare.index(token)
        elif token.isdigit() and int(token) < len(names):
            index = int(token)
        else:
            raise ConfigError(f'{where} has no column {token!r} (excitation.column); its '
                              f'columns: {listing}, or a 0-based index below {len(names)}')
        if index == time_index:
            raise ConfigError(f'{where}: column {token!r} is the time column; set '
                              'excitation.column to a data column')
        picked.append(index)
    if len(picked) not in (1, inputs):
        raise ConfigError(f'excitation.column names {len(picked)} columns; the plant has '
                          f'{inputs} input(s): name one column (played on every input) or '
                          f'{inputs}')
    return picked


def _cell(cell: str, where: str, line: int, name: str) -> float:
    try:
        value = float(cell)
    except ValueError:
        value = math.nan
        if cell:
            raise ConfigError(f'{where}, line {line}, column {name!r}: {cell!r} is not a '
                              'number') from None
    if not math.isfinite(value):
        raise ConfigError(f'{where}, line {line}, column {name!r}: {cell!r} is not a finite '
                          'number (every sample needs a value)')
    return value


def _check_step(t: Array, dt: float, lines: list[int], where: str) -> float | None:
    if t.size < 2:
        return None
    steps = np.diff(t)
    bad = np.flatnonzero(np.abs(steps - dt) > STEP_TOLERANCE * dt)
    if bad.size:
        i = int(bad[0])
        raise ConfigError(f'{where}: the time step is {steps[i]:.6g} s at line {lines[i + 1]} '
                          f'but Ts is {dt:g} s; the file must hold one row per sample of Ts '
                          f'(within {STEP_TOLERANCE:.1%}): resample it or set Ts')
    return float(np.median(steps))


def read_excitation_csv(path: str | os.PathLike[str], column: str = '', *,
                        dt: float | None = None, inputs: int = 1) -> PlayedFile:
    """
    Read the signal to play from a CSV file.

    Parameters
    ----------
    path : str or path-like
        The file (relative paths from the working directory).
    column : str
        Column(s) to play, comma-separated: names from the header or 0-based indices of
        the file's columns (the time column counts). Default: the only data column, or as
        many data columns as there are inputs.
    dt : float, optional
        Sample period [s]; when given and the file has a time column, its step must equal
        dt within :data:`STEP_TOLERANCE` (relative).
    inputs : int
        Number of inputs m the signal is for (one column or m columns may be chosen).

    Returns
    -------
    PlayedFile
        The values (L, c), the column names and the time step.

    Raises
    ------
    ConfigError
        A missing, unreadable or not regular file (checked before reading), one that is
        not UTF-8 or too large, a line over MAX_CSV_FIELD characters, no data rows, a
        missing column, a cell that is not a finite number, ragged rows, or a time step
        other than dt; one line naming the file and, where it applies, the line and column.

    """
    where = f'excitation.file {os.fspath(path)}'
    if not Path(path).exists():
        raise ConfigError(f'{where}: no such file (a relative path is taken from the working '
                          f'directory {os.getcwd()})')
    text = read_text(path, 'excitation.file', MAX_TEXT_DATA_BYTES, ConfigError)
    numbered = [(i, line) for i, line in enumerate(text.splitlines(), 1)
                if line.strip() and not line.lstrip().startswith('#')]
    if not numbered:
        raise ConfigError(f'{where} has no rows')
    sep = _separator([line for _, line in numbered[:20]])
    rows = [(i, [cell.strip() for cell in cells])
            for (i, _), cells in zip(numbered, split_rows(numbered, sep, where, ConfigError))]
    header = None
    if not all(_is_number(cell) for cell in rows[0][1]):
        header, rows = rows[0][1], rows[1:]
    if not rows:
        raise ConfigError(f'{where} has a header but no data rows')
    width = len(header) if header is not None else len(rows[0][1])
    for line, cells in rows:
        if len(cells) != width:
            raise ConfigError(f'{where}, line {line}: {len(cells)} fields where the '
                              f'{"header" if header else "first row"} has {width} '
                              f'(separator {sep!r})')
    names = header if header is not None else [str(i) for i in range(width)]
    time_index = _time_index(header)
    picked = _pick(column, names, header is not None, time_index, inputs, where)
    values = np.array([[_cell(cells[j], where, line, names[j]) for j in picked]
                       for line, cells in rows], dtype=np.float64)
    step = None
    if time_index is not None:
        unit = split_unit(names[time_index])[1].lower()
        if unit not in _TIME_SCALE:
            raise ConfigError(f'{where}: time column {names[time_index]!r} has unit {unit!r}; '
                              'use s, ms, us or ns')
        t = np.array([_cell(cells[time_index], where, line, names[time_index])
                      for line, cells in rows]) * _TIME_SCALE[unit]
        step = _check_step(t, dt, [line for line, _ in rows], where) if dt else None
    return PlayedFile(values=values, columns=tuple(names[j] for j in picked), time_step=step)
