"""
What bench_fusion.py decides from its counts: the growth of the node's counters, kept up.

No ROS here (tests/sysid/test_bench_fusion_verdict.py calls it on plain dictionaries).
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

#: A run whose last tenth has a median latency beyond this [ms] was queueing (not kept up).
BACKLOG_MS = 20.0
#: Counters of each sensor's diagnostics status that must not grow during a run.
MUST_STAY = ('late', 'rejected', 'duplicates', 'gated')
#: Counters of the node's own status that must not grow during a run.
MUST_STAY_TOTAL = ('late_inputs', 'rejected_inputs', 'off_grid', 'callback_errors')
#: The node's own status in /diagnostics (a sensor's is '/kalman: NAME').
NODE_STATUS = '/kalman'


def _count(statuses: Mapping[str, Mapping[str, str]], status: str, key: str) -> int:
    return int(statuses.get(status, {}).get(key, 0))


def counter_growth(sensors: Sequence[str], before: Mapping[str, Mapping[str, str]] | None,
                   after: Mapping[str, Mapping[str, str]] | None) -> dict[str, int] | None:
    """
    Return how much each counter of the fusion node's diagnostics grew over a run.

    ``before`` and ``after`` are the node's statuses (name: {key: value}) of /diagnostics;
    keys ``SENSOR.COUNTER`` for each sensor, the node's counters by their own name. None
    when either snapshot is missing.
    """
    if before is None or after is None:
        return None
    growth = {}
    for name in sensors:
        status = f'{NODE_STATUS}: {name}'
        for key in ('samples', *MUST_STAY, 'timeouts'):
            growth[f'{name}.{key}'] = _count(after, status, key) - _count(before, status, key)
    for key in ('updates', 'reruns', *MUST_STAY_TOTAL):
        growth[key] = _count(after, NODE_STATUS, key) - _count(before, NODE_STATUS, key)
    return growth


def kept_up(*, sent: int, returned: int, refused: bool, tail_p50_ms: float | None,
            sent_per_sensor: Mapping[str, int] | None = None,
            growth: Mapping[str, Any] | None = None) -> bool:
    """
    Return whether nothing was lost and the node kept up.

    Every message came back, none queued at the end (the median latency of the last tenth
    under BACKLOG_MS) and, with ``sent_per_sensor`` (a fusion node), the node counted each
    message on its sensor and no late, rejected, duplicate or gated message and no callback
    error. A reliable keep-all reader that falls behind loses nothing, but its latency grows
    without bound (bench_nodes.py's sustained rate checks the same). Re-runs are allowed.
    """
    ok = not refused and returned == sent and tail_p50_ms is not None and \
        tail_p50_ms < BACKLOG_MS
    if sent_per_sensor is None:
        return ok
    return ok and growth is not None and all(
        growth[f'{name}.samples'] == count and
        not any(growth[f'{name}.{key}'] for key in MUST_STAY)
        for name, count in sent_per_sensor.items()) and \
        not any(growth[key] for key in MUST_STAY_TOTAL)
