"""Shared helpers of the benchmark scripts: timing, repetitions and the result file."""
from __future__ import annotations

import json
import os
from pathlib import Path
import statistics
import subprocess
import sys
import time
from typing import Any, Callable, Sequence

__all__ = ['BENCH_DIR', 'OUT_DIR', 'Figure', 'child_peak_rss_mb', 'figure', 'load_results',
           'repeat', 'ros_env', 'save_results']

BENCH_DIR = Path(__file__).resolve().parent
ROOT = BENCH_DIR.parent
OUT_DIR = Path(os.environ.get('BENCH_OUT', ROOT / 'out' / 'bench'))

Figure = dict[str, Any]


def repeat(fn: Callable[[], float], reps: int, warmup: int = 1) -> list[float]:
    """Call fn (which returns one measured figure) warmup + reps times; keep the last reps."""
    for _ in range(warmup):
        fn()
    return [fn() for _ in range(reps)]


def timed(fn: Callable[[], Any]) -> float:
    """Wall time of one call [s]."""
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def figure(values: Sequence[float], unit: str, **extra: Any) -> Figure:
    """A measured figure: median, min and max over the repetitions."""
    vals = [float(v) for v in values]
    return {'median': statistics.median(vals), 'min': min(vals), 'max': max(vals),
            'n': len(vals), 'unit': unit, 'values': vals, **extra}


def save_results(name: str, results: dict[str, Any]) -> Path:
    """Write one script's results as JSON under OUT_DIR."""
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    path = OUT_DIR / f'{name}.json'
    path.write_text(json.dumps(results, indent=1))
    return path


def load_results() -> dict[str, Any]:
    """Read every result file of OUT_DIR."""
    return {p.stem: json.loads(p.read_text()) for p in sorted(OUT_DIR.glob('*.json'))}


def ros_env() -> dict[str, str]:
    """The environment of a DDS run: loopback only, the bench's own domain id."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('ROS_DOMAIN_ID', '71')
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    return env


def child_peak_rss_mb(code: str, env: dict[str, str] | None = None,
                      timeout: float = 600.0) -> tuple[float, str]:
    """Run python -c code in a fresh process; return its peak RSS [MB] and stdout."""
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          env=env, timeout=timeout, check=True)
    # The child prints its own peak RSS (ru_maxrss, kB on Linux) as its last line.
    lines = proc.stdout.strip().splitlines()
    return float(lines[-1]) / 1024.0, '\n'.join(lines[:-1])
