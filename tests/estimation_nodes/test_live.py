"""
The live node over a real WebSocket: a Foxglove protocol client (foxglove_client.py) gets
the kalman node's estimate and covariance equal to the ROS topics (to 1e-12: JSON carries
the float64 values exactly, repr round-trips), two clients at once get the same, clients
that send garbage or drop mid-frame do not stop the server, the shipped layout names only
channels the node advertises, and ``live --bag`` serves a bag's values.
"""
from __future__ import annotations

import json
from pathlib import Path
import socket
import time
from typing import Any, Callable

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from estimation_nodes.conversions import joint_state
from estimation_nodes.live_layout import layout, layout_topics
from estimation_nodes.qos import DATA_QOS
from foxglove_client import connect_when_up, FoxgloveClient
from sysid.bag.reading import read_raw_messages
from sysid.timebase import from_stamp, to_ns
from sysid.view.decoding import decode, DecodedJointState

from node_support import config_file, Graph, node_executable, PREFIX, WAIT_S
from support import REPO

pytestmark = pytest.mark.ros
START = 1_765_432_100_000_000_000
TS = 0.1


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return int(sock.getsockname()[1])


def _wait(done: Callable[[], Any], what: str, timeout: float = WAIT_S) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, f'timed out: {what}'
        time.sleep(0.05)


def _stamp(message: dict[str, Any]) -> int:
    return from_stamp(message['timestamp']['sec'], message['timestamp']['nsec'])


def _publish_samples(graph: Graph, first: int, count: int) -> None:
    """Publish pump input and level measurement of samples first..first+count-1."""
    rng = np.random.default_rng(first)
    for k in range(first, first + count):
        stamp = START + to_ns(k * TS)
        graph.u_pub.publish(joint_state(['pump'], np.array([5.0 + (k // 20) % 2]), stamp))
        graph.y_pub.publish(joint_state(['level'], rng.normal(1.0, 0.1, 1), stamp))
        graph.spin(0.01)


def _start_kalman_and_live(graph: Graph, port: int) -> None:
    graph.collector.subscribe(['kalman/estimate', 'kalman/covariance'])
    graph.start('kalman', 'kalman', '--params-file', str(config_file('kalman.yaml')))
    graph.start('live', 'live', '-p', f'port:={port}', '-p', 'estimators:=[kalman]')
    graph.u_pub = graph.node.create_publisher(JointState, 'plant/input', DATA_QOS)  # type: ignore
    graph.y_pub = graph.node.create_publisher(JointState, 'plant/measurement',  # type: ignore
                                              DATA_QOS)
    graph.collector.wait_matched(['kalman/estimate', 'kalman/covariance'], WAIT_S)
    graph.spin_until(lambda: graph.y_pub.get_subscription_count() >= 2,  # type: ignore
                     'kalman and live to subscribe to plant/measurement')
    graph.spin_until(lambda: graph.u_pub.get_subscription_count() >= 1,  # type: ignore
                     'kalman to subscribe to plant/input')


def _assert_same_as_ros(client: FoxgloveClient, graph: Graph, topic: str) -> int:
    """Each message on the client equals the ROS message of its stamp; return the count.

    Of the first samples the test's collector may have missed some (see the test); those
    stamps are left out.
    """
    series = graph.collector.series[topic]
    by_stamp = dict(zip(series.stamps, series.rows))
    got = [m for m in client.received(f'/{topic}') if _stamp(m) in by_stamp]
    for message in got:
        expected = by_stamp[_stamp(message)]
        values = [message['values'][n] for n in series.names]
        assert np.max(np.abs(np.array(values) - expected)) <= 1e-12, topic
    return len(got)


def _misbehave(url: str, port: int) -> None:
    """A client that sends garbage, one that drops mid-frame, and raw bytes that are no HTTP."""
    rude = connect_when_up(url)
    rude.send('not json {{')
    rude.send(json.dumps({'op': 'subscribe', 'subscriptions': 'all of them'}))
    rude.send(b'\x07' + bytes(range(256)))
    rude.close()
    cut = connect_when_up(url)
    # A masked text frame announcing 4096 bytes, then 3 of them, then the socket closes.
    cut.socket.sendall(b'\x81\xfe\x10\x00' + b'\x01\x02\x03\x04' + b'abc')
    cut.socket.close()
    with socket.create_connection(('127.0.0.1', port)) as raw:
        raw.sendall(b'\x00\xff garbage, no HTTP \r\n\r\n' * 10)


def test_clients_get_the_kalman_estimate_and_covariance_of_the_ros_topics(
        graph: Graph) -> None:
    port = _free_port()
    url = f'ws://127.0.0.1:{port}'
    _start_kalman_and_live(graph, port)
    clients = [FoxgloveClient(url), FoxgloveClient(url)]
    try:
        _publish_samples(graph, 0, 5)  # the channels appear with their first messages
        _wait(lambda: all({'/kalman/estimate', '/kalman/covariance'} <= c.topics()
                          for c in clients), 'both clients to see the kalman channels')
        _publish_samples(graph, 5, 80)
        _misbehave(url, port)
        _publish_samples(graph, 85, 40)
        # The collector's reader matched the kalman's writer before the first sample, but the
        # writer may match the reader a little later (three workers on two cores): the
        # samples from the sixth on, sent once both clients saw the kalman's channels, all
        # have their estimate on the ROS topic.
        estimates = graph.collector.series['kalman/estimate']
        graph.spin_until(lambda: sum(s >= START + to_ns(5 * TS) for s in estimates.stamps)
                         >= 120, 'the estimates of samples 5 to 124 on the ROS topic')
        _wait(lambda: all(len(c.received('/kalman/covariance')) >= 110 for c in clients),
              'the clients to receive the covariances')
        for client in clients:
            assert client.ws.subprotocol == 'foxglove.sdk.v1'
            assert 'time' in client.server_info['capabilities']
            channel = next(c for c in client.channels.values()
                           if c['topic'] == '/kalman/estimate')
            assert channel['encoding'] == 'json'
            assert channel['schemaEncoding'] == 'jsonschema'
            schema = json.loads(channel['schema'])
            assert set(schema['properties']['values']['properties']) == {'level', 'disturbance'}
            for topic in ('kalman/estimate', 'kalman/covariance'):
                assert _assert_same_as_ros(client, graph, topic) >= 110, topic
            late = [m for m in client.received('/kalman/estimate') if _stamp(m) >=
                    START + to_ns(100 * TS)]
            assert len(late) >= 20, 'messages after the misbehaving clients'
            _assert_band(client)
        assert graph.procs['live'].poll() is None, graph.log('live')
    finally:
        for client in clients:
            client.close()


def _assert_band(client: FoxgloveClient) -> None:
    """The band is the estimate +- 2 sqrt(P[i,i]) of the covariance of the same stamp."""
    covariance = {_stamp(m): m['values'] for m in client.received('/kalman/covariance')}
    # A client may miss a covariance the server sent while it subscribed: the bands of the
    # covariances it has are checked (nearly all of them).
    bands = [band for band in client.received('/kalman/estimate_band')
             if _stamp(band) in covariance]
    assert len(bands) >= 100
    for band in bands:
        p = covariance[_stamp(band)]
        for name in ('level', 'disturbance'):
            sigma = np.sqrt(p[f'P[{name},{name}]'])
            values = band['values']
            assert values[f'{name}_plus_2sigma'] - values[name] == pytest.approx(2 * sigma)
            assert values[name] - values[f'{name}_minus_2sigma'] == pytest.approx(2 * sigma)


def test_the_shipped_layout_names_only_channels_live_advertises(graph: Graph) -> None:
    shipped = PREFIX / 'share' / 'estimation_nodes' / 'foxglove' / 'estimators.json'
    assert json.loads(shipped.read_text()) == json.loads(layout().to_json())
    assert (REPO / 'layouts' / 'estimators.json').read_text() == shipped.read_text()
    named = layout_topics(json.loads(shipped.read_text()))
    assert {'/kalman/estimate_band', '/kalman/nis', '/diagnostics'} <= named
    port = _free_port()
    graph.start('live', 'live', '-p', f'port:={port}')
    client = FoxgloveClient(f'ws://127.0.0.1:{port}')
    try:
        graph.start('kalman', 'kalman', '--params-file', str(config_file('kalman.yaml')))
        graph.start('observer', 'observer', '--params-file', str(config_file('observer.yaml')))
        graph.start('plant', 'plant', '--params-file', str(config_file('plant.yaml')),
                    '-p', 'samples:=600', '-p', 'real_time_factor:=20.0',
                    '-p', 'wait_for_subscribers:=3')
        _wait(lambda: named <= client.topics(),
              f'channels {sorted(named - client.topics())}', timeout=60)
    finally:
        client.close()


def _recorded_measurements(bag: Path) -> dict[int, list[float]]:
    messages, _ = read_raw_messages(bag, ['plant/measurement'])
    decoded = [decode(m.msgtype, m.data) for m in messages]
    return {d.stamp_ns: d.values.tolist() for d in decoded
            if isinstance(d, DecodedJointState)}


def test_live_bag_serves_the_recorded_values() -> None:
    import os
    import subprocess
    bag = REPO / 'bags' / 'fopdt_prbs'
    port = _free_port()
    proc = subprocess.Popen([str(node_executable('live')), '--bag', str(bag), '--ros-args',
                             '-p', f'port:={port}', '-p', 'rate:=8.0', '-p', 'paused:=true'],
                            env=dict(os.environ), stderr=subprocess.PIPE)
    client = FoxgloveClient(f'ws://127.0.0.1:{port}')
    try:
        _wait(lambda: client.server_info, 'serverInfo')
        assert 'playbackControl' in client.server_info['capabilities']
        time.sleep(0.5)
        assert not client.received('/plant/measurement'), 'paused:=true sent messages'
    finally:
        client.close()
        proc.terminate()
        proc.wait(15)
    proc = subprocess.Popen([str(node_executable('live')), '--bag', str(bag), '--ros-args',
                             '-p', f'port:={port}', '-p', 'rate:=2.0'], env=dict(os.environ))
    client = FoxgloveClient(f'ws://127.0.0.1:{port}')
    try:
        recorded = _recorded_measurements(bag)
        # The bag's 8 s play in 4 s; the client subscribes when the channel appears with its
        # first message, so it misses the first few.
        _wait(lambda: len(client.received('/plant/measurement')) >= 0.9 * len(recorded),
              "the bag's measurements", timeout=30)
        for message in client.received('/plant/measurement'):
            assert list(message['values'].values()) == recorded[_stamp(message)]
    finally:
        client.close()
        proc.terminate()
        proc.wait(15)
