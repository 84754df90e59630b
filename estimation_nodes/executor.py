"""
The executor of every node of the package: rclpy's single-threaded executor, cached.

On every ``spin_once``, rclpy 7.1.6's SingleThreadedExecutor filters every entity of every
node, enters each handle through an ExitStack, sizes a new rcl wait set and wraps each
callback in a Task. For an estimator node (a lifecycle node with 2 subscriptions, 2 timers,
14 services and 16 QoS event handlers) that is 250 to 300 us per message, more than the
filter step itself (bench/NOTES.md). :class:`CachedExecutor` lists the entities once, and
again only after its guard condition fired (rclpy triggers it when a node is added or
removed and when an entity is created or destroyed), reuses the wait set, and calls
subscription and timer callbacks directly. Services and QoS events are waited on once
every 20 ms while messages keep the executor busy, not on every wait. Services,
clients, guard conditions, QoS events and coroutine callbacks go through rclpy's own
handlers (``Executor._make_handler`` and its ``_take_*`` methods), as in
SingleThreadedExecutor; while one of those coroutines is pending, the wait set is built
afresh each time from the entities that may run, as rclpy does.
``rclpy.experimental.EventsExecutor`` avoids the rebuild too but keeps a core busy while
idle in rclpy 7.1.6 (bench/bench_executors.py).

Written by hand, as rclpy offers nothing between the two. It relies on about 18 rclpy 7.1
executor internals (those named above, ``_rclpy.WaitSet``, ``_tasks``, ``_guard``, ...), so
it is contained: :func:`make_executor` uses it only with rclpy 7.1.x, where it was tested,
and falls back to rclpy's SingleThreadedExecutor with one logged line otherwise (a newer
rclpy calls timer callbacks with a ``TimerInfo``, which this executor would not pass);
``ESTIMATION_NODES_EXECUTOR=stock`` chooses rclpy's own executor outright.
"""
from __future__ import annotations

from collections import deque
import importlib.metadata
import inspect
import os
import time
from typing import Any, Callable, cast, Deque, Iterable, List, Optional, Tuple, Union

from rclpy.context import Context
from rclpy.event_handler import EventHandler
from rclpy.exceptions import InvalidHandle
from rclpy.executors import (
    Executor,
    ExternalShutdownException,
    SingleThreadedExecutor,
    TimeoutObject,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.subscription import Subscription
from rclpy.task import Future
from rclpy.utilities import timeout_sec_to_nsec
from rclpy.waitable import NumberOfEntities

__all__ = ['CachedExecutor', 'EXECUTOR_ENV', 'TESTED_RCLPY', 'make_executor',
           'stock_executor_reason', 'take_message']

#: The rclpy release line the cached executor was tested with (its internals, below).
TESTED_RCLPY = '7.1.'
#: Environment variable choosing the executor: ``cached`` (default) or ``stock``.
EXECUTOR_ENV = 'ESTIMATION_NODES_EXECUTOR'

#: What one ready entity is: its kind, the entity and its node (None: the executor's own).
Ready = Tuple[str, Any, Optional[Node]]
_INTERNALS = ('_make_handler', '_take_service', '_take_client', '_take_waitable',
              '_take_guard_condition', '_take_subscription', '_take_timer', '_tasks',
              '_guard', '_sigint_gc', '_work_tracker')


class _Plan:
    """The entities one wait waits on, their handles in wait-set order, and the wait sets."""

    def __init__(self, nodes: Iterable[Node], guards: List[Any], context: Context,
                 may_run: Callable[[Any], bool]) -> None:
        self.subscriptions: List[Tuple[Any, Node]] = []
        self.timers: List[Tuple[Any, Node]] = []
        self.clients: List[Tuple[Any, Node]] = []
        self.services: List[Tuple[Any, Node]] = []
        self.guards: List[Tuple[Any, Optional[Node]]] = [(gc, None) for gc in guards]
        self.waitables: List[Tuple[Any, Node]] = []
        self.events: List[Tuple[Any, Node]] = []
        for node in nodes:
            for kind, entities in ((self.subscriptions, node.subscriptions),
                                   (self.timers, node.timers), (self.clients, node.clients),
                                   (self.services, node.services),
                                   (self.guards, node.guards)):
                kind.extend((entity, node) for entity in entities if may_run(entity))
            for waitable in node.waitables:
                if may_run(waitable):
                    group = self.events if isinstance(waitable, EventHandler) else \
                        self.waitables
                    group.append((waitable, node))
        self.by_pointer = {entity.handle.pointer: (entity, node) for group in (
            self.subscriptions, self.timers, self.clients, self.services, self.guards)
            for entity, node in group}
        # Handles to hold while waiting (a destroyed entity's handle then waits for us).
        self.handles: List[Any] = [entity.handle for group in (
            self.subscriptions, self.clients, self.timers, self.guards)
            for entity, _ in group] + [waitable for waitable, _ in self.waitables]
        self.polling_handles = self.handles + [service.handle for service, _ in self.services] \
            + [event for event, _ in self.events]
        self.adders = [(entity.handle, add) for group, add in (
            (self.subscriptions, _rclpy.WaitSet.add_subscription),
            (self.clients, _rclpy.WaitSet.add_client),
            (self.timers, _rclpy.WaitSet.add_timer),
            (self.guards, _rclpy.WaitSet.add_guard_condition)) for entity, _ in group]
        self.polling_adders = [(service.handle, _rclpy.WaitSet.add_service)
                               for service, _ in self.services] + self.adders
        self.polled = bool(self.services or self.events)
        self.wait_set = self._wait_set(context, self.waitables, 0)
        self.polling_wait_set = self._wait_set(context, self.waitables + self.events,
                                               len(self.services)) \
            if self.polled else self.wait_set

    def _wait_set(self, context: Context, waitables: List[Tuple[Any, Node]],
                  services: int) -> Any:
        count = NumberOfEntities(len(self.subscriptions), len(self.guards), len(self.timers),
                                 len(self.clients), services)
        for waitable, _ in waitables:
            count += waitable.get_num_entities()
        handle: Any = context.handle
        with handle:
            return _rclpy.WaitSet(
                count.num_subscriptions, count.num_guard_conditions, count.num_timers,
                count.num_clients, count.num_services, count.num_events, handle)


class CachedExecutor(Executor):
    """
    A single-threaded executor that keeps its wait set until an entity is added or removed.

    Use it as SingleThreadedExecutor: ``add_node``, ``spin``, ``spin_once(timeout_sec)``,
    ``spin_until_future_complete``. Callbacks run in the spinning thread, one per
    ``spin_once``, in rclpy's order (waitables, timers, subscriptions, guard conditions,
    clients, services). Services (14 on a lifecycle estimator node: parameters, lifecycle,
    reset, enable) and QoS events (incompatible QoS, liveliness and the like: rclpy's
    EventHandler waitables, two or so per publisher and subscription) are in the waits of
    once per ``POLL_S`` only: each entity in a wait set costs every wait time in the
    middleware, and a parameter request or a QoS event may well wait 20 ms. An idle
    executor's waits include them all (each wait then lasts longer than ``POLL_S``),
    so only a busy one answers a service later, by at most ``POLL_S``.
    After a subscription's callback, when nothing else is ready, every subscription is
    tried once before the next wait, the one that ran last: a message that came meanwhile
    costs a take (about 3 us) instead of a wait.

    """

    #: How often the wait includes the services and QoS events [s].
    POLL_S = 0.02

    def __init__(self, *, context: Optional[Context] = None) -> None:
        super().__init__(context=context)
        self._plan: Optional[_Plan] = None
        self._ready: Deque[Ready] = deque()
        self._next_poll_ns = 0
        self._tasks_had_turn = False
        self._drained = False
        self._sync: dict[int, bool] = {}

    def spin_once(self, timeout_sec: Optional[float] = None) -> None:
        """Run one ready callback, waiting up to ``timeout_sec`` (None: forever) for one."""
        self._spin_once(timeout_sec)

    def spin_once_until_future_complete(
            self, future: Future,
            timeout_sec: Optional[Union[float, TimeoutObject]] = None) -> None:
        """Run one ready callback; the wait also ends when ``future`` is done."""
        future.add_done_callback(lambda _: self.wake())
        self._spin_once(timeout_sec)

    def _spin_once(self, timeout_sec: Optional[Union[float, TimeoutObject]]) -> None:
        # Pending coroutines and new work take turns, as in rclpy: a coroutine that waits
        # for a future another callback completes must not keep the executor from waiting.
        if self._tasks and not self._tasks_had_turn:
            self._tasks_had_turn = True
            if self._run_pending_tasks():
                return
        self._tasks_had_turn = False
        if not self._ready:
            seconds = timeout_sec.timeout if isinstance(timeout_sec, TimeoutObject) else \
                timeout_sec
            self._ready.extend(self._wait(timeout_sec_to_nsec(seconds)))
            self._drained = False
        if self._ready and not self._is_shutdown:
            kind, entity, node = self._ready.popleft()
            self._execute(kind, entity, node)
            if kind == 'subscription' and not self._ready and not self._drained and \
                    self._plan is not None:
                # What came while that callback ran (the measurement right behind its
                # input) is taken now rather than after another wait; once per wait, so
                # that a steady stream does not keep timers and services waiting.
                # The one that just ran goes last: its next message is the least likely.
                self._drained = True
                subs = self._plan.subscriptions
                at = next((i for i, (sub, _) in enumerate(subs) if sub is entity), -1) + 1
                self._ready.extend(('subscription', sub, n) for sub, n in subs[at:] + subs[:at]
                                   if self._direct(sub))

    # -- waiting --------------------------------------------------------------------------
    def _wait(self, timeout_ns: int) -> List[Ready]:
        """Wait once; return what is ready (nothing on a timeout or a change of entities)."""
        if self._is_shutdown:
            return []
        plan = self._plan
        if plan is None or self._tasks:
            plan = self._make_plan()
        now = time.monotonic_ns()
        polling = plan.polled and now >= self._next_poll_ns
        if polling:
            self._next_poll_ns = now + int(self.POLL_S * 1e9)
        elif plan.polled:  # wake up for the next poll of the services and QoS events
            until_poll = self._next_poll_ns - now
            timeout_ns = until_poll if timeout_ns < 0 else min(timeout_ns, until_poll)
        handles = plan.polling_handles if polling else plan.handles
        entered: List[Any] = []
        try:
            try:
                for handle in handles:
                    handle.__enter__()
                    entered.append(handle)
            except InvalidHandle:  # destroyed since the plan was made: the guard has fired
                self._plan = None
                return []
            ready = self._wait_on(plan, polling, timeout_ns)
        finally:
            for handle in reversed(entered):
                handle.__exit__(None, None, None)
        if not self._context.ok():
            raise ExternalShutdownException()
        return ready

    def _make_plan(self) -> _Plan:
        # Guard conditions of the executor itself: a change of entities, and SIGINT.
        guards = [gc for gc in (self._guard, self._sigint_gc) if gc is not None]
        self._sync.clear()  # ids of destroyed entities may come again
        if self._tasks:  # a coroutine is pending: only what may run now, as rclpy does
            plan = _Plan(self.get_nodes(), guards, self._context, self.can_execute)
        else:
            plan = self._plan = _Plan(self.get_nodes(), guards, self._context,
                                      lambda entity: True)
        for gc, node in plan.guards:
            if node is not None and gc._executor_triggered:
                gc.trigger()  # triggered but not handled yet (rclpy does the same)
        return plan

    def _wait_on(self, plan: _Plan, polling: bool, timeout_ns: int) -> List[Ready]:
        wait_set = plan.polling_wait_set if polling else plan.wait_set
        waitables = plan.waitables + plan.events if polling else plan.waitables
        wait_set.clear_entities()
        for handle, add in plan.polling_adders if polling else plan.adders:
            add(wait_set, handle)
        for waitable, _ in waitables:
            waitable.add_to_wait_set(wait_set)
        wait_set.wait(timeout_ns)
        ready: List[Ready] = [('waitable', waitable, node) for waitable, node in waitables
                              if waitable.is_ready(wait_set)]
        by_pointer = plan.by_pointer
        for pointer in wait_set.get_ready_entities('timer'):
            tmr, node = by_pointer[pointer]
            if tmr.handle.is_timer_ready():
                ready.append(('timer', tmr, node))
        ready += [('subscription', *by_pointer[pointer])
                  for pointer in wait_set.get_ready_entities('subscription')]
        for pointer in wait_set.get_ready_entities('guard_condition'):
            gc, node = by_pointer[pointer]
            if node is None:  # the executor's own: entities came or went, or SIGINT
                if gc is self._guard:
                    self._plan = None
            else:
                gc._executor_triggered = True
                ready.append(('guard', gc, node))
        for kind in ('client', 'service'):
            ready += [(kind, *by_pointer[pointer])
                      for pointer in wait_set.get_ready_entities(kind)]
        return ready

    # -- running callbacks ----------------------------------------------------------------
    def _direct(self, entity: Any) -> bool:
        """Whether a subscription's or timer's callback is a plain function (called here)."""
        sync = self._sync.get(id(entity))
        if sync is None:
            sync = self._sync[id(entity)] = not inspect.iscoroutinefunction(entity.callback)
        return sync

    def _execute(self, kind: str, entity: Any, node: Optional[Node]) -> None:
        if kind in ('subscription', 'timer') and self._direct(entity):
            if not entity.callback_group.beginning_execution(entity):
                return
            try:
                with self._work_tracker:
                    if kind == 'subscription':
                        self._call_subscription(entity)
                    else:
                        self._call_timer(entity)
            finally:
                entity.callback_group.ending_execution(entity)
            return
        take = {'subscription': self._take_subscription, 'timer': self._take_timer,
                'waitable': self._take_waitable, 'guard': self._take_guard_condition,
                'client': self._take_client, 'service': self._take_service}[kind]
        self._run_task(self._make_handler(entity, node, take))  # type: ignore[arg-type]

    @staticmethod
    def _call_subscription(sub: Any) -> None:
        taken = take_message(sub)
        if taken is None:
            return
        if sub._callback_type is Subscription.CallbackType.MessageOnly:
            sub.callback(taken[0])
        else:
            sub.callback(*taken)

    @staticmethod
    def _call_timer(tmr: Any) -> None:
        try:
            with tmr.handle:
                tmr.handle.call_timer()
        except InvalidHandle:
            return
        tmr.callback()

    def _run_pending_tasks(self) -> bool:
        """Resume the coroutines that wait for something (False: there are none)."""
        with self._tasks_lock:
            pending = [task for task, _, _ in self._tasks
                       if not task.executing() and not task.done()]
        for task in pending:
            self._run_task(task)
        return bool(pending)

    def _run_task(self, task: Any) -> None:
        task()
        with self._tasks_lock:
            self._tasks = [entry for entry in self._tasks
                           if not entry[0].done() and not entry[0].cancelled()]
        if task.done():
            error = task.exception()
            if error is not None:
                raise error


def take_message(subscription: Subscription) -> Optional[Tuple[Any, Any]]:
    """
    Take one message of ``subscription`` now, as an executor does before its callback.

    Returns (message, message info), the message as bytes for a raw subscription, or None
    when there is none or the subscription was destroyed. The executor takes with it, and
    so does a callback that takes the rest of its queue at once (the recorder's).

    """
    try:
        with subscription.handle:
            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
    except InvalidHandle:  # destroyed meanwhile
        return None
    return cast(Optional[Tuple[Any, Any]], taken)


def make_executor(context: Optional[Context] = None) -> Executor:
    """
    Return the executor a node spins: CachedExecutor, or rclpy's SingleThreadedExecutor.

    The cached one only where it was tested (rclpy :data:`TESTED_RCLPY`, with every
    internal it uses present) and unless ``ESTIMATION_NODES_EXECUTOR=stock`` asks for
    rclpy's own; any other rclpy gets the stock executor with one WARN line saying why.

    """
    reason = stock_executor_reason()
    if reason is None:
        executor = CachedExecutor(context=context)
        if all(hasattr(executor, name) for name in _INTERNALS):
            return executor
        executor.shutdown()
        reason = 'rclpy lacks an executor internal the cached executor uses'
    if reason != 'asked for':
        _logger().warning(f'using rclpy\'s SingleThreadedExecutor: {reason}')
    return SingleThreadedExecutor(context=context)


def stock_executor_reason() -> str | None:
    """Why rclpy's own executor must run (None: the cached one may)."""
    choice = os.environ.get(EXECUTOR_ENV, 'cached')
    if choice == 'stock':
        return 'asked for'
    if choice != 'cached':
        return f'{EXECUTOR_ENV}={choice!r} is neither cached nor stock'
    version = _rclpy_version()
    if not version.startswith(TESTED_RCLPY):
        return (f'the cached executor was tested with rclpy {TESTED_RCLPY}x only, this is '
                f'rclpy {version}')
    return None


def _rclpy_version() -> str:
    try:
        return importlib.metadata.version('rclpy')
    except importlib.metadata.PackageNotFoundError:  # a source build: no distribution
        return 'unknown'


def _logger() -> Any:
    from rclpy.logging import get_logger
    return get_logger('estimation_nodes.executor')
