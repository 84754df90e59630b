"""
record node: write topics to a rosbag2 MCAP bag, CDR bytes as they arrive.

Types come from the ROS graph (the node waits for each topic to appear); messages are
taken raw (no deserialization) and written with their receive time as log time and with
the message definition from rosbags' ROS 2 Jazzy typestore, so ``ros2 bag``, Foxglove and
PlotJuggler open the bag. The writing is :class:`sysid.bag.writing.BagWriter`; this node only
subscribes, times and stops. SIGINT/SIGTERM, max_duration and max_messages all close the
bag completely (MCAP summary and metadata.yaml); a SIGKILL loses at most the last
flush_period seconds.
"""
from __future__ import annotations

from datetime import datetime
import importlib
from pathlib import Path
import sys
from typing import Any, Sequence

from rclpy.exceptions import NameValidationException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

from estimation_nodes.executor import take_message
from estimation_nodes.interfaces import check_registered
from estimation_nodes.params import check_overrides, declare_all, params_files_from_args, RECORD
from estimation_nodes.qos import DATA_QOS
from estimation_nodes.runner import fail_start, run
from sysid.bag.writing import BagWriter
from sysid.checks import as_count, as_nonnegative, as_positive
from sysid.errors import BagError, ConfigError
from sysid.timebase import to_ns

__all__ = ['RecordNode', 'main', 'message_class']

WAIT_POLL_S = 0.1


def message_class(msgtype: str) -> Any:
    """
    Import the Python class of a ROS message type such as ``sensor_msgs/msg/JointState``.

    Parameters
    ----------
    msgtype : str
        ``pkg/msg/Type``.

    Returns
    -------
    type
        The generated message class.

    Raises
    ------
    ImportError
        The type is malformed or not registered in the ament index (nothing else is ever
        imported: :mod:`estimation_nodes.interfaces`), or not installed.

    """
    package, kind, name = check_registered(msgtype)
    module = importlib.import_module(f'{package}.{kind}')
    try:
        return getattr(module, name)
    except AttributeError as err:
        raise ImportError(f'{msgtype} is not in {package}.{kind}') from err


class RecordNode(Node):
    """Subscribe raw to the configured topics and write them to one MCAP bag."""

    def __init__(self, argv: Sequence[str] = ()) -> None:
        super().__init__('record')
        files = params_files_from_args(argv, self.get_fully_qualified_name())
        self.finished = False
        self.exit_code = 0
        self.writer: BagWriter | None = None
        params = declare_all(self, RECORD)
        check_overrides(self, RECORD, files)
        topics, output = params['topics'], str(params['output'] or '')
        self.max_duration = as_nonnegative('max_duration', params['max_duration'], 's')
        self.max_messages = as_count('max_messages', params['max_messages'])
        flush_period = as_positive('flush_period', params['flush_period'], 's')
        if not topics or not all(isinstance(t, str) and t for t in topics):
            raise ConfigError('topics must list at least one topic name, without empty names')
        try:
            self.pending = list(dict.fromkeys(self.resolve_topic_name(t) for t in topics))
        except (NameValidationException, _rclpy.RCLError) as err:
            raise ConfigError(f'topics: {" ".join(str(err).split())}') from err
        self.subscribed: dict[str, Any] = {}
        self.path = Path(output or datetime.now().strftime('bag_%Y%m%d_%H%M%S'))
        if self.path.exists():
            fail_start(self, 'record', f'output {self.path} exists already; choose another '
                       'folder (record never overwrites a bag)')
            return
        try:
            self.writer = BagWriter(self.path)
        except BagError as err:
            fail_start(self, 'record', str(err))
            return
        self.recording = 0
        self.first_ns: int | None = None
        self.get_logger().info(f'waiting for topics: {", ".join(self.pending)}')
        self.create_timer(WAIT_POLL_S, self._subscribe_new_topics)
        self.create_timer(flush_period, self._flush)

    def _subscribe_new_topics(self) -> None:
        """Subscribe to every pending topic that has appeared in the graph; check limits."""
        if self.pending:
            graph = dict(self.get_topic_names_and_types())
            for topic in [t for t in self.pending if t in graph]:
                self._subscribe(topic, graph[topic][0])
            if not self.pending:
                self.get_logger().info(f'recording {self.recording} topics to {self.path}')
        if self.max_duration and self.first_ns is not None and \
                self.get_clock().now().nanoseconds - self.first_ns >= to_ns(self.max_duration):
            self._stop(f'max_duration {self.max_duration} s reached')

    def _subscribe(self, topic: str, msgtype: str) -> None:
        """Add topic to the bag and subscribe to its raw CDR bytes."""
        self.pending.remove(topic)
        assert self.writer is not None
        try:
            cls = message_class(msgtype)
            self.writer.add_topic(topic, msgtype)
        except (ImportError, ValueError, BagError) as err:
            self.get_logger().error(f'not recording {topic} ({msgtype}): {err}')
            return
        subscription = None

        def on_message(data: bytes) -> None:
            self._on_message(topic, data)
            self._drain(topic, subscription)

        subscription = self.create_subscription(cls, topic, on_message, DATA_QOS, raw=True)
        self.subscribed[topic] = subscription
        self.recording += 1
        if self.first_ns is None:
            self.first_ns = self.get_clock().now().nanoseconds

    def _on_message(self, topic: str, data: bytes) -> None:
        """Write one message with its receive time [ns] as log time."""
        if self.finished or self.writer is None:
            return
        try:
            self.writer.write(topic, self.get_clock().now().nanoseconds, data)
        except OSError as err:
            self._fail_writing(err)
            return
        if self.max_messages and self.writer.message_count >= self.max_messages:
            self._stop(f'max_messages {self.max_messages} reached')

    def _drain(self, topic: str, subscription: Any) -> None:
        """
        Take and write every message already queued on the subscription.

        rclpy's executor costs about 0.5 ms per callback, which caps a recorder at a few
        hundred messages per second on a busy machine; taking the queue empty in one
        callback (what the executor's own take does, repeated) removes that cap.
        """
        while not self.finished:
            taken = take_message(subscription)
            if taken is None:
                return
            self._on_message(topic, taken[0])

    def _flush(self) -> None:
        """Make what was received so far survive a kill."""
        if self.writer is not None and not self.finished:
            try:
                self.writer.flush()
            except OSError as err:
                self._fail_writing(err)

    def _fail_writing(self, err: OSError) -> None:
        """Stop at a write error (a full disk): what was flushed before stays readable."""
        if self.finished:
            return
        print(f'record: error: cannot write to {self.path}: {err.strerror or err}; '
              'stopped; what was flushed before is readable (sysid info reports it)',
              file=sys.stderr)
        self.finished, self.exit_code = True, 1
        writer, self.writer = self.writer, None
        if writer is not None:
            writer.abandon()

    def _stop(self, reason: str) -> None:
        """Stop by itself; the bag is closed in destroy_node."""
        if not self.finished:
            self.get_logger().info(f'{reason}; stopping')
            self.finished = True

    def destroy_node(self) -> None:
        """Write what is still queued, close the bag completely, then destroy the node."""
        for topic, subscription in self.subscribed.items():
            self._drain(topic, subscription)  # received before SIGINT/SIGTERM, not yet taken
        writer, self.writer = self.writer, None
        if writer is not None:
            writer.close()
            self.get_logger().info(f'wrote {writer.message_count} messages to {self.path}')
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Run the record node until SIGINT/SIGTERM or a limit; 1 if the output exists."""
    return run('record', RecordNode, args)


if __name__ == '__main__':
    sys.exit(main())
