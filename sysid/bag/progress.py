"""
Progress of long bag reads, as log records (the CLI shows them on stderr).

A read that takes longer than :data:`AFTER_S` logs one INFO line every :data:`EVERY_S`
(logger ``sysid.bag.progress``): how many messages so far. The library never prints;
``sysid`` routes these records to stderr.
"""
from __future__ import annotations

import logging
from pathlib import Path
import time

__all__ = ['AFTER_S', 'EVERY_S', 'ReadProgress']

AFTER_S = 2.0
EVERY_S = 2.0
_LOG = logging.getLogger(__name__)
# Look at the clock only every this many messages: the loop stays cheap.
_CHECK_EVERY = 4096


class ReadProgress:
    """
    Count messages of one read and log a line every few seconds once it takes long.

    Parameters
    ----------
    path : pathlib.Path
        The bag being read (named in the line).

    """

    def __init__(self, path: Path) -> None:
        self.path, self.count = path, 0
        self.start = self.last = time.monotonic()
        self.reported = False

    def add(self, count: int = 1) -> None:
        """Account for count more messages."""
        before = self.count
        self.count += count
        if self.count // _CHECK_EVERY == before // _CHECK_EVERY:
            return
        now = time.monotonic()
        if now - self.start >= AFTER_S and now - self.last >= EVERY_S:
            self.last, self.reported = now, True
            _LOG.info('reading %s: %d messages, %.0f s', self.path, self.count,
                      now - self.start)

    def done(self) -> None:
        """Log the final count if progress was shown."""
        if self.reported:
            _LOG.info('read %s: %d messages in %.1f s', self.path, self.count,
                      time.monotonic() - self.start)
