"""CPU an idle node's spin takes with each executor of rclpy (the executor choice)."""
from __future__ import annotations

import subprocess
import sys

from common import ros_env, save_results

CHILD = r'''
import os, threading, time
import rclpy
from rclpy.node import Node
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
rclpy.init()
node = Node('idle')
from estimation_nodes.executor import CachedExecutor
executor = {'events': EventsExecutor, 'single': SingleThreadedExecutor,
            'cached': CachedExecutor}[os.environ['EX']]()
executor.add_node(node)
t0 = time.process_time()
def stop():
    time.sleep(3.0)
    print(time.process_time() - t0, flush=True)
    os._exit(0)
threading.Thread(target=stop, daemon=True).start()
executor.spin()
'''


def main() -> int:
    res = {}
    for name in ('single', 'cached', 'events'):
        env = {**ros_env(), 'EX': name}
        out = subprocess.run([sys.executable, '-c', CHILD], capture_output=True, text=True,
                             env=env, timeout=60, start_new_session=True)
        res[name] = {'cpu_s_per_3s_idle': float(out.stdout.strip().splitlines()[-1])}
    save_results('executors', res)
    print(res, file=sys.stderr)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
