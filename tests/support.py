"""Paths shared by every test (ROS-free: tests/sysid imports this without rclpy)."""
from __future__ import annotations

import contextlib
import os
from pathlib import Path
import signal
from typing import Any, Iterator

REPO = Path(__file__).resolve().parent.parent
#: The shared/ folder of samples from outside the project (rosbag2-samples, labview-samples,
#: real-data): $ESTIMATION_NODES_SHARED when set (a colcon workspace, where the repo is
#: ws/src/estimation_nodes and shared/ lies elsewhere), else ../shared beside the repo.
SHARED = Path(os.environ.get('ESTIMATION_NODES_SHARED') or REPO.parent / 'shared')

#: Hypothesis examples per reader in the fuzz suite (tests/sysid/fuzz): 100 in `make test`,
#: 2000 in `make fuzz` (which sets SYSID_FUZZ_EXAMPLES).
FUZZ_EXAMPLES = int(os.environ.get('SYSID_FUZZ_EXAMPLES', '100'))


@contextlib.contextmanager
def within(seconds: float) -> Iterator[None]:
    """Fail (rather than hang the suite) when the block runs longer than ``seconds``."""
    def on_alarm(signum: int, frame: Any) -> None:
        raise TimeoutError(f'still running after {seconds} s')
    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
