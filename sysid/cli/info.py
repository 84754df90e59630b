"""
Show what a bag holds: storage, clean close, times, and a table of topics with rates.

BAG is a rosbag2 folder (MCAP or sqlite3 storage), a single .mcap file, or the folder of
a recorder that was killed (its complete chunks are recovered and a warning says so).
Times are log times: ISO 8601 UTC and seconds since the epoch.

A data file (LVM, TDMS, CSV, MAT) shows its channels with units, counts, times from the
file's origin and rates, its start time, segments and the problems found.

--verify also checks every chunk's CRC where the file has one and decodes every message;
it exits 1 when something is wrong.
"""
from __future__ import annotations

import argparse

from sysid.bag.datatypes import BagInfo
from sysid.bag.reading import bag_info
from sysid.bag.verify import verify_bag
from sysid.cli._datafile import add_file_arguments, file_options, format_file_info, is_file_input
from sysid.datafiles import file_info
from sysid.errors import BagError
from sysid.timebase import iso_utc

__all__ = ['add_arguments', 'format_info', 'run']


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the BAG argument."""
    parser.add_argument('bag', metavar='BAG', help='rosbag2 folder or .mcap/.db3 file, or an '
                        '.lvm, .tdms, .csv or .mat data file')
    parser.add_argument('--verify', action='store_true',
                        help='bags: check chunk CRCs (where present) and decode every message')
    add_file_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Print the summary of args.bag; return 0 (a bag that was not closed cleanly included)."""
    if is_file_input(args.bag, args):
        print(format_file_info(file_info(args.bag, file_options(args))))
        return 0
    print(format_info(bag_info(args.bag)))
    if args.verify:
        report = verify_bag(args.bag)
        print('\nverify:')
        for line in report.lines:
            print(f'  {line}')
        if report.problems:
            raise BagError(f'bag {args.bag} failed verification: {"; ".join(report.problems)}')
        print('  verified: every CRC present matches and every message decodes')
    return 0


def _time(t: float | None) -> str:
    """Format a log time [s since the epoch] as ISO UTC plus seconds."""
    if t is None:
        return '-'
    return f'{iso_utc(t)} ({t:.3f} s)'


def _num(x: float | None, fmt: str) -> str:
    """Format an optional number, '-' for None."""
    return '-' if x is None else format(x, fmt)


def format_info(info: BagInfo) -> str:
    """
    Format a BagInfo as the text ``sysid info`` prints.

    Parameters
    ----------
    info : BagInfo
        The summary from :func:`sysid.bag.bag_info`.

    Returns
    -------
    str
        Header lines, then one table row per topic.

    """
    closed = 'yes' if info.complete else 'NO (recovered what was complete)'
    if info.damaged:
        closed += ', and DAMAGED (see the warnings)' if not info.complete else \
            ', but DAMAGED (see the warnings)'
    fields = [('path', str(info.path)), ('storage', info.storage), ('closed cleanly', closed),
              *[('warning', problem) for problem in info.problems],
              ('start', _time(info.start)), ('end', _time(info.end)),
              ('duration', f'{_num(info.duration, ".3f")} s'),
              ('messages', str(info.message_count))]
    lines = [f'{label + ":":<16}{value}' for label, value in fields] + ['']
    header = ('topic', 'type', 'count', 'start [s]', 'end [s]', 'duration [s]', 'rate [Hz]')
    rows = [header] + [
        (t.name, t.msgtype, str(t.count), _num(t.start, '.3f'), _num(t.end, '.3f'),
         _num(t.duration, '.3f'), _num(t.rate_hz, '.2f'))
        for t in info.topics]
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
    for row in rows:
        cells = [cell.ljust(w) if i < 2 else cell.rjust(w)
                 for i, (cell, w) in enumerate(zip(row, widths))]
        lines.append('  '.join(cells).rstrip())
    return '\n'.join(lines)
