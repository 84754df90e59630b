"""Run every benchmark with its baseline (bounded in time), then write BENCHMARKS.md."""
from __future__ import annotations

import os
import subprocess
import sys
import time

from common import BENCH_DIR, ROOT

# Script, time limit [s]. The DDS ones use the domain of ROS_DOMAIN_ID (make bench: 71).
SCRIPTS = (('bench_offline.py', 600), ('bench_fopdt.py', 600), ('bench_bags.py', 900),
           ('bench_batch.py', 600), ('bench_subspace.py', 1500), ('bench_imports.py', 300),
           ('bench_executors.py', 120),
           ('bench_nodes.py', 2400))


def main() -> int:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.setdefault('ROS_DOMAIN_ID', '71')
    started = time.perf_counter()
    failed = []
    for script, limit in SCRIPTS:
        print(f'== {script} (at most {limit} s)', file=sys.stderr, flush=True)
        try:
            subprocess.run([sys.executable, str(BENCH_DIR / script)], cwd=BENCH_DIR, env=env,
                           timeout=limit, check=True)
        except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as err:
            print(f'{script}: {err}', file=sys.stderr)
            failed.append(script)
    subprocess.run([sys.executable, str(BENCH_DIR / 'report.py'), f'{time.perf_counter() - started:.0f}',
                    *failed], cwd=ROOT, check=True)
    return 1 if failed else 0


if __name__ == '__main__':
    raise SystemExit(main())
