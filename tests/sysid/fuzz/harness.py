"""
Run a ``sysid`` command in-process on a fuzzed file, within bounded time and memory.

The contract every fuzz test checks (issue 25): a command given a malformed file either
succeeds (exit 0) or says what is wrong in one line ``sysid: error: ...`` (exit 1; argparse's
usage error: exit 2), never a traceback, a hang or an allocation beyond the bound.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass
import io
import resource
import signal
from typing import Any, Iterator, Sequence

from sysid.cli import main

#: Wall-clock bound of one command on one fuzzed file [s] (generous for a busy 2-core host).
TIME_LIMIT_S = 20.0
#: Address space a command may add to the test process [bytes].
MEMORY_LIMIT_BYTES = 4 * 2**30


class Hang(Exception):
    """The command ran past TIME_LIMIT_S."""


@dataclass
class Outcome:
    """What one run printed and returned."""

    code: int
    out: str
    err: str

    @property
    def error_lines(self) -> list[str]:
        """The lines of stderr that are not progress lines ('  [...' or 'progress:')."""
        return [line for line in self.err.splitlines()
                if line.strip() and not line.startswith('  [')]


@contextlib.contextmanager
def _bounded() -> Iterator[None]:
    def on_alarm(signum: int, frame: Any) -> None:
        raise Hang(f'still running after {TIME_LIMIT_S} s')
    previous = signal.signal(signal.SIGALRM, on_alarm)
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    with open('/proc/self/statm') as statm:
        used = int(statm.read().split()[0]) * resource.getpagesize()
    limit = used + MEMORY_LIMIT_BYTES
    resource.setrlimit(resource.RLIMIT_AS, (limit if hard < 0 else min(limit, hard), hard))
    signal.setitimer(signal.ITIMER_REAL, TIME_LIMIT_S)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
        signal.signal(signal.SIGALRM, previous)


def run_sysid(argv: Sequence[str]) -> Outcome:
    """Run ``sysid ARGV`` in this process; a traceback, hang or MemoryError raises."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), _bounded():
        try:
            code = main(list(argv))
        except SystemExit as exit_:  # argparse's usage errors
            code = exit_.code if isinstance(exit_.code, int) else 1
    return Outcome(code, out.getvalue(), err.getvalue())


def assert_clean(argv: Sequence[str]) -> Outcome:
    """Run the command and check the contract; return the outcome for further checks."""
    outcome = run_sysid(argv)
    assert outcome.code in (0, 1, 2), (argv, outcome)
    assert 'Traceback' not in outcome.err, (argv, outcome.err)
    if outcome.code == 1:
        lines = outcome.error_lines
        errors = [line for line in lines if line.startswith('sysid: error: ')]
        assert len(errors) == 1, (argv, outcome.err)
    if outcome.code == 2:
        assert outcome.error_lines[-1].startswith(('sysid: error:', 'usage:')) or \
            ': error: ' in outcome.error_lines[-1], (argv, outcome.err)
    return outcome
