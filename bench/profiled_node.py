"""
The kalman node under cProfile or with its message callbacks timed (bench_fusion.py).

``FUSION_BENCH_PROFILE=DIR`` runs ``estimation_nodes.kalman.main`` with the command line it
is given under cProfile and writes DIR/kalman-PID.prof when the node stops (SIGINT ends
its spin normally). ``FUSION_BENCH_TIMING=DIR`` instead times each message callback of
the fusion node (decode, session, publish: from its take to its return) with
``time.perf_counter`` and writes the durations [s] per topic to DIR/kalman-PID.json.
"""
from __future__ import annotations

import cProfile
import json
import os
from pathlib import Path
import sys
import time
from typing import Any, Callable

from estimation_nodes import fusion_node
from estimation_nodes.kalman import main


def _timed(function: Callable[..., Any], spent: list[float]) -> Callable[..., Any]:
    def timed(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            spent.append(time.perf_counter() - start)
    return timed


def _timed_callbacks(durations: dict[str, list[float]]) -> None:
    """
    Wrap each message callback the fusion node subscribes, recording its duration.

    Also the parts: the session's add_measurement (the filter and the publishing of its
    estimates) and the node's ``fused`` (publishing one estimate), under 'add_measurement'
    and 'fused'.
    """
    session = fusion_node.FusionSession
    session.add_measurement = _timed(  # type: ignore[method-assign]
        session.add_measurement, durations.setdefault('add_measurement', []))
    fusion_node.FusionNode.fused = _timed(  # type: ignore[method-assign]
        fusion_node.FusionNode.fused, durations.setdefault('fused', []))
    subscribe = fusion_node.FusionNode._subscribe  # noqa: SLF001

    def timed_subscribe(node: Any, topic: str, take: Callable[[Any], None],
                        message_type: Any = None) -> None:
        subscribe(node, topic, _timed(take, durations.setdefault(topic, [])), message_type)
    fusion_node.FusionNode._subscribe = timed_subscribe  # type: ignore[method-assign]


def profiled() -> int:
    """Run the node profiled or timed; write the result however it ends."""
    timing = os.environ.get('FUSION_BENCH_TIMING')
    folder = Path(timing or os.environ['FUSION_BENCH_PROFILE'])
    folder.mkdir(parents=True, exist_ok=True)
    if timing:
        durations: dict[str, list[float]] = {}
        _timed_callbacks(durations)
        try:
            return int(main(sys.argv))
        finally:
            (folder / f'kalman-{os.getpid()}.json').write_text(json.dumps(durations))
    profile = cProfile.Profile()
    try:
        return int(profile.runcall(main, sys.argv))
    finally:
        profile.dump_stats(str(folder / f'kalman-{os.getpid()}.prof'))


if __name__ == '__main__':
    raise SystemExit(profiled())
