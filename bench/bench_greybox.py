"""
The tanks2 grey-box fit of a 1024-sample two-tank record, each run in a fresh process.

Issue 21's goal: under 10 s on these two cores, also when the data do not determine a free
parameter. The record is the independently simulated rig of tests/sysid/realistic_records.py
(Ts 4 s, overflow, offset, near-empty levels, AR(1) noise); the fit starts as `sysid fit`
starts it. Baseline in the same run: one free run through the model's own steps (what
every run of the fit cost before) against the compiled one.
"""
from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

from common import figure, ROOT, save_results

CHILD = r'''
import json, sys, time
t0 = time.perf_counter()
sys.path.insert(0, 'tests/sysid')
import numpy as np
from realistic_records import cascaded_tank_record
from sysid.ident.greybox import equation_error_start, fit_greybox, free_run
from sysid.models.tank_runs import compiled_free_run
from sysid.models.tanks import cascaded_tanks_model
record = cascaded_tank_record()
kp, kv = equation_error_start(record.u, record.y, record.dt)
start = {'dt': record.dt, 'k_pump': kp, 'k_valve1': kv, 'k_valve2': kv, 'offset': 0.0,
         'height': float(record.y.max()), 'overflow': 0.5, 'gain': 1.0}
free = sys.argv[1].split(',')
t1 = time.perf_counter()
fit = fit_greybox(cascaded_tanks_model, start, record.u, record.y, free=free, family='tanks2')
t2 = time.perf_counter()
u = record.u.reshape(-1, 1)
x0 = np.array([0.2, 0.2])
t3 = time.perf_counter(); free_run(cascaded_tanks_model(start), u, x0); t4 = time.perf_counter()
runs = 20
for _ in range(runs):
    compiled_free_run('tanks2', start, u, x0)
t5 = time.perf_counter()
print(json.dumps({'process': t2 - t0, 'fit': t2 - t1, 'rms_validation': fit.rms_validation,
                  'undetermined': fit.undetermined, 'python_run': t4 - t3,
                  'compiled_run': (t5 - t4) / runs}))
'''

CASES = {'tanks2_6_free': 'k_pump,k_valve1,k_valve2,offset,height,overflow',
         'tanks2_gain_undetermined': 'k_pump,k_valve1,k_valve2,offset,height,overflow,gain'}


def main() -> int:
    res: dict[str, Any] = {}
    for key, free in CASES.items():
        outs = []
        for _ in range(3):
            proc = subprocess.run([sys.executable, '-c', CHILD, free], capture_output=True,
                                  text=True, check=True, timeout=300, cwd=ROOT)
            outs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        res[key] = figure([o['process'] for o in outs], 's',
                          fit=figure([o['fit'] for o in outs], 's'),
                          rms_validation=outs[-1]['rms_validation'],
                          undetermined=outs[-1]['undetermined'],
                          python_run=figure([o['python_run'] for o in outs], 's'),
                          compiled_run=figure([o['compiled_run'] for o in outs], 's'))
        print(f'{key}: {res[key]["median"]:.2f} s in a fresh process (fit '
              f'{res[key]["fit"]["median"]:.2f} s), validation RMS '
              f'{res[key]["rms_validation"]:.4f}, held {res[key]["undetermined"]}',
              file=sys.stderr)
    save_results('greybox', res)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
