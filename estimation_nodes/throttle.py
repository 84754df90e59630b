"""
Warnings a node repeats for every bad message, said at most once per period.

rclpy's own ``throttle_duration_sec`` finds the caller's frame and source file on every
call, said or held back: about 0.5 ms a call here, more than a node's whole step, so a
stream of rejected messages would make the node fall behind the good ones. A held-back
message here costs a clock read and a dict look-up; the next one said tells how many
were held back.
"""
from __future__ import annotations

import time
from typing import Any, Callable

__all__ = ['Throttle']


class Throttle:
    """
    Say a message of one kind at most once per ``period_s`` seconds.

    Parameters
    ----------
    period_s : float
        Shortest time between two messages of one kind [s] (monotonic clock).

    """

    def __init__(self, period_s: float) -> None:
        self.period_ns = int(period_s * 1e9)
        self._kinds: dict[str, tuple[int, int]] = {}  # kind: (said at [ns], held back since)

    def due(self, kind: str) -> bool:
        """Whether a message of ``kind`` would be said now (nothing is counted)."""
        said = self._kinds.get(kind)
        return said is None or time.monotonic_ns() - said[0] >= self.period_ns

    def __call__(self, kind: str, say: Callable[[str], Any], message: str) -> bool:
        """
        Pass ``message`` to ``say`` unless one of ``kind`` was said within the period.

        Returns whether it was said.

        """
        now = time.monotonic_ns()
        said, held = self._kinds.get(kind, (now - self.period_ns, 0))
        if now - said < self.period_ns:
            self._kinds[kind] = (said, held + 1)
            return False
        self._kinds[kind] = (now, 0)
        if held:
            message += f' ({held} more like it held back since the last one)'
        say(message)
        return True
