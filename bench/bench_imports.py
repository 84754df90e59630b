"""Import time and RSS of a node's module and what it loads (scipy, python-control, ...)."""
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
heavy = [m for m in ('scipy', 'scipy.linalg', 'scipy.stats', 'scipy.signal', 'control',
                     'matplotlib', 'sysid.ident.fopdt.fit', 'rosbags') if m in sys.modules]
rss = [float(line.split()[1]) / 1024.0 for line in open('/proc/self/status')
       if line.startswith('VmRSS:')][0]
print(json.dumps({{'s': dt, 'loaded': heavy, 'rss_mb': rss, 'modules': len(sys.modules)}}))
'''
# 'rclpy.node, sensor_msgs.msg' is what the bare relay node imports (bench/relay_node.py).
MODULES = ('rclpy', 'rclpy.node, sensor_msgs.msg', 'sysid', 'estimation_nodes.kalman',
           'estimation_nodes.observer')


def main() -> int:
    res: dict[str, Any] = {}
    for module in MODULES:
        runs = []
        for _ in range(3):
            out = subprocess.run([sys.executable, '-c', CHILD.format(module=module)],
                                 capture_output=True, text=True, env=ros_env(), timeout=120,
                                 check=True)
            runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
        res[module] = figure([r['s'] for r in runs], 's', loaded=runs[-1]['loaded'],
                             rss_mb=runs[-1]['rss_mb'], modules=runs[-1]['modules'])
        print(module, res[module]['median'], f"{runs[-1]['rss_mb']:.1f} MB",
              runs[-1]['loaded'], file=sys.stderr)
    save_results('imports', res)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
