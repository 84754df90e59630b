"""
The kalman node under cProfile (bench_fusion.py with ``FUSION_BENCH_PROFILE=DIR``).

Runs ``estimation_nodes.kalman.main`` with the command line it is given and writes the
profile to DIR/kalman-PID.prof when the node stops (SIGINT ends its spin normally).
"""
from __future__ import annotations

import cProfile
import os
from pathlib import Path
import sys

from estimation_nodes.kalman import main


def profiled() -> int:
    """Run the node under cProfile; write the profile however it ends."""
    folder = Path(os.environ['FUSION_BENCH_PROFILE'])
    folder.mkdir(parents=True, exist_ok=True)
    profile = cProfile.Profile()
    try:
        return int(profile.runcall(main, sys.argv))
    finally:
        profile.dump_stats(str(folder / f'kalman-{os.getpid()}.prof'))


if __name__ == '__main__':
    raise SystemExit(profiled())
