"""
Progress lines of the ``sysid`` commands: on a terminal only, never with ``--json``.

A person at a terminal wants to see that a long fit, read or report is moving; a script
that pipes the output, or reads ``--json``, wants the results and nothing else on stderr
but errors. :func:`configure` decides once per command (``main`` calls it); every progress
line of the CLI goes through :func:`say` or :func:`step`.
"""
from __future__ import annotations

import sys
from typing import Sequence

__all__ = ['configure', 'enabled', 'say', 'step']

_ENABLED = False


def _on_terminal() -> bool:
    return bool(getattr(sys.stderr, 'isatty', lambda: False)())


def configure(argv: Sequence[str]) -> None:
    """Show progress for this command: stderr is a terminal and ``--json`` is not given."""
    global _ENABLED
    _ENABLED = _on_terminal() and '--json' not in argv


def enabled() -> bool:
    """Whether progress lines are shown for the command running."""
    return _ENABLED


def say(line: str) -> None:
    """Print one progress line on stderr, if progress is shown."""
    if _ENABLED:
        print(f'  {line}', file=sys.stderr, flush=True)


def step(fraction: float, text: str) -> None:
    """Print how far a command is (``[ 30 %] text``), if progress is shown."""
    say(f'[{100 * fraction:3.0f} %] {text}')
