"""The cached executor runs what rclpy's SingleThreadedExecutor runs, over real Fast DDS."""
from __future__ import annotations

import threading
import time
from typing import Any, Callable, Iterator

import pytest
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.context import Context
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from estimation_nodes import executor as executors
from estimation_nodes.executor import CachedExecutor, EXECUTOR_ENV, make_executor

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture
def context(ros_domain: int) -> Iterator[Context]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.fixture(params=['cached', 'stock'])
def spun(context: Context, request: pytest.FixtureRequest) -> Iterator[tuple[Node, Executor]]:
    """A node on the test's context and an executor that spins it: ours, then rclpy's."""
    node = Node('executor_test', context=context)
    executor: Executor = CachedExecutor(context=context) if request.param == 'cached' else \
        SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown()
        node.destroy_node()


def subscribed(executor: Executor, node: Node, topic: str, qos: QoSProfile = RELIABLE,
               **kwargs: Any) -> tuple[list[Any], Any, Any]:
    """A subscription that keeps what it gets, a publisher to it, both matched."""
    got: list[Any] = []
    sub = node.create_subscription(Float64, topic, lambda m: got.append(m.data), qos, **kwargs)
    pub = node.create_publisher(Float64, topic, qos)
    assert spin_until(executor, lambda: pub.get_subscription_count() == 1)
    return got, sub, pub


def spin_until(executor: Executor, done: Callable[[], bool], timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return done()


def value(x: float) -> Float64:
    return Float64(data=x)


def test_this_rclpy_gets_the_cached_executor(context: Context) -> None:
    executor = make_executor(context)
    assert isinstance(executor, CachedExecutor)
    executor.shutdown()


def test_the_stock_executor_when_asked_for_or_on_an_untested_rclpy(
        context: Context, monkeypatch: pytest.MonkeyPatch,
        capfd: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv(EXECUTOR_ENV, 'stock')
    executor = make_executor(context)
    assert type(executor) is SingleThreadedExecutor
    executor.shutdown()
    assert 'SingleThreadedExecutor' not in capfd.readouterr().err  # asked for: no warning
    monkeypatch.delenv(EXECUTOR_ENV)
    monkeypatch.setattr(executors, '_rclpy_version', lambda: '8.0.0')
    executor = make_executor(context)
    assert type(executor) is SingleThreadedExecutor
    executor.shutdown()
    lines = [line for line in capfd.readouterr().err.splitlines() if 'Executor' in line]
    assert len(lines) == 1 and "using rclpy's SingleThreadedExecutor: the cached executor " \
        'was tested with rclpy 7.1.x only, this is rclpy 8.0.0' in lines[0], lines
    monkeypatch.setenv(EXECUTOR_ENV, 'fast')
    assert executors.stock_executor_reason() == \
        "ESTIMATION_NODES_EXECUTOR='fast' is neither cached nor stock"


def test_messages_in_order_timers_and_entities_made_while_spinning(
        spun: tuple[Node, Executor]) -> None:
    node, executor = spun
    got, _, pub = subscribed(executor, node, 'a')
    for i in range(50):
        pub.publish(value(float(i)))
    assert spin_until(executor, lambda: len(got) == 50)
    assert got == [float(i) for i in range(50)]
    ticks: list[int] = []
    node.create_timer(0.01, lambda: ticks.append(1))  # made after the wait set was cached
    late, _, pub_b = subscribed(executor, node, 'b')
    pub_b.publish(value(7.0))
    assert spin_until(executor, lambda: late == [7.0] and len(ticks) >= 5)


def test_a_destroyed_subscription_is_not_called_again(spun: tuple[Node, Executor]) -> None:
    node, executor = spun
    got, sub, pub = subscribed(executor, node, 'c')
    pub.publish(value(1.0))
    assert spin_until(executor, lambda: got == [1.0])
    node.destroy_subscription(sub)
    pub.publish(value(2.0))
    spin_until(executor, lambda: False, timeout=0.5)
    assert got == [1.0]


def test_services_clients_and_futures(context: Context) -> None:
    server, client_node = Node('srv', context=context), Node('cli', context=context)
    calls: list[int] = []

    def answer(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        calls.append(1)
        response.success, response.message = True, f'call {len(calls)}'
        return response

    server.create_service(Trigger, 'trigger', answer)
    client = client_node.create_client(Trigger, 'trigger')
    executor = CachedExecutor(context=context)
    executor.add_node(server)
    executor.add_node(client_node)
    assert spin_until(executor, client.service_is_ready)
    for i in range(1, 4):
        future = client.call_async(Trigger.Request())
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done() and future.result().message == f'call {i}'
    executor.shutdown()
    server.destroy_node()
    client_node.destroy_node()


def test_coroutine_callbacks_wait_for_their_futures(spun: tuple[Node, Executor]) -> None:
    node, executor = spun
    gate: Future = Future()
    done: list[float] = []

    async def slow(msg: Any) -> None:
        await gate
        done.append(msg.data)

    node.create_subscription(Float64, 'd', slow, RELIABLE)
    pub = node.create_publisher(Float64, 'd', RELIABLE)
    assert spin_until(executor, lambda: pub.get_subscription_count() == 1)
    pub.publish(value(3.0))
    spin_until(executor, lambda: False, timeout=0.3)
    assert done == []
    # In a group of its own: the subscription's group is busy while its coroutine waits.
    node.create_timer(0.05, lambda: gate.set_result(True) if not gate.done() else None,
                      callback_group=MutuallyExclusiveCallbackGroup())
    assert spin_until(executor, lambda: done == [3.0])


def test_qos_events_are_reported(spun: tuple[Node, Executor]) -> None:
    node, executor = spun
    events: list[Any] = []
    node.create_subscription(
        Float64, 'e', lambda m: None,
        QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL),
        event_callbacks=SubscriptionEventCallbacks(incompatible_qos=events.append))
    node.create_publisher(Float64, 'e', QoSProfile(depth=10))  # volatile: incompatible
    assert spin_until(executor, lambda: bool(events))


def test_spin_in_a_thread_stops_on_shutdown(spun: tuple[Node, Executor]) -> None:
    _, executor = spun
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    time.sleep(0.2)
    executor.shutdown()
    thread.join(5.0)
    assert not thread.is_alive()


def test_services_are_answered_while_messages_keep_the_executor_busy(context: Context) -> None:
    """A busy executor waits on its services once per POLL_S: calls are answered meanwhile."""
    server = Node('busy_srv', context=context)
    server.create_service(Trigger, 'busy', lambda _req, res: setattr(res, 'success', True) or res)
    got: list[float] = []
    server.create_subscription(Float64, 'flood', lambda m: got.append(m.data), RELIABLE)
    executor = CachedExecutor(context=context)
    executor.add_node(server)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    # The flood and the client on a context of their own, as another process would be.
    other = Context()
    rclpy.init(context=other, domain_id=context.get_domain_id())
    try:
        client_node = Node('busy_cli', context=other)
        pub = client_node.create_publisher(Float64, 'flood', RELIABLE)
        client = client_node.create_client(Trigger, 'busy')
        client_executor = CachedExecutor(context=other)
        client_executor.add_node(client_node)
        assert spin_until(client_executor, lambda: client.service_is_ready() and
                          pub.get_subscription_count() == 1)

        def flood() -> None:  # about 1 kHz for 3 s
            for i in range(3000):
                pub.publish(value(float(i)))
                time.sleep(0.001)

        flooding = threading.Thread(target=flood, daemon=True)
        flooding.start()
        answered_while_flooding = 0
        for _ in range(10):
            future = client.call_async(Trigger.Request())
            client_executor.spin_until_future_complete(future, timeout_sec=5.0)
            answered_while_flooding += bool(future.done() and future.result().success and
                                            flooding.is_alive())
        flooding.join(10.0)
        assert answered_while_flooding == 10
        assert spin_until(client_executor, lambda: len(got) == 3000)
        client_executor.shutdown()
        client_node.destroy_node()
    finally:
        rclpy.try_shutdown(context=other)
        executor.shutdown()
        thread.join(5.0)
        server.destroy_node()
