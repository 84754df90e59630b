"""
Many bags: sysid's batch fit in worker processes against one process, same bags, same run.

Two fleets of 8 bags: 2x10^5 samples per bag (about 1 s of reading and fitting each, where
worker processes pay off) and 2x10^4 (about 0.1 s each, where their start-up shows). One
warm-up batch loads the modules first; then one process and 2 workers alternate.
"""
from __future__ import annotations

import os
import resource
import shutil
import sys
import time
from typing import Any

from bench_bags import make_bag
from common import figure, OUT_DIR, save_results

from sysid.ident.batch import BatchJob, fit_many

BAGS = 8
FLEETS = ((200000, 'fleet_2e5', 3), (20000, 'fleet', 3))  # samples per bag, folder, reps


def fleet_jobs(samples: int, folder: str) -> list[BatchJob]:
    """Make (once) the fleet: one bag and 7 copies; return a job per bag."""
    root = OUT_DIR / 'bags' / folder
    root.mkdir(parents=True, exist_ok=True)
    first = make_bag(root / 'bag00', samples)
    for i in range(1, BAGS):
        target = root / f'bag{i:02d}'
        if not target.exists():
            shutil.copytree(first, target)
    return [BatchJob(str(root / f'bag{i:02d}'), max_delay=5.0) for i in range(BAGS)]


def cpu_seconds() -> float:
    """CPU time of this process and of its finished (reaped) worker processes [s]."""
    own, children = (resource.getrusage(who) for who in (resource.RUSAGE_SELF,
                                                          resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def timed_batch(jobs: list[BatchJob], workers: int) -> tuple[float, float]:
    """Wall time and CPU time (all processes) of one batch [s]."""
    t0, c0 = time.perf_counter(), cpu_seconds()
    rows = fit_many(jobs, workers=workers)
    elapsed, cpu = time.perf_counter() - t0, cpu_seconds() - c0
    assert all(r.error is None for r in rows), rows
    return elapsed, cpu


def main() -> int:
    """Time both fleets with one process and with 2 workers; write batch.json."""
    res: dict[str, Any] = {'cpus': os.cpu_count()}
    for samples, folder, reps in FLEETS:
        jobs = fleet_jobs(samples, folder)
        timed_batch(jobs, 1)  # warm-up: imports, file cache
        times: dict[int, list[tuple[float, float]]] = {1: [], 2: []}
        for _ in range(reps):
            for workers in (1, 2):
                times[workers].append(timed_batch(jobs, workers))
        load = os.getloadavg()[0]  # other jobs on the cores leave a second worker no core
        for workers, values in times.items():
            key = f'workers_{workers}' if samples == 20000 else f'workers_{workers}_{samples}'
            # CPU time of all processes: what the pool adds to the work, whatever the load.
            res[key] = figure([w for w, _ in values], 's', bags=BAGS, samples=samples,
                              load_average=load, cpu=figure([c for _, c in values], 's'))
        print(samples, times, file=sys.stderr)
    save_results('batch', res)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
