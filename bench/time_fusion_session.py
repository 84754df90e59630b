"""
The fusion session alone on arrays: microseconds per measurement, no ROS.

config/tank_fusion.yaml's kalman section (three sensors, the node's gate 1e-6), each sensor
at 100 Hz a third of a period apart and the input at 100 Hz, N periods; two orders of
arrival: the input first in each period (in order, no re-run), and the input a period late
with its value unchanged (a driver under lag: each input older than the newest
measurement). ``--mode`` steady_state drops the flow meter (it alone observes no level, so
that mode refuses it). Prints us per measurement (the inputs' time included) and the
re-runs; the best of ``--repeat`` runs, as the machine is shared.

    PYTHONPATH=. .venv/bin/python bench/time_fusion_session.py [--mode M] [--periods N]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from sysid.estimators.fusion import FusedSteps, FusionSession, session_from_params
from sysid.io.config import parameters_section, read_params_document

ROOT = Path(__file__).resolve().parent.parent
PERIOD_NS = 10_000_000
NOISE = {'ultrasonic': 0.1, 'pressure': 0.01, 'flow': 0.05}


def params(mode: str) -> dict[str, object]:
    path = ROOT / 'config' / 'tank_fusion.yaml'
    document = read_params_document(path)
    flat: dict[str, object] = {}
    for name in ('/**', 'kalman'):
        flat.update(parameters_section(str(path), name, document.get(name)) or {})
    flat.update({'mode': mode, 'gating.false_alarm': 1e-6, 'x0': [1.0, 0.0]})
    if mode == 'steady_state':
        flat['sensors'] = ['ultrasonic', 'pressure']
    return flat


def events(names: list[str], periods: int, input_lag: int) -> list[tuple[str, int, float]]:
    rng = np.random.default_rng(0)
    out: list[tuple[int, int, tuple[str, int, float]]] = []
    for k in range(periods):
        base = 1_000_000_000 + k * PERIOD_NS
        out.append((base + input_lag * PERIOD_NS, 0, ('', base, 0.0)))
        for i, name in enumerate(names):
            stamp = base + i * PERIOD_NS // 3
            value = (0.0 if name == 'flow' else 1.0) + NOISE[name] * rng.standard_normal()
            out.append((stamp, 1, (name, stamp, value)))
    return [event for _, _, event in sorted(out)]


def feed(session: FusionSession, stream: list[tuple[str, int, float]]) -> None:
    for name, stamp, value in stream:
        if name:
            session.add_measurement(name, stamp, [value])
        else:
            session.add_input(stamp, [value])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--mode', default='time_varying')
    parser.add_argument('--periods', type=int, default=3000)
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args()
    flat = params(args.mode)
    names = [str(name) for name in flat['sensors']]  # type: ignore[attr-defined]
    for label, lag in (('input in order', 0), ('input a period late', 1)):
        stream = events(names, args.periods, lag)
        best = float('inf')
        for _ in range(args.repeat):
            session = session_from_params(flat, FusedSteps())
            feed(session, stream[:300])
            start = time.perf_counter()
            feed(session, stream[300:])
            best = min(best, time.perf_counter() - start)
        measurements = sum(1 for name, _, _ in stream[300:] if name)
        print(f'{args.mode}, {label}: {best / measurements * 1e6:.1f} us per measurement, '
              f'{session.totals["reruns"]} re-runs')


if __name__ == '__main__':
    main()
