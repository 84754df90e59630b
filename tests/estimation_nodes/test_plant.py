"""The plant node: following plant/command, refusing bad commands and bad runtime noise."""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess

import numpy as np
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState

from estimation_nodes.conversions import joint_state
from estimation_nodes.pipeline import Collector
from estimation_nodes.qos import DATA_QOS

from node_support import config_file, node_executable


def test_plant_follows_plant_command_and_drops_bad_commands(ros_domain: int,
                                                            tmp_path: Path) -> None:
    log = tmp_path / 'plant.log'
    with open(log, 'wb') as out:
        proc = subprocess.Popen(
            [str(node_executable('plant')), '--ros-args', '--params-file',
             str(config_file('plant.yaml')), '-p', 'excitation.type:=topic',
             '-p', 'excitation.level:=1.5', '-p', 'real_time_factor:=20.0',
             '-p', 'wait_for_subscribers:=1'],
            stdout=out, stderr=subprocess.STDOUT, env=dict(os.environ))
    collector = Collector(ros_domain, 'commander')
    try:
        command = collector.node.create_publisher(JointState, 'plant/command', DATA_QOS)
        collector.subscribe(['plant/input', 'plant/measurement'])
        inputs = collector.series['plant/input']
        assert collector.spin_until(lambda: len(inputs.stamps) >= 5, 30.0)
        assert set(inputs.values()[:5, 0]) == {1.5}  # excitation.level until a command
        bad = JointState(name=['pump'], position=[float('nan')])
        for value in (3.0, 7.0):
            assert command.get_subscription_count() == 1
            command.publish(bad)
            command.publish(joint_state(['pump'], np.array([value]), 0))
            seen = len(inputs.stamps)
            assert collector.spin_until(
                lambda v=value: len(inputs.stamps) > seen + 3 and inputs.rows[-1][0] == v, 10.0)
        client = AsyncParameterClient(collector.node, 'plant')
        assert client.wait_for_services(timeout_sec=10.0)
        future = client.set_parameters([Parameter('noise.R', value=[-1.0])])
        collector.spin_until(future.done, 10.0)
        refused = future.result().results[0]
        assert not refused.successful and 'noise.R must be positive semi-definite' in \
            refused.reason
        values = set(inputs.values()[:, 0])
        assert values <= {1.5, 3.0, 7.0}, values
        stamps = np.array(inputs.stamps)
        k = (stamps - stamps[0]) / 1e8  # ROS time: the start time plus k * Ts
        np.testing.assert_array_equal(k, np.arange(len(k)))
        assert stamps[0] > 1_500_000_000 * 10**9
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)
        collector.close()
    text = log.read_text()
    assert 'dropped a message on plant/command: non-finite' in text
    assert proc.returncode == 0 and 'Traceback' not in text
