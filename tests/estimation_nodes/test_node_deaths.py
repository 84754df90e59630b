"""
Requests and log calls that used to end a node (issue 25, items 1 and 2).

1. An invalid lifecycle transition (an unregistered id, a label that is none, ``configure``
   on an active node, ``activate`` on an unconfigured one) raised ``RCLError: Transition is
   not registered`` out of the executor: exit 1. Now: a failed response, one log line, the
   node goes on (checked through the same ``~/change_state`` service `ros2 lifecycle set`
   and `ros2 service call` use).
2. ``Throttle`` logged WARN and ERROR through one call site; rclpy refuses a severity change
   at one site (``ValueError``), so the first callback error after a dropped message ended
   the node. Checked with rclpy's real logger.
"""
from __future__ import annotations

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
import rclpy.logging
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from estimation_nodes.conversions import joint_state
from estimation_nodes.qos import DATA_QOS
from estimation_nodes.throttle import Throttle

from node_support import config_file, Graph, WAIT_S

START = 1_765_432_100_000_000_000  # a ROS time [ns]

NODES = {'kalman': 'tank.yaml', 'observer': 'tank.yaml', 'rls': 'rls.yaml'}


def _change(graph: Graph, node: str, transition: Transition) -> bool:
    response = graph.call(ChangeState, f'/{node}/change_state',
                          ChangeState.Request(transition=transition))
    return bool(response.success)


def _state(graph: Graph, node: str) -> str:
    return str(graph.call(GetState, f'/{node}/get_state', GetState.Request()).current_state.label)


@pytest.mark.parametrize('node', sorted(NODES))
def test_invalid_transitions_of_a_running_node_fail_and_the_node_lives(graph: Graph,
                                                                        node: str) -> None:
    graph.start(node, node, '--params-file', str(config_file(NODES[node])))
    assert _state(graph, node) == 'active'  # lifecycle: false configures and activates itself
    for bad in (Transition(id=99), Transition(label='jump'),
                Transition(id=Transition.TRANSITION_CONFIGURE),
                Transition(id=Transition.TRANSITION_ACTIVATE)):
        assert not _change(graph, node, bad), bad
        assert graph.procs[node].poll() is None, graph.log(node)
    assert _state(graph, node) == 'active'
    assert _change(graph, node, Transition(id=Transition.TRANSITION_DEACTIVATE))
    assert _state(graph, node) == 'inactive'
    assert graph.stop(node) == 0
    log = graph.log(node)
    assert "lifecycle transition id 99 refused: not available from state active; " \
           "available: deactivate (4), shutdown (7)" in log, log
    assert "lifecycle transition 'jump' refused" in log
    assert 'Traceback' not in log and 'RCLError' not in log


def test_activate_before_configure_fails_and_the_managed_node_lives(graph: Graph) -> None:
    graph.start('kalman', 'kalman', '--params-file', str(config_file('tank.yaml')),
                '-p', 'lifecycle:=true')
    assert _state(graph, 'kalman') == 'unconfigured'
    assert not _change(graph, 'kalman', Transition(id=Transition.TRANSITION_ACTIVATE))
    assert not _change(graph, 'kalman', Transition(id=Transition.TRANSITION_DEACTIVATE))
    assert _state(graph, 'kalman') == 'unconfigured'
    assert _change(graph, 'kalman', Transition(label='configure'))
    assert _change(graph, 'kalman', Transition(id=Transition.TRANSITION_ACTIVATE))
    assert _state(graph, 'kalman') == 'active'
    assert graph.stop('kalman') == 0
    assert 'refused: not available from state unconfigured' in graph.log('kalman')


def test_one_kind_at_warn_then_another_at_error_through_rclpys_logger() -> None:
    throttle = Throttle(5.0, rclpy.logging.get_logger('throttle_test'))
    for _ in range(3):  # the node's order: a dropped NaN, then a failed publish, repeated
        throttle.warning('dropped plant/measurement', 'dropped a message: NaN')
        throttle.error('error plant/measurement', 'a message could not be processed')


def test_a_logger_that_fails_does_not_raise(capfd: pytest.CaptureFixture[str]) -> None:
    class Broken:
        def warning(self, text: str) -> None:
            raise ValueError('Logger severity cannot be changed between calls.')

        error = warning

    throttle = Throttle(5.0, Broken())
    assert throttle.warning('a', 'first') and throttle.error('b', 'second')
    assert capfd.readouterr().err.splitlines() == ['[WARN] first', '[ERROR] second']


def test_runtime_values_start_up_refuses_are_refused_and_reset_keeps_working(
        graph: Graph) -> None:
    # Issue 25, item 7: x0, P0 and noise.Q of 1e300 were accepted by set_parameters; after
    # ~/reset every step failed (80 numerical failures, 40 estimates lost).
    graph.start('kalman', 'kalman', '--params-file', str(config_file('tank.yaml')))
    for name, value in (('x0', [1e300, 0.0]), ('P0', [1e300, 0.0, 0.0, 1e-4]),
                        ('noise.Q', [1e300, 0.0, 0.0, 1e-7]), ('noise.R', [1e300])):
        # Through Graph.call: a request sent again if its answer is lost (a refused
        # change changes nothing, so sending it twice is harmless).
        result = graph.call(SetParameters, '/kalman/set_parameters', SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()])).results[0]
        assert not result.successful, name
        assert 'beyond 1e+100' in result.reason, result.reason
    assert graph.call(Trigger, '/kalman/reset', Trigger.Request()).success
    pubs = (graph.node.create_publisher(JointState, 'plant/input', DATA_QOS),
            graph.node.create_publisher(JointState, 'plant/measurement', DATA_QOS))
    graph.collector.subscribe(['kalman/estimate'])
    graph.collector.wait_matched(['kalman/estimate'], WAIT_S)
    graph.spin_until(lambda: all(p.get_subscription_count() for p in pubs), 'subscriptions')
    # Samples until 20 estimates are back: the node's best-effort reader may match our
    # publishers a little after they matched it, and what goes out before is lost.
    estimates = graph.collector.series['kalman/estimate']
    for k in range(400):
        if len(estimates.stamps) >= 20:
            break
        stamp = START + k * 100_000_000
        pubs[0].publish(joint_state(['pump'], np.array([1.0]), stamp))
        pubs[1].publish(joint_state(['level'], np.array([0.5]), stamp))
        graph.spin(0.02)
    graph.spin_until(lambda: len(estimates.stamps) >= 20, '20 estimates after the reset')
    graph.spin_until(lambda: int(graph.value('/kalman', 'samples') or 0) >= 20,
                     'diagnostics of 20 samples')
    assert graph.value('/kalman', 'numerical_failures') == '0'
    assert graph.value('/kalman', 'reinitializations') == '0'
