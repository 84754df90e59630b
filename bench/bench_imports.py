"""Import time of a node's module and what it loads (python-control, scipy.signal, ...)."""
from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

from common import figure, ros_env, save_results

CHILD = r'''
import json, sys, time
t0 = time.perf_counter()
import {module}
dt = time.perf_counter() - t0
heavy = [m for m in ('control', 'scipy.signal', 'matplotlib', 'sysid.ident.fopdt', 'rosbags')
         if m in sys.modules]
print(json.dumps({{'s': dt, 'loaded': heavy}}))
'''
MODULES = ('rclpy', 'sysid', 'estimation_nodes.kalman', 'estimation_nodes.observer')


def main() -> int:
    res: dict[str, Any] = {}
    for module in MODULES:
        runs = []
        for _ in range(3):
            out = subprocess.run([sys.executable, '-c', CHILD.format(module=module)],
                                 capture_output=True, text=True, env=ros_env(), timeout=120,
                                 check=True)
            runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
        res[module] = figure([r['s'] for r in runs], 's', loaded=runs[-1]['loaded'])
        print(module, res[module]['median'], runs[-1]['loaded'], file=sys.stderr)
    save_results('imports', res)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
