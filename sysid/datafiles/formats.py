"""
The table of data-file formats: extension -> reader, plus content sniffing.

Like rosbags' storage plugin tables, one mapping (:data:`FORMATS`) names every reader;
:func:`read_file` picks one by ``--format``, else by extension, and checks the content
against it, so a file that is not what its extension says fails with one line that says
what it looks like instead.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from sysid.bag.datatypes import Signal
from sysid.datafiles.channels import (
    DataFile,
    file_summary,
    FileInfo,
    MIN_TIME_STEP_S,
    ReadOptions,
    to_signal,
)
from sysid.datafiles.csvfile import read_csv
from sysid.datafiles.lvm import MAGIC as LVM_MAGIC
from sysid.datafiles.lvm import read_lvm
from sysid.datafiles.matfile import MAGIC as MAT_MAGIC
from sysid.datafiles.matfile import read_mat
from sysid.datafiles.tdms import MAGIC as TDMS_MAGIC
from sysid.datafiles.tdms import read_tdms
from sysid.errors import DataFileError
from sysid.timebase import MAX_TIME_S
from sysid.userfiles import field_number, regular_file

__all__ = ['FORMATS', 'Format', 'file_info', 'is_data_file', 'read_file', 'read_file_signal',
           'sniff']

Reader = Callable[[Path, ReadOptions], DataFile]


@dataclass(frozen=True)
class Format:
    """
    One data-file format.

    Attributes
    ----------
    name : str
        Key for ``--format``.
    title : str
        What it is, for messages.
    extensions : tuple of str
        Lower-case suffixes that select it.
    reader : callable
        ``reader(path, options) -> DataFile``.

    """

    name: str
    title: str
    extensions: tuple[str, ...]
    reader: Reader


#: Every readable data-file format by name.
FORMATS: dict[str, Format] = {
    'lvm': Format('lvm', 'LabVIEW LVM', ('.lvm',), read_lvm),
    'tdms': Format('tdms', 'LabVIEW TDMS', ('.tdms',), read_tdms),
    'csv': Format('csv', 'CSV', ('.csv', '.tsv', '.txt'), read_csv),
    'mat': Format('mat', 'MATLAB MAT', ('.mat',), read_mat),
}


def sniff(path: Path) -> str | None:
    """
    Tell a file's format from its first bytes.

    Parameters
    ----------
    path : pathlib.Path
        The file.

    Returns
    -------
    str or None
        ``'lvm'``, ``'tdms'``, ``'mat'``, ``'mcap'`` (a bag file), ``'csv'`` for other text,
        None for other binary data.

    """
    with path.open('rb') as file:
        head = file.read(4096)
    if head.startswith(TDMS_MAGIC):
        return 'tdms'
    if head.startswith(MAT_MAGIC):
        return 'mat'
    if head.startswith(b'\x89MCAP'):
        return 'mcap'
    if b'\x00' in head:
        return None
    text = head.decode('latin-1').lstrip('\ufeff\xef\xbb\xbf \r\n')
    return 'lvm' if text.startswith(LVM_MAGIC) else 'csv'


def is_data_file(path: str | Path) -> bool:
    """Tell whether path has the extension of a data-file format (a folder is a bag)."""
    path = Path(path)
    return not path.is_dir() and any(path.suffix.lower() in f.extensions
                                  for f in FORMATS.values())


def _chosen(path: Path, options: ReadOptions) -> Format:
    """Pick the format by --format or extension, and check the content agrees."""
    regular_file(path, 'data file')  # a FIFO or /dev/zero is refused before sniff reads it
    if options.dt is not None:
        field_number(str(path), '--dt', options.dt, MIN_TIME_STEP_S, MAX_TIME_S)
    if options.format is not None:
        if options.format not in FORMATS:
            raise DataFileError(f'format {options.format!r} is unknown; use one of '
                                f'{", ".join(FORMATS)}')
        return FORMATS[options.format]
    by_suffix = next((f for f in FORMATS.values() if path.suffix.lower() in f.extensions),
                     None)
    found = sniff(path)
    if by_suffix is None:
        if found in FORMATS:
            return FORMATS[found]
        raise DataFileError(f'{path}: unknown extension {path.suffix!r}; give --format '
                            f'({", ".join(FORMATS)})')
    # Every format but CSV has a signature; only MATLAB v4 files have none (binary, no
    # header), so binary data is accepted under .mat.
    agrees = found == by_suffix.name or (by_suffix.name == 'mat' and found is None)
    if not agrees:
        looks = {'lvm': 'a LabVIEW LVM file', 'tdms': 'a TDMS file', 'mat': 'a MATLAB file',
                 'mcap': 'an MCAP bag file', 'csv': 'text', None: 'binary data'}[found]
        raise DataFileError(f'{path} is not a {by_suffix.title} file as its extension says: '
                            f'it looks like {looks}; rename it or give --format')
    return by_suffix


def read_file(path: str | Path, options: ReadOptions | None = None) -> DataFile:
    """
    Read a data file with the reader of its format.

    Parameters
    ----------
    path : str or pathlib.Path
        An ``.lvm``, ``.tdms``, ``.csv``/``.tsv``/``.txt`` or ``.mat`` file.
    options : ReadOptions, optional
        Forced format and CSV/time options; default: detect everything.

    Returns
    -------
    DataFile
        The channels with times [s].

    Raises
    ------
    DataFileError
        The file is missing or not a regular file, of an unknown format, not what its
        extension says, ``options.dt`` is not a finite step of 1 ns or more, or its reader
        refuses it.

    """
    path = Path(path)
    options = options or ReadOptions()
    try:
        return _chosen(path, options).reader(path, options)
    except OSError as err:
        raise DataFileError(f'cannot read {path}: {err}') from err


def read_file_signal(path: str | Path, topic: str, names: Sequence[str] | None = None,
                     options: ReadOptions | None = None) -> Signal:
    """
    Read channels of a data file as a :class:`sysid.bag.Signal`, as a bag topic reads.

    Parameters
    ----------
    path : str or pathlib.Path
        The data file.
    topic : str
        The file (``run.lvm`` of ``run.lvm:pump``), a group, or a channel name.
    names : sequence of str, optional
        Channel names.
    options : ReadOptions, optional
        As for :func:`read_file`.

    Returns
    -------
    Signal
        See :func:`sysid.datafiles.channels.to_signal`.

    """
    return to_signal(read_file(path, options), topic, names)


def file_info(path: str | Path, options: ReadOptions | None = None) -> FileInfo:
    """
    Summarize a data file: channels, units, counts, rates, start time, segments, problems.

    Parameters
    ----------
    path : str or pathlib.Path
        The data file.
    options : ReadOptions, optional
        As for :func:`read_file`.

    Returns
    -------
    FileInfo
        The summary.

    """
    return file_summary(read_file(path, options))
