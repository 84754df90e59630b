"""
The ``sysid`` command line: one module per subcommand, each with add_arguments and run.

Errors a user can cause (SysidError) print one line ``sysid: error: ...`` and exit 1; any
other exception is a bug and keeps its traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

from sysid.errors import SysidError

__all__ = ['build_parser', 'main']

SUBCOMMANDS = ('info', 'fit', 'convert', 'compare', 'resid', 'show', 'excite')


def build_parser() -> argparse.ArgumentParser:
    """Return the parser with one subparser per module in SUBCOMMANDS."""
    parser = argparse.ArgumentParser(
        prog='sysid',
        description='Identify linear models, first of all the first-order-plus-dead-time '
                    'model dx/dt = -x/T + K u(t - tau) (DC gain K*T), from rosbag2 bags '
                    'and from LabVIEW LVM/TDMS, CSV and MATLAB files.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    for name in SUBCOMMANDS:
        module = importlib.import_module(f'sysid.cli.{name}')
        doc = (module.__doc__ or '').strip()
        sub_parser = sub.add_parser(name, help=doc.splitlines()[0] if doc else None,
                                    description=doc,
                                    formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(sub_parser)
        sub_parser.set_defaults(run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the sysid command line; return the exit code."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args))
    except SysidError as err:
        print(f'sysid: error: {err}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('sysid: interrupted', file=sys.stderr)
        return 130
