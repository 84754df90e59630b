"""
What publishers that stop by themselves (plant, replay) know about delivery at the end.

A reliable writer keeps each sample until every reliable reader has acknowledged it; when
the process exits, what is still unacknowledged is gone. rmw tells only whether
everything published so far is acknowledged (``wait_for_all_acked``), so before counting
each new sample the tracker asks (about 2 us with Fast DDS) and remembers how many samples
were acknowledged then. At the end it waits up to ``ack_timeout`` seconds; the samples
published after the last moment all were acknowledged are the ones a subscriber may not
have: an upper bound, as readers acknowledge in batches (when the writer's heartbeat asks,
every 3 s by default in Fast DDS). Best-effort readers acknowledge nothing and are not
waited for.
"""
from __future__ import annotations

import time
from typing import Any, Sequence

from rclpy.duration import Duration

__all__ = ['AckTracker', 'ACK_POLL_S']

ACK_POLL_S = 0.05
_NOW = Duration(seconds=0)


class AckTracker:
    """
    Count the samples that reliable subscribers have acknowledged, for the closing report.

    Parameters
    ----------
    publishers : sequence of rclpy publishers
        Every publisher whose samples count.

    """

    def __init__(self, publishers: Sequence[Any]) -> None:
        self.publishers = list(publishers)
        self.published = 0
        self.acknowledged = 0

    def sent(self, count: int = 1) -> None:
        """Note ``count`` more samples published (ask first whether the earlier ones are in)."""
        if self.acknowledged < self.published and \
                all(pub.wait_for_all_acked(_NOW) for pub in self.publishers):
            self.acknowledged = self.published
        self.published += count

    def finish(self, timeout_s: float) -> int:
        """Wait up to ``timeout_s`` for the acknowledgements; return how many may be missing."""
        deadline = time.monotonic() + timeout_s
        while True:
            if all(pub.wait_for_all_acked(_NOW) for pub in self.publishers):
                self.acknowledged = self.published
                return 0
            left = deadline - time.monotonic()
            if left <= 0:
                return self.published - self.acknowledged
            time.sleep(min(ACK_POLL_S, left))

    def report(self, what: str, unacknowledged: int, timeout_s: float) -> str:
        """Return the closing line: how many were published and how many may be missing."""
        if not unacknowledged:
            return f'published {self.published} {what}; every reliable subscriber has them'
        return (f'published {self.published} {what}; not all acknowledged within ack_timeout '
                f'{timeout_s:g} s: up to {unacknowledged} (the last ones) may be missing at a '
                'reliable subscriber that was too slow or gone (raise ack_timeout to wait '
                'longer)')
