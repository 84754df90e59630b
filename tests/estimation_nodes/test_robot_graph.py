"""
On a robot's graph, through real node processes over Fast DDS on loopback.

A sensor driver's best-effort publisher, stamps in ROS time with jitter, gaps and an input
published only on change; a renamed node; the shared params file, a wrong-section file,
`ros2 param dump` output loaded back, fixed parameter types; the ~/reset and ~/enable
services and the lifecycle transitions, called through the services `ros2 service call`
and `ros2 lifecycle set` use. Estimates are compared with sysid.run_stamped (the
offline equivalent) to 1e-9: same code on the same float64 numbers, so any difference is a
pairing or timing bug, not round-off.
"""
from __future__ import annotations

from pathlib import Path
import time
from typing import Any, Callable, Sequence

from diagnostic_msgs.msg import DiagnosticStatus
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
import numpy as np
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
import yaml

from estimation_nodes.conversions import joint_state
from estimation_nodes.pipeline import Series
from estimation_nodes.qos import DATA_QOS
from sysid import (
    continuous_model_from_params,
    kalman_from_params,
    load_params,
    model_from_params,
    observer_from_params,
    run_stamped,
    timing_from_params,
)
from sysid.io.config import guard_settings_from_params
from sysid.timebase import to_ns as s_to_ns

from node_support import config_file, Graph, run_node, WAIT_S

TANK = config_file('tank.yaml')
TS = 0.1
START = 1_765_432_100_000_000_000  # a ROS time [ns]
ON_CHANGE = ('-p', 'input_mode:=on_change')  # the tests' input is published only on change


def _sensor_data(n: int, seed: int) -> tuple[list[int], np.ndarray, list[int], np.ndarray]:
    """Measurements at k*Ts +- 25 % Ts with one 3-sample gap; an input only on change."""
    rng = np.random.default_rng(seed)
    y_stamps = [START + s_to_ns((k + rng.uniform(-0.25, 0.25)) * TS) for k in range(n)]
    del y_stamps[30:33]
    y = rng.normal(1.0, 0.1, (len(y_stamps), 1))
    u_times = (0.0, 1.234, 2.5, 3.71, 5.0)  # some between measurements, one at k = 25
    u_stamps = [START + s_to_ns(t) for t in u_times]
    u = np.array([[5.0], [-5.0], [2.0], [0.0], [8.0]])
    return y_stamps, y, u_stamps, u


def _publish_events(graph: Graph, pubs: Sequence[Any], y_stamps: list[int], y: np.ndarray,
                    u_stamps: list[int], u: np.ndarray) -> None:
    """Publish inputs and measurements in stamp order, a few milliseconds apart."""
    u_pub, y_pub = pubs
    events = sorted([(t, 0, k) for k, t in enumerate(u_stamps)] +
                    [(t, 1, k) for k, t in enumerate(y_stamps)])
    for stamp, kind, k in events:
        if kind == 0:
            u_pub.publish(joint_state(['pump'], u[k], stamp))
        else:
            y_pub.publish(joint_state(['level'], y[k], stamp, 'tank_sensor'))
        graph.spin(0.004)


def _offline(make: Callable[[], Any], params: dict[str, Any], y_stamps: list[int],
             y: np.ndarray, u_stamps: list[int], u: np.ndarray) -> Any:
    model = model_from_params(params)
    return run_stamped(make, timing_from_params(params, model),
                       continuous_model_from_params(params), u_stamps, u, y_stamps, y,
                       guard_settings_from_params(params))


def _assert_equal(series: Series, offline: Any, field: str) -> None:
    live = series.values()
    expected = offline.fields[field].reshape(len(offline.stamp_ns), -1)
    assert live.shape == expected.shape, (live.shape, expected.shape)
    err = float(np.max(np.abs(live - expected)))
    assert err <= 1e-9, f'{field}: max |live - offline| = {err:.3g}'


def test_best_effort_sensor_with_jitter_gap_and_event_driven_input_equals_offline(
        graph: Graph) -> None:
    """tank.yaml and input_mode on_change: a SensorDataQoS publisher feeds both nodes."""
    outputs = ['kalman/estimate', 'kalman/covariance', 'kalman/prediction', 'observer/estimate']
    graph.collector.subscribe(outputs)
    graph.start('kalman', 'kalman', '--params-file', str(TANK), *ON_CHANGE)
    graph.start('observer', 'observer', '--params-file', str(TANK), *ON_CHANGE)
    u_pub = graph.node.create_publisher(JointState, 'plant/input', qos_profile_sensor_data)
    y_pub = graph.node.create_publisher(JointState, 'plant/measurement',
                                        qos_profile_sensor_data)
    graph.collector.wait_matched(outputs, WAIT_S)
    graph.spin_until(lambda: u_pub.get_subscription_count() == 2 and
                     y_pub.get_subscription_count() == 2, 'both estimators to subscribe')
    for node in ('/kalman', '/observer'):  # a report reaching us: its outputs matched us too
        graph.spin_until(lambda n=node: graph.status(n), f'diagnostics of {node}')
    y_stamps, y, u_stamps, u = _sensor_data(60, seed=11)
    _publish_events(graph, (u_pub, y_pub), y_stamps, y, u_stamps, u)
    # The last measurement waits for a later input or measurement (input only on change),
    # then input_wait (0.5 s); offline, the end of the data releases it.
    count = len(y_stamps)
    series = graph.collector.series
    graph.spin_until(lambda: all(len(series[t].stamps) >= count for t in outputs),
                     f'{count} estimates on each output')
    graph.spin(0.3)
    kalman_params = {**load_params(TANK, 'kalman'), 'input_mode': 'on_change'}
    offline = _offline(lambda: kalman_from_params(kalman_params), kalman_params, y_stamps, y,
                       u_stamps, u)
    assert series['kalman/estimate'].stamps == y_stamps  # x(k|k) at its measurement
    assert series['kalman/prediction'].stamps == [t + s_to_ns(TS) for t in y_stamps]
    _assert_equal(series['kalman/estimate'], offline, 'x_post')
    _assert_equal(series['kalman/prediction'], offline, 'x_pred')
    _assert_equal(series['kalman/covariance'], offline, 'P_post')
    observer_params = {**load_params(TANK, 'observer'), 'input_mode': 'on_change'}
    offline = _offline(lambda: observer_from_params(observer_params), observer_params,
                       y_stamps, y, u_stamps, u)
    assert series['observer/estimate'].stamps == y_stamps
    _assert_equal(series['observer/estimate'], offline, 'x_post')
    assert 'ignoring 2 parameter(s) of the shared section(s) /** that this node does not ' \
           'use: noise.Q, noise.R' in graph.log('observer')
    graph.wait_diagnostics('/kalman', 'samples', str(count))
    assert graph.value('/kalman', 'timing') == 'measurement stamps'
    assert graph.status('/kalman').level == DiagnosticStatus.OK


def test_delay_model_on_the_ts_grid_with_jitter_and_a_gap_equals_offline(graph: Graph) -> None:
    """FOPDT (30 delay states): the Ts grid anchored at the first measurement."""
    fopdt = config_file('kalman_fopdt.yaml')
    outputs = ['kalman/estimate', 'kalman/prediction']
    graph.collector.subscribe(outputs)
    graph.start('kalman', 'kalman', '--params-file', str(fopdt), *ON_CHANGE)
    u_pub = graph.node.create_publisher(JointState, 'plant/input', qos_profile_sensor_data)
    y_pub = graph.node.create_publisher(JointState, 'plant/measurement',
                                        qos_profile_sensor_data)
    graph.collector.wait_matched(outputs, WAIT_S)
    graph.spin_until(lambda: u_pub.get_subscription_count() and y_pub.get_subscription_count(),
                     'kalman to subscribe')
    graph.spin_until(lambda: graph.status('/kalman'), 'diagnostics of /kalman')
    y_stamps, y, u_stamps, u = _sensor_data(60, seed=12)
    events = sorted([(t, 0, k) for k, t in enumerate(u_stamps)] +
                    [(t, 1, k) for k, t in enumerate(y_stamps)])
    for stamp, kind, k in events:
        if kind == 0:
            u_pub.publish(joint_state(['u'], u[k], stamp))
        else:
            y_pub.publish(joint_state(['y'], y[k], stamp))
        graph.spin(0.004)
    params = {**load_params(fopdt, 'kalman'), 'input_mode': 'on_change'}
    offline = _offline(lambda: kalman_from_params(params), params, y_stamps, y, u_stamps, u)
    count = len(offline.stamp_ns)  # the 3 grid times of the gap are predicted through
    assert count == len(y_stamps) + 3
    series = graph.collector.series
    graph.spin_until(lambda: all(len(series[t].stamps) >= count for t in outputs),
                     f'{count} estimates')
    graph.spin(0.3)
    assert series['kalman/estimate'].stamps == list(offline.stamp_ns)
    assert series['kalman/prediction'].stamps == list(offline.prediction_ns)
    _assert_equal(series['kalman/estimate'], offline, 'x_post')
    _assert_equal(series['kalman/prediction'], offline, 'x_pred')
    graph.wait_diagnostics('/kalman', 'missing_measurement', '3')
    assert graph.value('/kalman', 'timing') == 'Ts grid'


def test_plant_stamps_are_ros_time_and_follow_sim_time(graph: Graph) -> None:
    clock_pub = graph.node.create_publisher(Clock, '/clock', 10)
    sim_start_ns = 1000 * 10**9
    t0 = time.monotonic_ns()

    def tick() -> None:  # a simulator's clock: 1000 s at the start, running at real time
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(sim_start_ns + time.monotonic_ns() - t0,
                                                  10**9)
        clock_pub.publish(msg)
    graph.node.create_timer(0.01, tick)
    graph.collector.subscribe(['plant/input', 'plant/measurement'])
    graph.start('plant', 'plant', '--params-file', str(TANK), '-p', 'use_sim_time:=true',
                '-p', 'samples:=20', '-p', 'real_time_factor:=5.0',
                '-p', 'wait_for_subscribers:=1', '-p', 'frame_id:=tank')
    series = graph.collector.series['plant/input']
    graph.spin_until(lambda: len(series.stamps) >= 20, '20 plant samples')
    start = series.stamps[0]
    assert sim_start_ns < start < sim_start_ns + s_to_ns(WAIT_S)  # sim time, not wall time
    assert series.stamps == [start + s_to_ns(k * TS) for k in range(20)]
    assert graph.stop('plant') == 0


def test_renamed_node_publishes_under_its_own_name(graph: Graph) -> None:
    graph.collector.subscribe(['kalman_ss/estimate'])
    graph.start('kalman_ss', 'kalman', '--params-file', str(TANK), '-r', '__node:=kalman_ss',
                '-p', 'mode:=steady_state')
    graph.collector.wait_matched(['kalman_ss/estimate'], WAIT_S)
    assert graph.node.count_publishers('/kalman/estimate') == 0
    names = dict(graph.node.get_topic_names_and_types())
    assert {'/kalman_ss/prediction', '/kalman_ss/covariance', '/kalman_ss/innovation'} <= \
        set(names)
    graph.collector.subscribe(['/robot1/kalman/estimate'])
    graph.start('robot1', 'kalman', '--params-file', str(TANK), '-r', '__ns:=/robot1')
    graph.collector.wait_matched(['/robot1/kalman/estimate'], WAIT_S)
    graph.spin_until(lambda: graph.node.count_subscribers('/robot1/plant/measurement'),
                     'the namespaced kalman to subscribe /robot1/plant/measurement')


def test_params_file_of_which_no_section_applies_gives_one_line(tmp_path: Path) -> None:
    wrong = tmp_path / 'wrong.yaml'
    wrong.write_text('kalmann:\n  ros__parameters:\n    Ts: 0.1\n')
    result = run_node('kalman', '--params-file', str(wrong))
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f'kalman: error: no section of params file {wrong} applies to node /kalman '
        '(sections: kalmann); name a section after the node (/kalman:) or use /**:']
    result = run_node('kalman', '--params-file', str(config_file('kalman.yaml')),
                      '-r', '__node:=kalman_ss')
    assert result.returncode == 2 and 'applies to node /kalman_ss (sections: kalman)' in \
        result.stderr and len(result.stderr.strip().splitlines()) == 1
    typo = tmp_path / 'typo.yaml'
    # In the file's own observer section (a second one would be a key given twice).
    typo.write_text(TANK.read_text().replace('observer:\n  ros__parameters:\n',
                                             'observer:\n  ros__parameters:\n    Trr: 1.0\n'))
    result = run_node('observer', '--params-file', str(typo))
    assert result.returncode == 2 and "unknown parameter 'Trr' for node 'observer'" in \
        result.stderr


def _dump(graph: Graph, node: str) -> dict[str, Any]:
    """What `ros2 param dump NODE` prints, through the same two parameter services."""
    names = graph.call(ListParameters, f'{node}/list_parameters',
                       ListParameters.Request()).result.names
    names = sorted(names)
    values = graph.call(GetParameters, f'{node}/get_parameters',
                        GetParameters.Request(names=names)).values
    section: dict[str, Any] = {}
    for name, value in zip(names, values):
        where = section
        parts = name.split('.')
        while len(parts) > 1:  # ros2param splits at the first dot, then recurses
            where = where.setdefault(parts.pop(0), {})
        where[parts[0]] = parameter_value_to_python(value)
    return {node: {'ros__parameters': section}}


def test_param_dump_loads_back_unchanged_and_types_are_fixed(graph: Graph) -> None:
    graph.start('kalman', 'kalman', '--params-file', str(TANK),
                '-p', 'qos_overrides./plant/measurement.subscription.depth:=50')
    first = _dump(graph, '/kalman')
    params = first['/kalman']['ros__parameters']
    assert params['model']['G'] is None  # unset: dumped as null
    assert params['start_type_description_service'] is True
    assert params['qos_overrides']['/plant/measurement']['subscription']['depth'] == 50
    client = AsyncParameterClient(graph.node, 'kalman')
    assert client.wait_for_services(timeout_sec=WAIT_S)
    future = client.set_parameters([Parameter('noise.R', value=0.02)])
    graph.spin_until(future.done, 'set noise.R')
    refused = future.result().results[0]
    assert not refused.successful
    assert refused.reason == "Wrong parameter type, expected 'Type.DOUBLE_ARRAY' got " \
                             "'Type.DOUBLE'"
    assert graph.stop('kalman') == 0
    dump = graph.tmp_path / 'dump.yaml'
    dump.write_text(yaml.dump(first, default_flow_style=False))  # as ros2param writes it
    graph.start('kalman', 'kalman', '--params-file', str(dump))
    assert _dump(graph, '/kalman') == first
    assert 'error' not in graph.log('kalman')


def test_integer_yaml_for_a_double_parameter(tmp_path: Path) -> None:
    """`Ts: 1` and `A: [0, -10, 0, 0]` in YAML mean doubles (rule: integers are widened)."""
    path = tmp_path / 'ints.yaml'
    path.write_text(TANK.read_text().replace('Ts: 0.1', 'Ts: 1').replace(
        'A: [0.0, -10.0, 0.0, 0.0]', 'A: [0, -10, 0, 0]'))
    result = run_node('plant', '--params-file', str(path), '-p', 'samples:=2',
                      '-p', 'real_time_factor:=100.0')
    assert result.returncode == 0, result.stderr
    assert 'at Ts = 1.0 s' in result.stderr + result.stdout


def _kalman_feed(graph: Graph, *ros_args: str) -> tuple[Any, Any]:
    graph.collector.subscribe(['kalman/estimate'])
    graph.start('kalman', 'kalman', '--params-file', str(TANK), *ros_args)
    u_pub = graph.node.create_publisher(JointState, 'plant/input', DATA_QOS)
    y_pub = graph.node.create_publisher(JointState, 'plant/measurement', DATA_QOS)
    graph.collector.wait_matched(['kalman/estimate'], WAIT_S)
    graph.spin_until(lambda: u_pub.get_subscription_count() and y_pub.get_subscription_count(),
                     'kalman to subscribe')
    graph.spin_until(lambda: graph.status('/kalman'), 'diagnostics of /kalman')
    return u_pub, y_pub


def _feed(graph: Graph, pubs: tuple[Any, Any], ks: range, u: np.ndarray,
          y: np.ndarray) -> None:
    for k in ks:
        stamp = START + s_to_ns(k * TS)
        pubs[0].publish(joint_state(['pump'], u[k], stamp))
        pubs[1].publish(joint_state(['level'], y[k], stamp))
        graph.spin(0.003)


def test_reset_set_state_and_enable_through_their_services(graph: Graph) -> None:
    # Random data the model does not describe: the innovation gate would rightly refuse some
    # of it, and this test compares with the plain filter, so it runs without the gate.
    pubs = _kalman_feed(graph, '-p', 'gating.false_alarm:=0.0')
    estimates = graph.collector.series['kalman/estimate']
    rng = np.random.default_rng(8)
    u, y = rng.normal(0.0, 5.0, (40, 1)), rng.normal(1.0, 0.3, (40, 1))
    params = load_params(TANK, 'kalman')
    kf = kalman_from_params(params)
    expected = [kf.step(u[k], y[k]).x_post for k in range(30)]
    _feed(graph, pubs, range(10), u, y)
    graph.spin_until(lambda: len(estimates.stamps) == 10, '10 estimates')
    paused = graph.call(SetBool, '/kalman/enable', SetBool.Request(data=False))
    assert paused.success and paused.message.startswith('paused')
    _feed(graph, pubs, range(10, 20), u, y)  # paired and estimated, not published
    graph.wait_diagnostics('/kalman', 'samples', '20')
    assert len(estimates.stamps) == 10 and graph.value('/kalman', 'enabled') == 'False'
    assert 'paused (~/enable false)' in graph.status('/kalman').message
    assert graph.call(SetBool, '/kalman/enable', SetBool.Request(data=True)).success
    _feed(graph, pubs, range(20, 30), u, y)
    graph.spin_until(lambda: len(estimates.stamps) == 20, '20 estimates')
    np.testing.assert_allclose(estimates.values(), np.array(expected[:10] + expected[20:]),
                               rtol=0, atol=1e-9)
    # Set the state: x0 and P0 (standard parameter services), then ~/reset applies them.
    client = AsyncParameterClient(graph.node, 'kalman')
    future = client.set_parameters([Parameter('x0', value=[2.0, 0.01]),
                                    Parameter('P0', value=[0.5, 0.0, 0.0, 1.0e-5])])
    graph.spin_until(future.done, 'set x0, P0')
    assert all(r.successful for r in future.result().results)
    reset = graph.call(Trigger, '/kalman/reset', Trigger.Request())
    assert reset.success, reset.message
    _feed(graph, pubs, range(30, 40), u, y)
    graph.spin_until(lambda: len(estimates.stamps) == 30, '30 estimates')
    fresh = kalman_from_params({**params, 'x0': [2.0, 0.01], 'P0': [0.5, 0.0, 0.0, 1.0e-5]})
    after = np.array([fresh.step(u[k], y[k]).x_post for k in range(30, 40)])
    np.testing.assert_allclose(estimates.values()[20:], after, rtol=0, atol=1e-9)


def _lifecycle(graph: Graph, transition: int) -> bool:
    """`ros2 lifecycle set /kalman LABEL`: a ChangeState request with the transition id."""
    response = graph.call(ChangeState, '/kalman/change_state',
                          ChangeState.Request(transition=Transition(id=transition)))
    return bool(response.success)


def _state(graph: Graph) -> str:
    return str(graph.call(GetState, '/kalman/get_state', GetState.Request()).current_state.label)


def test_lifecycle_transitions_through_the_lifecycle_services(graph: Graph) -> None:
    pubs = _kalman_feed(graph, '-p', 'lifecycle:=true')
    estimates = graph.collector.series['kalman/estimate']
    rng = np.random.default_rng(9)
    u, y = rng.normal(0.0, 5.0, (40, 1)), rng.normal(1.0, 0.3, (40, 1))
    assert _state(graph) == 'unconfigured'
    _feed(graph, pubs, range(0, 5), u, y)
    graph.spin(0.3)
    assert estimates.stamps == []  # not configured: nothing used, nothing published
    # configure validates: a bad runtime value makes it fail, and the node stays unconfigured
    client = AsyncParameterClient(graph.node, 'kalman')
    future = client.set_parameters([Parameter('noise.R', value=[-1.0])])
    graph.spin_until(future.done, 'set noise.R')
    assert not _lifecycle(graph, Transition.TRANSITION_CONFIGURE)
    assert _state(graph) == 'unconfigured'
    assert 'configure failed: noise.R must be positive definite' in graph.log('kalman')
    future = client.set_parameters([Parameter('noise.R', value=[0.01])])
    graph.spin_until(future.done, 'set noise.R')
    assert _lifecycle(graph, Transition.TRANSITION_CONFIGURE) and _state(graph) == 'inactive'
    _feed(graph, pubs, range(5, 10), u, y)
    graph.spin(0.3)
    assert estimates.stamps == []  # inactive
    assert _lifecycle(graph, Transition.TRANSITION_ACTIVATE) and _state(graph) == 'active'
    _feed(graph, pubs, range(10, 20), u, y)
    graph.spin_until(lambda: len(estimates.stamps) == 10, '10 estimates')
    kf = kalman_from_params(load_params(TANK, 'kalman'))
    np.testing.assert_allclose(estimates.values(),
                               [kf.step(u[k], y[k]).x_post for k in range(10, 20)],
                               rtol=0, atol=1e-9)
    assert _lifecycle(graph, Transition.TRANSITION_DEACTIVATE) and _state(graph) == 'inactive'
    _feed(graph, pubs, range(20, 25), u, y)
    graph.spin(0.3)
    assert len(estimates.stamps) == 10
    assert _lifecycle(graph, Transition.TRANSITION_CLEANUP) and _state(graph) == 'unconfigured'
    assert _lifecycle(graph, Transition.TRANSITION_CONFIGURE)
    assert _lifecycle(graph, Transition.TRANSITION_ACTIVATE)
    _feed(graph, pubs, range(25, 30), u, y)  # cleanup reset it: a fresh filter from x0, P0
    graph.spin_until(lambda: len(estimates.stamps) == 15, '15 estimates')
    kf = kalman_from_params(load_params(TANK, 'kalman'))
    np.testing.assert_allclose(estimates.values()[10:],
                               [kf.step(u[k], y[k]).x_post for k in range(25, 30)],
                               rtol=0, atol=1e-9)
    assert _lifecycle(graph, Transition.TRANSITION_ACTIVE_SHUTDOWN)
    proc = graph.procs['kalman']
    assert proc.wait(15) == 0


def test_incompatible_qos_is_logged_once_and_puts_diagnostics_at_warn(graph: Graph) -> None:
    graph.start('kalman', 'kalman', '--params-file', str(TANK))
    latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    for _ in range(2):  # two such readers: still one line
        graph.node.create_subscription(JointState, 'kalman/estimate', lambda msg: None,
                                       latched)
    graph.spin_until(lambda: graph.value('/kalman', 'incompatible_qos') not in (None, 'none'),
                     'the incompatibility in diagnostics')
    graph.spin(1.2)
    status = graph.status('/kalman')
    assert status.level == DiagnosticStatus.WARN
    assert 'incompatible QoS: /kalman/estimate (DURABILITY)' in status.message
    assert graph.stop('kalman') == 0
    lines = [line for line in graph.log('kalman').splitlines() if 'incompatible QoS' in line]
    assert len(lines) == 1 and '/kalman/estimate' in lines[0] and 'DURABILITY' in lines[0]


def test_qos_override_of_a_topic_the_node_does_not_have_is_refused() -> None:
    result = run_node('kalman', '--params-file', str(TANK),
                      '-p', 'qos_overrides./plant/measurment.subscription.reliability:=reliable')
    assert result.returncode == 2
    assert "unknown parameter 'qos_overrides./plant/measurment.subscription.reliability'" in \
        result.stderr
