"""
Playing recorded messages at a rate, with play, pause, rate and seek (the live view's bag).

The player keeps an origin: the wall-clock time (monotonic, s) at which the log time
``origin_ns`` was played. A message is due when its log time, scaled by 1/rate from the
origin, has come; every command (pause, play, a new rate, a seek) moves the origin, so a
rate change does not jump. Thread-safe: the WebSocket server's thread sends commands while
the node's timer takes the due messages.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass
import threading
from typing import Sequence

from sysid.bag.datatypes import RawMessage
from sysid.checks import as_positive

__all__ = ['PlayerState', 'RatedPlayer']


@dataclass(frozen=True)
class PlayerState:
    """What the player reports: playing or not, ended, log time [ns] reached, rate."""

    playing: bool
    ended: bool
    current_ns: int
    rate: float


class RatedPlayer:
    """Messages in log-time order, taken as they fall due."""

    def __init__(self, messages: Sequence[RawMessage], rate: float, playing: bool = True,
                 now: float = 0.0) -> None:
        if not messages:
            raise ValueError('RatedPlayer needs at least one message')
        self.messages = list(messages)
        self._times = [m.log_time_ns for m in self.messages]
        self.rate = as_positive('rate', rate)
        self.playing = playing
        self.index = 0
        self.origin_ns = self._times[0]
        self.origin_wall = now
        self._lock = threading.Lock()

    @property
    def start_ns(self) -> int:
        """Log time of the first message."""
        return self._times[0]

    @property
    def end_ns(self) -> int:
        """Log time of the last message."""
        return self._times[-1]

    def _now_ns(self, now: float) -> int:
        if not self.playing:
            return self.origin_ns
        return self.origin_ns + round((now - self.origin_wall) * self.rate * 1e9)

    def due(self, now: float) -> list[RawMessage]:
        """Take the messages whose time has come at wall time ``now`` [s]."""
        with self._lock:
            if not self.playing:
                return []
            end = bisect.bisect_right(self._times, self._now_ns(now), lo=self.index)
            taken, self.index = self.messages[self.index:end], end
            return taken

    def control(self, now: float, playing: bool, rate: float | None = None,
                seek_ns: int | None = None) -> PlayerState:
        """Play or pause, optionally at a new rate (> 0) and from log time ``seek_ns``."""
        with self._lock:
            self.origin_ns = min(self._now_ns(now), self.end_ns)
            self.origin_wall = now
            if rate is not None:
                self.rate = as_positive('rate', rate)
            if seek_ns is not None:
                self.origin_ns = min(max(seek_ns, self.start_ns), self.end_ns)
                self.index = bisect.bisect_left(self._times, self.origin_ns)
            self.playing = playing
            return self._state(now)

    def state(self, now: float) -> PlayerState:
        """Return the state at wall time ``now`` [s]."""
        with self._lock:
            return self._state(now)

    def _state(self, now: float) -> PlayerState:
        ended = self.index >= len(self.messages)
        return PlayerState(self.playing and not ended, ended,
                           min(self._now_ns(now), self.end_ns), self.rate)
