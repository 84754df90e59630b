"""
N4SID against SIPPY's at 10^4 and 10^5 samples: time, poles, memory (one process per run).

Both identify order 2 with 20 block rows of past and future and D = 0
(``fit_subspace(..., order=2, horizon=20, feedthrough=False)`` against
``system_identification(y, u, 'N4SID', SS_f=20, SS_p=20, SS_fixed_order=2)``) on the ARMAX
system of tests/sysid/test_subspace.py (A = 1 - 1.5 q^-1 + 0.7 q^-2, B = q^-1 +
0.5 q^-2, C = 1 - 0.5 q^-1, e std 0.1, +/-1 random binary input, seed 1). Each
(implementation, samples, BLAS threads) runs in a fresh process: one warm-up call on 2000
samples, then the repetitions; the process reports its RSS before the first fit and its
peak RSS (ru_maxrss). BLAS threads: OPENBLAS_NUM_THREADS=1, and OpenBLAS's default (one
thread per CPU), since on two cores shared with other jobs the threaded QR was found to be
far slower for both. (sysid's own QRs run on one BLAS thread whatever the setting, through
threadpoolctl; SIPPY's do not.)
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import Any

from common import figure, ROOT, save_results

SIZES = (10 ** 4, 10 ** 5)
IMPLEMENTATIONS = ('sysid', 'sippy')
THREADS = ('1', 'default')
REPS = {10 ** 4: 5, 10 ** 5: 3}
LIMIT_S = 600

CHILD = r'''
import json, resource, sys, time, warnings
import numpy as np
from scipy import signal as sps
impl, n, reps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])

def record(N):
    rng = np.random.default_rng(1)
    u = np.sign(rng.standard_normal(N))
    e = 0.1 * rng.standard_normal(N)
    A = [1.0, -1.5, 0.7]
    return u, sps.lfilter([0.0, 1.0, 0.5], A, u) + sps.lfilter([1.0, -0.5], A, e)

if impl == 'sysid':
    from sysid.ident.subspace.fit import fit_subspace
    def fit(u, y):
        return fit_subspace(u, y, dt=1.0, order=2, horizon=20, feedthrough=False).model.A
else:
    import sippy_unipi
    def fit(u, y):
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            return np.asarray(sippy_unipi.system_identification(
                y, u, 'N4SID', SS_f=20, SS_p=20, SS_fixed_order=2).A)

fit(*record(2000))  # warm-up: imports and first-call costs
u, y = record(n)
rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
times = []
for _ in range(reps):
    t0 = time.perf_counter()
    A = fit(u, y)
    times.append(time.perf_counter() - t0)
poles = sorted(np.linalg.eigvals(A), key=lambda z: (z.real, z.imag))
print(json.dumps({'times': times, 'poles': [[float(z.real), float(z.imag)] for z in poles],
                  'rss_before_kb': rss_before}))
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
'''


def run_child(impl: str, n: int, threads: str) -> dict[str, Any]:
    """Time one implementation at n samples in a fresh process with that BLAS setting."""
    env = dict(os.environ)
    env.pop('OPENBLAS_NUM_THREADS', None)
    if threads != 'default':
        env['OPENBLAS_NUM_THREADS'] = threads
    try:
        proc = subprocess.run([sys.executable, '-c', CHILD, impl, str(n), str(REPS[n])],
                              capture_output=True, text=True, check=True, timeout=LIMIT_S,
                              cwd=ROOT, env=env)
    except subprocess.TimeoutExpired:
        return {'timed_out_s': LIMIT_S}
    lines = proc.stdout.strip().splitlines()
    out = json.loads(lines[-2])
    peak = float(lines[-1]) / 1024.0
    before = out['rss_before_kb'] / 1024.0
    return figure(out['times'], 's', samples=n, peak_rss_mb=peak, rss_before_mb=before,
                  fit_rss_mb=peak - before, poles=out['poles'])


def main() -> int:
    """Run every (BLAS threads, samples, implementation) and save bench results 'subspace'."""
    res: dict[str, Any] = {}
    for threads in THREADS:
        for n in SIZES:
            for impl in IMPLEMENTATIONS:
                key = f'{impl}_{n}_threads_{threads}'
                res[key] = run_child(impl, n, threads)
                fig = res[key]
                text = (f'timed out after {LIMIT_S} s' if 'median' not in fig else
                        f'{fig["median"]:.3f} s (min {fig["min"]:.3f}), peak '
                        f'{fig["peak_rss_mb"]:.0f} MB (+{fig["fit_rss_mb"]:.0f} MB in the fits)')
                print(f'{impl:>5} N={n:>6d} BLAS threads {threads:>7}: {text}', file=sys.stderr,
                      flush=True)
    save_results('subspace', res)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
