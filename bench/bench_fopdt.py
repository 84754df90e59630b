"""
fit_fopdt on 10^3 .. 10^6 samples: time, growth exponent, peak memory (one process each).

The peak RSS is the process's (imports, the record and the fits); the RSS before the first
fit and the fit's own allocation peak (tracemalloc, one extra fit) say which part sets it.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from typing import Any

from common import figure, ROOT, save_results

SIZES = (10 ** 3, 10 ** 4, 10 ** 5, 10 ** 6)

CHILD = r'''
import json, resource, sys, time, tracemalloc
import numpy as np
from sysid import IOData, fit_fopdt, simulate_fopdt
n, reps = int(sys.argv[1]), int(sys.argv[2])
rng = np.random.default_rng(5)
# PRBS-like input: +-1 held for 5..50 samples; T = 5 s, K = 0.4, tau = 1.25 s, dt = 0.1 s.
holds = rng.integers(5, 51, size=n // 5 + 2)
levels = np.where(np.arange(holds.size) % 2 == 0, 1.0, -1.0)
u = np.repeat(levels, holds)[:n]
y = simulate_fopdt(5.0, 0.4, 1.25, 0.0, u, 0.1) + 0.05 * rng.standard_normal(n)
data = IOData.from_arrays(u, y, 0.1)
del holds, levels
before_fit = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
times = []
for _ in range(reps):
    t0 = time.perf_counter()
    fit = fit_fopdt(data, max_delay=5.0)
    times.append(time.perf_counter() - t0)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
# The fit's own arrays: numpy reports its allocations to tracemalloc (one more, untimed fit).
tracemalloc.start()
fit_fopdt(data, max_delay=5.0)
alloc = tracemalloc.get_traced_memory()[1]
tracemalloc.stop()
print(json.dumps({'times': times, 'T': fit.T, 'K': fit.K, 'tau': fit.tau, 'x0': fit.x0,
                  'ci_T': fit.ci['T'], 'rss_before_fit_kb': before_fit,
                  'fit_alloc_peak_mb': alloc / 2 ** 20}))
print(peak)
'''


def main() -> int:
    res: dict[str, Any] = {}
    for n in SIZES:
        reps = 3 if n < 10 ** 6 else 2
        proc = subprocess.run([sys.executable, '-c', CHILD, str(n), str(reps)],
                              capture_output=True, text=True, check=True, timeout=900,
                              cwd=ROOT)
        lines = proc.stdout.strip().splitlines()
        out = json.loads(lines[-2])
        res[str(n)] = figure(out['times'], 's', samples=n, peak_rss_mb=float(lines[-1]) / 1024,
                             rss_before_fit_mb=out['rss_before_fit_kb'] / 1024,
                             fit_alloc_peak_mb=out['fit_alloc_peak_mb'],
                             estimates={k: out[k] for k in ('T', 'K', 'tau', 'x0', 'ci_T')})
        print(f'fit_fopdt N={n:>8d}: {res[str(n)]["median"]:.3f} s, '
              f'{res[str(n)]["peak_rss_mb"]:.0f} MB', file=sys.stderr)
    t4, t6 = res[str(10 ** 4)]['median'], res[str(10 ** 6)]['median']
    res['growth_1e4_1e6'] = math.log10(t6 / t4) / 2.0
    res['growth_1e5_1e6'] = math.log10(t6 / res[str(10 ** 5)]['median'])
    save_results('fopdt', res)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
