"""
Stamps and overload through real nodes: a replay far faster than the estimator, stray and
duplicate stamps, a restarted source, a dead input topic, a subscriber that stops.

Each test reproduces a figure of the fault report it fixes: the FOPDT bag replayed at rate
10000 gave 4000 samples with 3999 held inputs (4895 processed and 5 restarts at rate 1000
before that); one stray stamp restarted the filter; with the input topic dead the
estimates came 500 samples late (now each prediction comes input_wait late, and the
estimate does not wait for its own input); the plant said "done" with samples
unacknowledged.
"""
from __future__ import annotations

from pathlib import Path
import signal
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
from sensor_msgs.msg import JointState

from estimation_nodes.conversions import joint_state
from estimation_nodes.pipeline import LOSSLESS_INPUTS
from estimation_nodes.qos import DATA_QOS
from sysid import (
    continuous_model_from_params,
    kalman_from_params,
    load_params,
    model_from_params,
    run_stamped,
    timing_from_params,
)
from sysid.bag.cdr import decode_joint_state
from sysid.bag.reading import read_raw_messages
from sysid.io.config import guard_settings_from_params
from sysid.timebase import to_ns as s_to_ns

from node_support import config_file, Graph, WAIT_S
from support import REPO

TANK = config_file('tank.yaml')
FOPDT = config_file('kalman_fopdt.yaml')
TS = 0.1
START = 1_765_432_100_000_000_000  # a ROS time [ns]
LOSSLESS = tuple(a for key, value in LOSSLESS_INPUTS.items() for a in ('-p', f'{key}:={value}'))


def _offline(params: dict[str, Any], u_stamps: list[int], u: np.ndarray, y_stamps: list[int],
             y: np.ndarray) -> Any:
    model = model_from_params(params)
    return run_stamped(lambda: kalman_from_params(params), timing_from_params(params, model),
                       continuous_model_from_params(params), u_stamps, u, y_stamps, y,
                       guard_settings_from_params(params))


def _max_error(live: np.ndarray, offline: Any) -> float:
    expected = offline.fields['x_post'].reshape(len(offline.stamp_ns), -1)
    assert live.shape == expected.shape, (live.shape, expected.shape)
    return float(np.max(np.abs(live - expected)))


def _bag_topic(bag: Path, topic: str) -> tuple[list[int], np.ndarray]:
    messages, _ = read_raw_messages(bag, [topic])
    decoded = [decode_joint_state(m.data) for m in messages]
    assert all(d is not None for d in decoded)
    return [d[2] for d in decoded if d], np.array([d[1] for d in decoded if d])


def test_replay_ten_thousand_times_faster_than_real_time_uses_each_sample_once_with_its_input(
        graph: Graph) -> None:
    bag = REPO / 'bags' / 'fopdt_prbs'
    graph.collector.subscribe(['kalman/estimate'])
    graph.start('kalman', 'kalman', '--params-file', str(FOPDT), *LOSSLESS)
    graph.collector.wait_matched(['kalman/estimate'], WAIT_S)
    graph.spin_until(lambda: graph.status('/kalman'), 'diagnostics of /kalman')
    graph.start('replay', 'replay', '-p', f'bag:={bag}', '-p', 'rate:=10000.0',
                '-p', 'wait_for_subscribers:=1',
                '-p', 'topics:=[/plant/input, /plant/measurement]')
    series = graph.collector.series['kalman/estimate']
    graph.spin_until(lambda: len(series.stamps) >= 4000, '4000 estimates', timeout=90.0)
    graph.wait_diagnostics('/kalman', 'samples', '4000')
    # The replay ends by itself once the acknowledgements are in (they come with the
    # writer's next heartbeat); a SIGINT before would cut its closing line.
    graph.spin_until(lambda: graph.procs['replay'].poll() is not None, 'the replay to end')
    assert graph.stop('replay') == 0
    graph.spin(1.0)
    u_stamps, u = _bag_topic(bag, '/plant/input')
    y_stamps, y = _bag_topic(bag, '/plant/measurement')
    assert series.stamps == y_stamps  # 4000, each once, in order
    offline = _offline(load_params(FOPDT, 'kalman'), u_stamps, u, y_stamps, y)
    assert _max_error(series.values(), offline) <= 1e-9
    for key in ('missing_input', 'late_input', 'input_timeouts', 'restarts', 'stray',
                'duplicates', 'late'):
        assert graph.value('/kalman', key) == '0', (key, graph.value('/kalman', key))
    assert 'every reliable subscriber has them' in graph.log('replay')


def _publish(graph: Graph, pubs: tuple[Any, Any], part: str, stamp: int, value: float) -> None:
    pub = pubs[0] if part == 'u' else pubs[1]
    pub.publish(joint_state(['pump' if part == 'u' else 'level'], np.array([value]), stamp))


def _tank_graph(graph: Graph, *ros_args: str,
                outputs: tuple[str, ...] = ('kalman/estimate',)) -> tuple[Any, Any]:
    graph.collector.subscribe(list(outputs))
    graph.start('kalman', 'kalman', '--params-file', str(TANK), *LOSSLESS, *ros_args)
    pubs = (graph.node.create_publisher(JointState, 'plant/input', DATA_QOS),
            graph.node.create_publisher(JointState, 'plant/measurement', DATA_QOS))
    graph.collector.wait_matched(['kalman/estimate'], WAIT_S)
    graph.spin_until(lambda: all(p.get_subscription_count() for p in pubs), 'kalman to subscribe')
    graph.spin_until(lambda: graph.status('/kalman'), 'diagnostics of /kalman')
    return pubs


def _pairs(n: int, seed: int, offset: int = START) -> tuple[list[int], np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    stamps = [offset + s_to_ns(k * TS) for k in range(n)]
    return stamps, rng.uniform(0.0, 5.0, (n, 1)), 1.0 + rng.normal(0.0, 0.05, (n, 1))


def test_stray_and_duplicate_stamps_are_dropped_and_counted_and_restart_nothing(
        graph: Graph) -> None:
    pubs = _tank_graph(graph)
    stamps, u, y = _pairs(100, seed=21)
    strays = {20: 0, 40: START + s_to_ns(1e6), 70: -5 * 10**9}  # zero, far future, negative
    for k, stamp in enumerate(stamps):
        if k == 60:  # a duplicate that arrives before its pair is complete
            _publish(graph, pubs, 'y', stamp, y[k, 0])
            _publish(graph, pubs, 'y', stamp, 50.0)
            _publish(graph, pubs, 'u', stamp, u[k, 0])
        else:
            _publish(graph, pubs, 'u', stamp, u[k, 0])
            _publish(graph, pubs, 'y', stamp, y[k, 0])
        if k in strays:
            _publish(graph, pubs, 'y', strays[k], 50.0)
        graph.spin(0.003)
    series = graph.collector.series['kalman/estimate']
    graph.spin_until(lambda: len(series.stamps) >= 100, '100 estimates')
    graph.wait_diagnostics('/kalman', 'samples', '100')
    graph.spin(0.5)
    assert series.stamps == stamps  # none twice, none from a stray
    offline = _offline(load_params(TANK, 'kalman'), stamps, u, stamps, y)
    assert _max_error(series.values(), offline) <= 1e-9
    assert (graph.value('/kalman', 'stray'), graph.value('/kalman', 'duplicates'),
            graph.value('/kalman', 'restarts')) == ('3', '1', '0')
    status = graph.status('/kalman')
    assert status is not None and status.level == DiagnosticStatus.WARN
    assert '3 measurements stray stamps' in status.message and \
        '1 measurements duplicate stamps' in status.message
    assert 'dropped measurement(s) with stray stamps' in graph.log('kalman')


def test_a_restarted_source_restarts_the_estimator_once_after_five_samples(graph: Graph) -> None:
    pubs = _tank_graph(graph)
    stamps, u, y = _pairs(40, seed=22)
    again, u2, y2 = _pairs(40, seed=23, offset=START - s_to_ns(3600.0))  # an hour back
    for k in range(80):
        stamp, uk, yk = (stamps[k], u[k], y[k]) if k < 40 else (again[k - 40], u2[k - 40],
                                                                 y2[k - 40])
        _publish(graph, pubs, 'u', stamp, uk[0])
        _publish(graph, pubs, 'y', stamp, yk[0])
        graph.spin(0.003)
    series = graph.collector.series['kalman/estimate']
    graph.spin_until(lambda: len(series.stamps) >= 80, '80 estimates')
    graph.wait_diagnostics('/kalman', 'samples', '80')
    assert series.stamps == stamps + again
    params = load_params(TANK, 'kalman')
    second = _offline(params, again, u2, again, y2)  # from the initial state again
    assert _max_error(series.values()[40:], second) <= 1e-9
    assert graph.value('/kalman', 'restarts') == '1' and graph.value('/kalman', 'stray') == '0'
    assert 'a new time line: 5 consecutive measurements' in graph.log('kalman')


def test_with_the_input_topic_dead_each_prediction_waits_input_wait_and_is_counted(
        graph: Graph) -> None:
    pubs = _tank_graph(graph, '-p', 'input_wait:=0.3',
                       outputs=('kalman/estimate', 'kalman/prediction'))
    stamps, u, y = _pairs(20, seed=24)
    arrivals: dict[int, float] = {}
    received: dict[str, dict[int, float]] = {'estimate': {}, 'prediction': {}}
    series = graph.collector.series['kalman/estimate']

    def note_arrivals() -> None:
        for key, seen in received.items():
            got = graph.collector.series[f'kalman/{key}'].stamps
            seen.update({s: time.monotonic() for s in got if s not in seen})

    for k, stamp in enumerate(stamps):
        if k < 10:
            _publish(graph, pubs, 'u', stamp, u[k, 0])
        _publish(graph, pubs, 'y', stamp, y[k, 0])
        arrivals[stamp] = time.monotonic()
        deadline = time.monotonic() + 0.1  # 10 Hz, as the sensor would
        while time.monotonic() < deadline:
            graph.spin(0.01)
            note_arrivals()
    graph.spin_until(lambda: len(graph.collector.series['kalman/prediction'].stamps) >= 20,
                     '20 predictions')
    note_arrivals()
    assert series.stamps == stamps
    estimate_waited = [received['estimate'][s] - arrivals[s] for s in stamps[10:]]
    prediction_waited = [received['prediction'][s + s_to_ns(TS)] - arrivals[s]
                         for s in stamps[10:]]
    # x(k+1|k) needs u_k: not before input_wait ran out. x(k|k) needs u_{k-1} only: the
    # first without its input goes out at once, each later one when the one before it
    # was released (without feedthrough the estimate is not held for its own input).
    assert min(prediction_waited) >= 0.3, prediction_waited
    assert estimate_waited[0] < 0.2, estimate_waited
    assert all(e <= p for e, p in zip(estimate_waited, prediction_waited))
    offline = _offline(load_params(TANK, 'kalman'), stamps[:10], u[:10], stamps, y)
    assert _max_error(series.values(), offline) <= 1e-9  # the last input held
    graph.wait_diagnostics('/kalman', 'input_timeouts', '10')
    status = graph.status('/kalman')
    assert status is not None and status.level == DiagnosticStatus.WARN and \
        '10 measurements used without their input after input_wait' in status.message
    assert 'for an input published only on change set input_mode: on_change' in \
        graph.log('kalman')
    _publish(graph, pubs, 'u', stamps[15], 3.0)  # the input comes back, late
    graph.wait_diagnostics('/kalman', 'late_input', '1')
    assert graph.value('/kalman', 'restarts') == '0'


def test_plant_says_how_many_samples_a_stopped_subscriber_did_not_acknowledge(
        graph: Graph) -> None:
    graph.collector.subscribe(['kalman/estimate', 'plant/input'])
    graph.start('kalman', 'kalman', '--params-file', str(TANK), *LOSSLESS)
    graph.collector.wait_matched(['kalman/estimate'], WAIT_S)
    graph.start('plant', 'plant', '--params-file', str(TANK), '-p', 'samples:=3000',
                '-p', 'real_time_factor:=100.0', '-p', 'wait_for_subscribers:=1',
                '-p', 'ack_timeout:=1.0')
    inputs = graph.collector.series['plant/input']
    graph.spin_until(lambda: len(inputs.stamps) > 200, 'the plant to run')
    kalman = graph.procs['kalman']
    kalman.send_signal(signal.SIGSTOP)  # a subscriber that hangs: it acknowledges nothing
    try:
        graph.spin_until(lambda: graph.procs['plant'].poll() is not None, 'the plant to stop',
                         timeout=60.0)
    finally:
        kalman.send_signal(signal.SIGCONT)
    assert graph.procs['plant'].returncode == 0
    line = [t for t in graph.log('plant').splitlines() if 'published 3000 samples' in t]
    assert len(line) == 1 and '[WARN]' in line[0], line
    count = int(line[0].split('up to ')[1].split(' ')[0])
    # An upper bound: readers acknowledge when the writer's heartbeat asks (every 3 s).
    assert 0 < count <= 3000, line[0]
    assert 'not all acknowledged within ack_timeout 1 s' in line[0]


def test_replay_into_default_qos_accounts_for_every_sample_it_loses(graph: Graph,
                                                                   figures: list[str]) -> None:
    # Issue 25, item 8: at rate 10000 with the default best-effort keep-last subscriptions
    # the node used 1395 of 4000 samples and counted 209 missing (8 restarts): the samples
    # of a gap that became a new time line went uncounted. Now every stamp between the
    # first and the last one used is used or counted, and the status names the loss.
    bag = REPO / 'bags' / 'fopdt_prbs'
    graph.collector.subscribe(['kalman/estimate'])
    graph.start('kalman', 'kalman', '--params-file', str(FOPDT))
    graph.collector.wait_matched(['kalman/estimate'], WAIT_S)
    graph.spin_until(lambda: graph.status('/kalman'), 'diagnostics of /kalman')
    graph.start('replay', 'replay', '-p', f'bag:={bag}', '-p', 'rate:=10000.0',
                '-p', 'wait_for_subscribers:=1',
                '-p', 'topics:=[/plant/input, /plant/measurement]')
    graph.spin_until(lambda: graph.procs['replay'].poll() is not None, 'the replay to end')
    graph.spin(3.0)  # the inputs' waits expire, the last diagnostics go out
    series = graph.collector.series['kalman/estimate']
    y_stamps, _ = _bag_topic(bag, '/plant/measurement')
    first, last = y_stamps.index(series.stamps[0]), y_stamps.index(series.stamps[-1])
    counts = {key: int(graph.value('/kalman', key) or 0)
              for key in ('measurements', 'missing_measurement', 'late', 'duplicates', 'stray',
                          'waiting', 'rejected_measurement')}
    assert sum(counts.values()) == last - first + 1, (counts, first, last)
    figures.append(f'rate 10000, default QoS: stamps {first}..{last} of the bag: '
                   + ', '.join(f'{key} {value}' for key, value in counts.items()))
    if counts['missing_measurement']:
        assert 'measurements missing' in graph.status('/kalman').message
