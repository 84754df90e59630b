"""
The ``sysid`` command line: one module per subcommand, each with add_arguments and run.

Every numeric option is range-checked (:mod:`sysid.cli.options`) before the command runs.
Progress lines (a long read, fit or report) go to stderr on a terminal only, never with
``--json`` (:mod:`sysid.cli._progress`). Errors a user can cause (SysidError, and OSError: a
file that cannot be read or written)
print one line ``sysid: error: ...`` and exit 1, and so does a MemoryError (an allocation
that the estimates of :mod:`sysid.cli.budget` did not foresee); a reader that closes the
pipe early (``sysid info BAG | head -1``) ends the command quietly with exit code 141, as a program
killed by SIGPIPE does. Any other exception is a bug and keeps its traceback.
"""
from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from typing import Sequence

from sysid.cli import _progress
from sysid.errors import SysidError

__all__ = ['EXIT_BROKEN_PIPE', 'build_parser', 'main']

#: Exit code after a broken pipe: 128 + SIGPIPE, what a shell reports for such a program.
EXIT_BROKEN_PIPE = 141

SUBCOMMANDS = ('info', 'fit', 'convert', 'compare', 'resid', 'show', 'excite', 'report',
               'fuse')


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """
    Return the parser with one subparser per module in SUBCOMMANDS.

    With ``command`` (one of SUBCOMMANDS) only that module is imported and given its
    arguments; the others get bare subparsers. Each module loads what its command needs
    (``fit`` the identification code, ``show`` matplotlib): ``sysid info`` on a large bag
    would otherwise spend 1.5 s importing the fits.

    """
    parser = argparse.ArgumentParser(
        prog='sysid',
        description='Identify linear models, first of all the first-order-plus-dead-time '
                    'model dx/dt = -x/T + K u(t - tau) (DC gain K*T), from rosbag2 bags '
                    'and from LabVIEW LVM/TDMS, CSV and MATLAB files.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    for name in SUBCOMMANDS:
        if command is not None and name != command:
            sub.add_parser(name)
            continue
        module = importlib.import_module(f'sysid.cli.{name}')
        doc = (module.__doc__ or '').strip()
        sub_parser = sub.add_parser(name, help=doc.splitlines()[0] if doc else None,
                                    description=doc,
                                    formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(sub_parser)
        sub_parser.set_defaults(run=module.run)
    return parser


def _command_of(argv: Sequence[str]) -> str | None:
    """Return the subcommand ``argv`` names, or None (none, an unknown one, help first)."""
    for arg in argv:
        if arg in ('-h', '--help'):
            return None
        if not arg.startswith('-'):
            return arg if arg in SUBCOMMANDS else None
    return None


def main(argv: Sequence[str] | None = None) -> int:
    """Run the sysid command line; return the exit code."""
    args_in = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(_command_of(args_in)).parse_args(args_in)
    _progress.configure(args_in)
    _show_read_progress(_progress.enabled())
    try:
        from sysid.cli.options import check_options, RULES
        if args.command in RULES:
            check_options(args.command, args)
        code = int(args.run(args))
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
        return code
    except SysidError as err:
        print(f'sysid: error: {_one_line(str(err))}', file=sys.stderr)
        return 1
    except BrokenPipeError:
        # Python would report the pipe again when it flushes stdout at exit: point stdout
        # at /dev/null so that the exit is quiet.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except OSError as err:
        where = f'{err.filename}: ' if err.filename else ''
        print(f'sysid: error: {where}{err.strerror or err}', file=sys.stderr)
        return 1
    except MemoryError as err:
        print(f'sysid: error: out of memory ({_one_line(str(err)) or "an allocation failed"}); '
              'give the command less data or smaller options', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('sysid: interrupted', file=sys.stderr)
        return 130


def _one_line(text: str) -> str:
    """Join a message onto one line: the error contract is one line per failure."""
    return ' '.join(text.split())
class _StderrHandler(logging.StreamHandler):  # type: ignore[type-arg]
    """A handler that writes to the sys.stderr of the moment (one main() may replace it)."""

    def emit(self, record: logging.LogRecord) -> None:
        self.stream = sys.stderr
        super().emit(record)


def _show_read_progress(shown: bool) -> None:
    """Print the bag readers' progress lines (reads over 2 s) on stderr, or not."""
    log = logging.getLogger('sysid.bag.progress')
    log.disabled = not shown
    if not log.handlers:
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter('sysid: %(message)s'))
        log.addHandler(handler)
        log.setLevel(logging.INFO)
        log.propagate = False
