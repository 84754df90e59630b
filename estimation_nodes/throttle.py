"""
Warnings a node repeats for every bad message, said at most once per period.

rclpy's own ``throttle_duration_sec`` finds the caller's frame and source file on every
call, said or held back: about 0.5 ms a call here, more than a node's whole step, so a
stream of rejected messages would make the node fall behind the good ones. A held-back
message here costs a clock read and a dict look-up; the next one said tells how many
were held back.

rclpy keeps one severity per call site of a logger (file, function, line) and raises
``ValueError`` when one site logs at another: each severity therefore has its own call
site below, and a logger that fails is never allowed to end the node (the message goes
to stderr instead).
"""
from __future__ import annotations

import sys
import time
from typing import Any

__all__ = ['Throttle']


class Throttle:
    """
    Say a message of one kind at most once per ``period_s`` seconds through ``logger``.

    Parameters
    ----------
    period_s : float
        Shortest time between two messages of one kind [s] (monotonic clock).
    logger : rclpy logger (or any object with ``warning`` and ``error``)
        Where the messages go.

    """

    def __init__(self, period_s: float, logger: Any) -> None:
        self.period_ns = int(period_s * 1e9)
        self.logger = logger
        self._kinds: dict[str, tuple[int, int]] = {}  # kind: (said at [ns], held back since)

    def due(self, kind: str) -> bool:
        """Whether a message of ``kind`` would be said now (nothing is counted)."""
        said = self._kinds.get(kind)
        return said is None or time.monotonic_ns() - said[0] >= self.period_ns

    def warning(self, kind: str, message: str) -> bool:
        """Log ``message`` at WARN unless one of ``kind`` was said within the period."""
        text = self._text(kind, message)
        if text is None:
            return False
        try:
            self.logger.warning(text)
        except Exception:  # noqa: BLE001 - a log call must never end the node
            _last_resort('WARN', text)
        return True

    def error(self, kind: str, message: str) -> bool:
        """Log ``message`` at ERROR unless one of ``kind`` was said within the period."""
        text = self._text(kind, message)
        if text is None:
            return False
        try:
            self.logger.error(text)
        except Exception:  # noqa: BLE001 - a log call must never end the node
            _last_resort('ERROR', text)
        return True

    def _text(self, kind: str, message: str) -> str | None:
        """Return what to say now for ``kind`` (with the count held back), or None."""
        now = time.monotonic_ns()
        said, held = self._kinds.get(kind, (now - self.period_ns, 0))
        if now - said < self.period_ns:
            self._kinds[kind] = (said, held + 1)
            return None
        self._kinds[kind] = (now, 0)
        if held:
            message += f' ({held} more like it held back since the last one)'
        return message


def _last_resort(severity: str, text: str) -> None:
    try:
        print(f'[{severity}] {text}', file=sys.stderr, flush=True)
    except (OSError, ValueError):  # stderr closed: nothing is left to tell
        pass
