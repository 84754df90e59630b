"""
Record, then replay: a Kalman filter fed from the replayed bag publishes the same
estimates, to 1e-9, as the one that ran live beside the recorder.

The equality holds when neither filter had to give up on an input (the pipeline's
``input_wait`` of 10 s waits out a paused machine); a failure names what they warned about.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from estimation_nodes.pipeline import NodeSpec, run_pipeline
from sysid.bag.reading import bag_info

from node_support import config_file

SAMPLES = 1000
ESTIMATE = ['kalman/estimate', 'kalman/covariance']


def test_estimates_from_replayed_bag_equal_live_estimates(
        ros_domain: int, extra_ros_domain: int, tmp_path: Path) -> None:
    bag = tmp_path / 'run'
    kalman = NodeSpec('kalman', [config_file('kalman.yaml')], outputs=ESTIMATE)
    record = NodeSpec('record', params={'output': str(bag), 'max_messages': str(3 * SAMPLES)},
                      stops_by_itself=True)
    live = run_pipeline(ros_domain, NodeSpec('plant', [config_file('plant.yaml')],
                                             {'real_time_factor': '100.0'}),
                        [kalman, record], SAMPLES, tmp_path / 'live')
    info = bag_info(bag)
    assert info.complete
    assert {t.name: t.count for t in info.topics} == \
        {'/plant/input': SAMPLES, '/plant/measurement': SAMPLES, '/plant/state': SAMPLES}

    replay = NodeSpec('replay', params={'bag': str(bag), 'rate': '20.0',
                                        'topics': '[/plant/input, /plant/measurement]'})
    replayed = run_pipeline(extra_ros_domain, replay, [kalman], SAMPLES, tmp_path / 'replay',
                            source_topics=('plant/input', 'plant/measurement'))
    warnings = node_warnings(tmp_path)
    for topic in ESTIMATE:
        assert replayed[topic].stamps == live[topic].stamps, warnings
        err = np.max(np.abs(replayed[topic].values() - live[topic].values()))
        assert err <= 1e-9, f'{topic}: max |replayed - live| = {err:.3g}; {warnings}'


def node_warnings(tmp_path: Path) -> str:
    """What the two filters warned about (what they gave up on), for a failure's message."""
    lines = [f'{log.parent.name}: {line}' for log in sorted(tmp_path.glob('*/*_kalman.log'))
             for line in log.read_text(errors='replace').splitlines()
             if '[WARN]' in line or '[ERROR]' in line]
    return 'the filters warned: ' + ' | '.join(lines) if lines else 'no warnings from the filters'
