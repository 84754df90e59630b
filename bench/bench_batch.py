"""Many bags: sysid's batch fit in worker processes against one process, same bags."""
from __future__ import annotations

import shutil
import sys
import time
from typing import Any

from bench_bags import make_bag
from common import figure, OUT_DIR, save_results

from sysid.ident.batch import BatchJob, fit_many

BAGS = 8
SAMPLES = 20000


def main() -> int:
    root = OUT_DIR / 'bags' / 'fleet'
    root.mkdir(parents=True, exist_ok=True)
    first = make_bag(root / 'bag00', SAMPLES)
    for i in range(1, BAGS):
        target = root / f'bag{i:02d}'
        if not target.exists():
            shutil.copytree(first, target)
    jobs = [BatchJob(str(root / f'bag{i:02d}'), max_delay=5.0) for i in range(BAGS)]
    res: dict[str, Any] = {}
    for workers in (1, 2):
        times = []
        for _ in range(2):
            t0 = time.perf_counter()
            rows = fit_many(jobs, workers=workers)
            times.append(time.perf_counter() - t0)
            assert all(r.error is None for r in rows), rows
        res[f'workers_{workers}'] = figure(times, 's', bags=BAGS, samples=SAMPLES)
        print(workers, times, file=sys.stderr)
    save_results('batch', res)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
