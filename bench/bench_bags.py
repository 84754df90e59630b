"""Bags: read_signal against rosbags' raw iteration and raw + deserialize; sysid info/fit."""
from __future__ import annotations

import json
from pathlib import Path
import struct
import subprocess
import sys
import time
from typing import Any

from common import figure, OUT_DIR, save_results
import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

from sysid import read_signal, simulate_fopdt

REPS = 3
JS = 'sensor_msgs/msg/JointState'
MARK = 1234.56789


def make_bag(path: Path, samples: int) -> Path:
    """FOPDT experiment, plant/input and plant/measurement (JointState), 2 * samples msgs."""
    if (path / 'metadata.yaml').exists():
        return path
    rng = np.random.default_rng(11)
    holds = rng.integers(5, 51, size=samples // 5 + 2)
    u = np.repeat(np.where(np.arange(holds.size) % 2 == 0, 1.0, -1.0), holds)[:samples]
    y = simulate_fopdt(5.0, 0.4, 1.25, 0.0, u, 0.1) + 0.05 * rng.standard_normal(samples)
    store = get_typestore(Stores.ROS2_JAZZY)
    msg_t, hdr, tm = store.types[JS], store.types['std_msgs/msg/Header'], \
        store.types['builtin_interfaces/msg/Time']
    templates = {}
    for name in ('pump', 'level'):
        msg = msg_t(header=hdr(stamp=tm(sec=7, nanosec=9), frame_id=''), name=[name],
                    position=np.array([MARK]), velocity=np.zeros(0), effort=np.zeros(0))
        raw = bytes(store.serialize_cdr(msg, JS))
        templates[name] = (raw, raw.find(struct.pack('<d', MARK)))
    writer = Writer(path, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns = {topic: writer.add_connection(topic, JS, typestore=store)
             for topic in ('/plant/input', '/plant/measurement')}
    start_ns = 1_700_000_000 * 10 ** 9
    for k in range(samples):
        ns = start_ns + k * 100_000_000
        sec, nsec = divmod(ns, 10 ** 9)
        for topic, name, value in (('/plant/input', 'pump', u[k]),
                                   ('/plant/measurement', 'level', y[k])):
            raw, off = templates[name]
            buf = bytearray(raw)
            struct.pack_into('<iI', buf, 4, sec, nsec)
            struct.pack_into('<d', buf, off, value)
            writer.write(conns[topic], ns + 1000, bytes(buf))
    writer.close()
    return path


def rosbags_raw(path: Path, topic: str, decode: bool) -> int:
    store = get_typestore(Stores.ROS2_JAZZY)
    count = 0
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, data in reader.messages(connections=conns):
            if decode:
                store.deserialize_cdr(data, conn.msgtype)
            count += 1
    return count


def rate(fn: Any, reps: int = REPS) -> list[float]:
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        count = fn()
        out.append(count / (time.perf_counter() - t0))
    return out


WRAP = r'''
import resource, subprocess, sys, time
t0 = time.perf_counter()
proc = subprocess.run(sys.argv[1:], capture_output=True, text=True)
wall = time.perf_counter() - t0
sys.stderr.write(proc.stderr[-2000:])
print(proc.returncode, wall, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
'''


def cli(args: list[str]) -> tuple[float, float]:
    """Wall time [s] and peak RSS [MB] of ``python -m sysid ARGS`` in a fresh process."""
    proc = subprocess.run([sys.executable, '-c', WRAP, sys.executable, '-m', 'sysid', *args],
                          capture_output=True, text=True, timeout=900, check=True)
    code, wall, rss = proc.stdout.split()
    if code != '0':
        raise RuntimeError(f'sysid {args} failed: {proc.stderr}')
    return float(wall), float(rss) / 1024.0


def main() -> int:
    bags = OUT_DIR / 'bags'
    bags.mkdir(parents=True, exist_ok=True)
    small = make_bag(bags / 'js_2e5', 10 ** 5)
    res: dict[str, Any] = {}
    topic = '/plant/measurement'
    res['rosbags_raw'] = figure(rate(lambda: rosbags_raw(small, topic, False)), 'msg/s',
                                messages=10 ** 5, bag_messages=2 * 10 ** 5)
    res['rosbags_deserialize'] = figure(rate(lambda: rosbags_raw(small, topic, True)), 'msg/s',
                                        messages=10 ** 5)
    res['read_signal'] = figure(rate(lambda: read_signal(small, topic).t.size), 'msg/s',
                                messages=10 ** 5)
    big = make_bag(bags / 'js_1e6', 5 * 10 ** 5)
    info = [cli(['info', str(big)]) for _ in range(2)]
    res['sysid_info'] = figure([w for w, _ in info], 's', messages=10 ** 6,
                               peak_rss_mb=max(r for _, r in info))
    fit = [cli(['fit', str(big), '--max-delay', '5']) for _ in range(1)]
    res['sysid_fit'] = figure([w for w, _ in fit], 's', messages=10 ** 6,
                              peak_rss_mb=max(r for _, r in fit))
    save_results('bags', res)
    print(json.dumps({k: (v['median'], v.get('peak_rss_mb')) for k, v in res.items()}),
          file=sys.stderr)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
