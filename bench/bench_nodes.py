"""Nodes: start-up, RSS, latency p50/p99 at 100/500/1000 Hz, highest sustained rate."""
from __future__ import annotations

import json
import subprocess
import sys
import time
from typing import Any

from common import BENCH_DIR, figure, ros_env, save_results
import numpy as np
import ros_driver as rd

REPS = 3
# Start-ups per node besides those of REPS: one start in a few waits about 3 s longer for
# Fast DDS discovery (the relay's too; bench/NOTES.md), so the median needs more than two.
STARTUP_REPS = 7
# Start-ups with a driver process of its own each: a new DDS participant on both sides, as
# when a launch file starts the plant and the node together. Against the bench's driver,
# up since the run began (a node joining a running graph), far more starts wait for
# Fast DDS's next announcement (bench/NOTES.md).
FRESH_REPS = 5
RATES = (100, 500, 1000)
SECONDS = 3.0             # per latency phase
SUSTAIN_RATES = (500, 1000, 1500, 2000, 2500, 3000, 4000)
SUSTAIN_SECONDS = 10.0


def sustained(node: rd.NodeUnderTest) -> tuple[float, list[dict[str, Any]]]:
    """Highest rate of SUSTAIN_RATES with every estimate back and no backlog at the end."""
    best, log = 0.0, []
    for rate in SUSTAIN_RATES:
        count = int(rate * SUSTAIN_SECONDS)
        phase = node.driver.run(rate, count, grace_s=3.0)
        lat = rd.latency_ms(phase)
        # Kept up: nothing lost, and the last tenth of the run was not queued behind
        # (median latency under 20 ms there; a node that falls behind grows without bound).
        tail = lat[-max(1, count // 10):] if lat.size else lat
        ok = not phase.refused and len(phase.received) >= count and tail.size > 0 and \
            float(np.median(tail)) < 20.0
        log.append({'rate': rate, 'received': len(phase.received), 'sent': len(phase.sent),
                    'refused': phase.refused,
                    'tail_p50_ms': float(np.median(tail)) if tail.size else None, 'ok': ok})
        if not ok:
            break
        best = float(rate)
    return best, log


def fresh_startup_s(name: str) -> float:
    """Start-up of ``name`` against a driver that starts with it (its own process)."""
    code = (f'import ros_driver as rd; rd.init(); node = rd.NodeUnderTest({name!r}); '
            'node.stop(); rd.shutdown(); print(node.startup_s)')
    done = subprocess.run([sys.executable, '-c', code], cwd=BENCH_DIR, env=ros_env(),
                          capture_output=True, text=True, timeout=120, check=True)
    return float(done.stdout.split()[-1])


def latency_run(name: str, lat: dict[int, dict[str, list[float]]],
                entry: dict[str, Any] | None) -> None:
    """
    Start the node and measure each rate of RATES into ``lat``.

    With ``entry``, also its start-up and RSS, and the sustained rate on its first run.
    """
    node = rd.NodeUnderTest(name)
    try:
        if entry is not None:
            entry['startup_s'].append(node.startup_s)
            entry['rss_mb'].append(node.rss_mb)
        node.driver.run(100, 200)  # warm-up
        for rate in RATES:
            count = int(rate * SECONDS)
            cpu_before = rd.cpu_s(node.proc.pid)
            phase = node.driver.run(rate, count)
            lat[rate]['cpu_us'].append((rd.cpu_s(node.proc.pid) - cpu_before) / count * 1e6)
            stats = rd.describe(rd.latency_ms(phase))
            lat[rate]['p50'].append(stats['p50'])
            lat[rate]['p99'].append(stats['p99'])
            lat[rate]['lost'].append(count - len(phase.received))
            if phase.refused:
                break  # the node fell behind; it would refuse faster rates too
            time.sleep(0.5)
        if entry is not None and 'sustained_hz' not in entry:
            entry['sustained_hz'], entry['sustain_log'] = sustained(node)
    finally:
        node.stop()


def empty_latency() -> dict[int, dict[str, list[float]]]:
    return {r: {'p50': [], 'p99': [], 'lost': [], 'cpu_us': []} for r in RATES}


def figures(lat: dict[int, dict[str, list[float]]], prefix: str = '') -> dict[str, Any]:
    out: dict[str, Any] = {}
    for rate in RATES:
        for q in ('p50', 'p99', 'cpu_us'):
            # No figure where every repetition stopped earlier (refused at a lower rate:
            # the node cannot keep up).
            unit = 'us' if q == 'cpu_us' else 'ms'
            out[f'{prefix}{q}_{rate}'] = figure(lat[rate][q], unit) if lat[rate][q] else None
        out[f'{prefix}lost_{rate}'] = lat[rate]['lost']
    return out


def main() -> int:
    names = sys.argv[1:] or list(rd.NODES)
    rd.init()
    res: dict[str, Any] = {}
    relay_all = empty_latency()
    try:
        for name in names:
            entry: dict[str, Any] = {'startup_s': [], 'rss_mb': []}
            for _ in range(STARTUP_REPS):
                node = rd.NodeUnderTest(name)
                node.stop()
                entry['startup_s'].append(node.startup_s)
                entry['rss_mb'].append(node.rss_mb)
                time.sleep(0.3)
            entry['fresh_startup_s'] = [fresh_startup_s(name) for _ in range(FRESH_REPS)]
            lat, paired = empty_latency(), empty_latency()
            for _ in range(REPS):
                # The relay again right before each repetition of a node: the shared
                # machine drifts within minutes, and a ratio is only as good as its pair.
                if name != 'relay':
                    latency_run('relay', paired, None)
                latency_run(name, lat, entry)
            for rate in RATES:
                for q in relay_all[rate]:
                    relay_all[rate][q] += paired[rate][q] + (lat[rate][q] if name == 'relay'
                                                             else [])
            out = {'startup_s': figure(entry['startup_s'], 's'),
                   'fresh_startup_s': figure(entry['fresh_startup_s'], 's'),
                   'rss_mb': figure(entry['rss_mb'], 'MB'),
                   'sustained_hz': entry['sustained_hz'], 'sustain_log': entry['sustain_log'],
                   **figures(lat)}
            if name != 'relay':
                out.update(figures(paired, 'relay_'))
            res[name] = out
            print(name, json.dumps({k: (v['median'] if isinstance(v, dict) else v)
                                    for k, v in out.items() if k != 'sustain_log'}),
                  file=sys.stderr)
        if 'relay' in res:  # every relay repetition of the run
            res['relay'].update(figures(relay_all))
    finally:
        rd.shutdown()
    save_results('nodes', res)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
