"""
``sysid fuse`` on a bag of the real rig (issue 23 item 6): the plant of config/tank_fusion.yaml
publishes its three sensors (20 Hz, 2 Hz 0.3 s late, 6.7 Hz), the kalman node fuses them,
the record node writes the sensors, the input, the true state and the node's ~/estimate to
one bag; ``sysid fuse BAG --params config/tank_fusion.yaml`` gives the node's estimates to
1e-9 and the node's per-sensor counts.
"""
from __future__ import annotations

import csv
import os
import subprocess

import numpy as np

from sysid.bag.streams import read_stamped_streams, StreamRequest

from node_support import config_file, Graph, node_executable

SAMPLES = 160  # 8 s of plant time at Ts = 0.05 s, 2 s of wall-clock time at 4x
SENSOR_TOPICS = ('plant/ultrasonic', 'plant/pressure', 'plant/flow')
#: The node's subscriptions lose nothing (reliable, keep-all): the bag has what it got.
LOSSLESS = [f'qos_overrides./{topic}.subscription.{policy}:={value}'
            for topic in (*SENSOR_TOPICS, 'plant/input')
            for policy, value in (('reliability', 'reliable'), ('history', 'keep_all'))]


def test_sysid_fuse_on_the_recorded_rig_gives_the_kalman_nodes_estimates(ros_domain, tmp_path,
                                                                         figures):
    # A history of 5 s instead of 1 s: on a loaded machine the node's executor takes the
    # 20 Hz sensor's backlog after the others', so that a measurement can reach it more than
    # 1 s of stamps late and be dropped (counted late); both the node and sysid fuse read
    # this file.
    text = config_file('tank_fusion.yaml').read_text()
    assert 'history_length: 1.0 ' in text
    config = tmp_path / 'tank_fusion.yaml'
    config.write_text(text.replace('history_length: 1.0 ', 'history_length: 5.0 '))
    bag = tmp_path / 'bag'
    recorded = [*SENSOR_TOPICS, 'plant/input', 'plant/measurement', 'plant/state',
                'kalman/estimate']
    graph = Graph(ros_domain, tmp_path)
    try:
        graph.start('kalman', 'kalman', '--params-file', str(config),
                    *[part for override in LOSSLESS for part in ('-p', override)])
        graph.spin_until(lambda: graph.status('/kalman') is not None, 'kalman diagnostics')
        graph.start('record', 'record', '-p', f'topics:=[{", ".join(recorded)}]',
                    '-p', f'output:={bag}')
        graph.start('plant', 'plant', '--params-file', str(config), '-p',
                    f'samples:={SAMPLES}', '-p', 'real_time_factor:=4.0',
                    # starts when plant/input and each sensor topic have the node and the
                    # recorder, and plant/state the recorder
                    '-p', 'wait_for_subscribers:=2', '-p', 'wait_for_state_subscribers:=1')
        # The plant ends by itself (samples); then every sensor sample has been used.
        graph.spin_until(lambda: graph.procs['plant'].poll() is not None, 'the plant to end',
                         timeout=90.0)
        assert graph.stop('plant') == 0, graph.log('plant')
        for sensor, count in (('ultrasonic', SAMPLES), ('pressure', SAMPLES // 10),
                              ('flow', -(-SAMPLES // 3))):
            graph.wait_diagnostics(f'/kalman: {sensor}', 'samples', str(count))
        late = graph.value('/kalman: pressure', 'late')
        graph.spin(0.5)  # the last estimates reach the recorder (reliable)
        assert graph.stop('record') == 0, graph.log('record')
    finally:
        graph.close()
    out = tmp_path / 'fused.csv'
    result = subprocess.run([str(node_executable('sysid')), 'fuse', str(bag), '--params',
                             str(config), '--out', str(out)], capture_output=True, text=True,
                            timeout=120, env=dict(os.environ))
    assert result.returncode == 0, result.stderr
    rows = {line.split()[0]: line.split() for line in result.stdout.splitlines()
            if line.strip().split()[:1] in (['ultrasonic'], ['pressure'], ['flow'])}
    assert [rows[name][2] for name in ('ultrasonic', 'pressure', 'flow')] == \
        [str(SAMPLES), str(SAMPLES // 10), str(-(-SAMPLES // 3))], result.stdout
    assert all(rows[name][4] == '0' and rows[name][5] == '0' for name in rows), result.stdout
    assert 'RMSE of the fused estimate against /plant/state' in result.stdout
    with open(out) as file:
        fused = {int(row['stamp_ns']): [float(row['level']), float(row['disturbance'])]
                 for row in csv.DictReader(file)}
    # The node's estimates in the bag, the last one of each stamp (a re-run re-publishes).
    estimates = read_stamped_streams(bag, {'x': StreamRequest('kalman/estimate',
                                                              ('level', 'disturbance'))})['x']
    latest = dict(zip(estimates.stamp_ns.tolist(), estimates.values))
    assert set(latest) <= set(fused)
    assert max(latest) == max(fused) and len(latest) >= 0.9 * len(fused)
    err = max(float(np.max(np.abs(np.array(fused[s]) - x))) for s, x in latest.items())
    figures.append(f'sysid fuse on the recorded rig: max |fuse - kalman node| = {err:.3g} '
                   f'over {len(latest)} stamps ({len(fused)} fused)')
    assert err <= 1e-9
    assert late == '0'


def test_the_offline_defaults_are_the_nodes():
    # sysid fuse fills in what a params file leaves out as the node's parameter table does
    from estimation_nodes.params import KALMAN, sensor_specs
    from sysid.estimators.fusion_bag import NODE_DEFAULTS
    table = {spec.name: spec.default for spec in (*KALMAN, *sensor_specs('a'))}
    assert {name: table[name] for name in NODE_DEFAULTS} == dict(NODE_DEFAULTS)
    assert table['sensors.a.topic'] == 'plant/a'
