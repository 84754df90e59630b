"""Run every benchmark with its baseline (bounded in time), then write BENCHMARKS.md."""
from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import time

from common import BENCH_DIR, ROOT, save_results

# Script, time limit [s]. The DDS ones use the domain of ROS_DOMAIN_ID (make bench: 71).
SCRIPTS = (('bench_offline.py', 600), ('bench_fopdt.py', 600), ('bench_greybox.py', 300),
           ('bench_bags.py', 900),
           ('bench_batch.py', 600), ('bench_subspace.py', 1500), ('bench_imports.py', 300),
           ('bench_executors.py', 120),
           ('bench_nodes.py', 2400), ('bench_fusion.py', 1200))


def cpu_jiffies() -> tuple[int, int]:
    """Steal and total CPU time of the machine since boot [jiffies] (/proc/stat)."""
    fields = [int(v) for v in Path('/proc/stat').read_text().split('\n', 1)[0].split()[1:9]]
    return fields[7], sum(fields)


def main() -> int:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.setdefault('ROS_DOMAIN_ID', '71')
    started = time.perf_counter()
    failed = []
    # The share of CPU time the host gave to other guests while a script ran: on a shared
    # VM this, not the load average, says how far a run's absolute figures can be trusted.
    steal_percent = {}
    for script, limit in SCRIPTS:
        print(f'== {script} (at most {limit} s)', file=sys.stderr, flush=True)
        steal_before, total_before = cpu_jiffies()
        try:
            subprocess.run([sys.executable, str(BENCH_DIR / script)], cwd=BENCH_DIR, env=env,
                           timeout=limit, check=True)
        except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as err:
            print(f'{script}: {err}', file=sys.stderr)
            failed.append(script)
        steal, total = cpu_jiffies()
        steal_percent[script] = 100.0 * (steal - steal_before) / max(1, total - total_before)
    save_results('steal', steal_percent)
    subprocess.run([sys.executable, str(BENCH_DIR / 'report.py'), f'{time.perf_counter() - started:.0f}',
                    *failed], cwd=ROOT, check=True)
    return 1 if failed else 0


if __name__ == '__main__':
    raise SystemExit(main())
