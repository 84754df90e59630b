"""Options and output for data files (LVM, TDMS, CSV, MAT), shared by the subcommands."""
from __future__ import annotations

import argparse

from sysid.datafiles import FileInfo, FORMATS, is_data_file, ReadOptions
from sysid.timebase import iso_utc, to_seconds

__all__ = ['add_file_arguments', 'file_options', 'format_file_info', 'is_file_input']


def add_file_arguments(parser: argparse.ArgumentParser, dt: bool = True) -> None:
    """
    Add the options of data-file reading to a subcommand's parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    dt : bool
        Also add ``--dt`` (subcommands that have their own ``--dt`` pass False; it is then
        used for both).

    """
    group = parser.add_argument_group('data files (LVM, TDMS, CSV, MAT)')
    group.add_argument('--format', choices=tuple(FORMATS),
                       help='read the input as this format (default: by extension, checked '
                            'against the content)')
    group.add_argument('--time-column', metavar='NAME',
                       help='CSV column or MATLAB variable with the times [s] (default: one '
                            'named time, t, timestamp, seconds or x_value)')
    group.add_argument('--separator', metavar='CHAR',
                       help=r"CSV field separator, e.g. ';' or '\t' (default: detected)")
    group.add_argument('--decimal', choices=('.', ','),
                       help='CSV decimal mark (default: detected)')
    if dt:
        group.add_argument('--dt', type=float, metavar='S',
                           help='sample period [s] of a file without times')


def file_options(args: argparse.Namespace) -> ReadOptions:
    """Return the ReadOptions that the parsed arguments give."""
    separator = args.separator.replace('\\t', '\t') if args.separator else None
    return ReadOptions(format=args.format, dt=args.dt, time_column=args.time_column,
                       separator=separator, decimal=args.decimal)


def is_file_input(path: str, args: argparse.Namespace) -> bool:
    """Tell whether the input is a data file (by extension or --format) rather than a bag."""
    return args.format is not None or is_data_file(path)


def _start(info: FileInfo) -> str:
    """Format the start time of a file."""
    if info.start_ns is None:
        return '- (times are relative to the file\'s origin)'
    seconds = to_seconds(info.start_ns)
    return f'{iso_utc(seconds)} ({seconds:.3f} s); {info.start_note}'


def _num(x: float | None, fmt: str) -> str:
    """Format an optional number, '-' for None."""
    return '-' if x is None else format(x, fmt)


def format_file_info(info: FileInfo) -> str:
    """
    Format a FileInfo as the text ``sysid info FILE`` prints.

    Parameters
    ----------
    info : FileInfo
        The summary from :func:`sysid.datafiles.file_info`.

    Returns
    -------
    str
        Header lines, then one table row per channel (times from the file's origin).

    """
    fields = [('path', str(info.path)), ('format', FORMATS[info.format].title),
              ('start', _start(info)),
              ('segments', '-' if info.segments is None else str(info.segments)),
              ('channels', str(len(info.channels))),
              *[('problem', problem) for problem in info.problems]]
    lines = [f'{label + ":":<16}{value}' for label, value in fields] + ['']
    grouped = len({ch.group for ch in info.channels}) > 1
    header: tuple[str, ...] = ('group', 'channel', 'unit', 'count', 'rows', 'start [s]', 'end [s]',
              'rate [Hz]')
    rows: list[tuple[str, ...]] = [header, *[
        (ch.group, ch.name, ch.unit or '-', str(ch.count), str(ch.rows),
         _num(ch.t_start, '.6g'), _num(ch.t_end, '.6g'), _num(ch.rate_hz, '.6g'))
        for ch in info.channels]]
    if not grouped:
        rows = [row[1:] for row in rows]
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    text_columns = 3 if grouped else 2
    for row in rows:
        cells = [cell.ljust(w) if i < text_columns else cell.rjust(w)
                 for i, (cell, w) in enumerate(zip(row, widths))]
        lines.append('  '.join(cells).rstrip())
    return '\n'.join(lines)
