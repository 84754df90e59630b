"""
replay node: publish a bag's messages with their recorded timing, then exit.

Each topic is published under its recorded name (so ``--ros-args -r old:=new`` remaps it)
with its recorded type, as the raw CDR bytes from the bag (nothing is re-serialized). The
gap between two messages is their log-time gap divided by ``rate``. With ``clock`` a /clock
consistent with the recorded header stamps is published before each message (the latest
stamp so far, :func:`sysid.timebase.clock_for_replay`), so nodes with use_sim_time see the
time the messages are stamped with. A damaged bag, or one with messages logged far from
the rest, is refused unless ``allow_damaged`` (:func:`sysid.bag.playing.playable`). Bag
reading is :mod:`sysid.bag`.
"""
from __future__ import annotations

import sys
import time
from typing import Any, Sequence

from rclpy.exceptions import NameValidationException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from estimation_nodes.delivery import AckTracker
from estimation_nodes.params import check_overrides, declare_all, params_files_from_args, REPLAY
from estimation_nodes.qos import DATA_QOS
from estimation_nodes.record import message_class
from estimation_nodes.runner import fail_start, run
from sysid.bag.datatypes import RawMessage
from sysid.bag.playing import playable
from sysid.bag.reading import read_raw_messages
from sysid.checks import as_count, as_nonnegative, as_positive
from sysid.errors import BagError, ConfigError
from sysid.timebase import clock_for_replay, header_stamp_ns, to_stamp

__all__ = ['ReplayNode', 'main']

WAIT_POLL_S = 0.05
#: While waiting for subscribers: the first report after this long [s], then one every
#: WAIT_REPORT_EVERY_S (a wait that ends sooner, the usual case, logs nothing).
WAIT_FIRST_REPORT_S = 1.0
WAIT_REPORT_EVERY_S = 5.0
#: Longest playing time: a timer period is an int64 of nanoseconds (about 292 years).
MAX_PLAY_NS = 2**62


class ReplayNode(Node):
    """Publish the messages of one bag in log-time order, scaled in time by 1/rate."""

    def __init__(self, argv: Sequence[str] = ()) -> None:
        super().__init__('replay')
        files = params_files_from_args(argv, self.get_fully_qualified_name())
        self.finished = False
        self.exit_code = 0
        params = declare_all(self, REPLAY)
        check_overrides(self, REPLAY, files)
        bag, topics = str(params['bag'] or ''), params['topics']
        self.rate = as_positive('rate', params['rate'])
        clock = bool(params['clock'])
        self.wait_for = as_count('wait_for_subscribers', params['wait_for_subscribers'])
        self.wait_timeout = as_nonnegative('wait_timeout', params['wait_timeout'], 's')
        self.ack_timeout = as_nonnegative('ack_timeout', params['ack_timeout'], 's')
        self.messages: list[RawMessage] = []
        if not bag:
            fail_start(self, 'replay', 'parameter bag is empty; give it a rosbag2 folder or '
                       '.mcap file, e.g. --ros-args -p bag:=my_bag')
            return
        try:
            messages, info = read_raw_messages(bag, topics or None)
            self.messages, notes = playable(messages, info, self.rate,
                                            bool(params['allow_damaged']))
        except BagError as err:
            fail_start(self, 'replay', str(err))
            return
        for note in notes:
            self.get_logger().warning(note)
        span_ns = self.messages[-1].log_time_ns - self.messages[0].log_time_ns \
            if self.messages else 0
        if span_ns / self.rate > MAX_PLAY_NS:
            raise ConfigError(f'rate {self.rate!r} would take {span_ns / self.rate / 1e9:.3g} s '
                              f'to play the {span_ns / 1e9:.3g} s of the bag, beyond the '
                              f'{MAX_PLAY_NS / 1e9 / 86400 / 365:.0f} years a ROS timer can wait;'
                              ' raise rate')
        self.publishers_by_topic = self._make_publishers()
        self.messages = [m for m in self.messages if m.topic in self.publishers_by_topic]
        self.acks = AckTracker(list(self.publishers_by_topic.values()))
        if not self.messages:
            why = f' (skipped: {", ".join(self.skipped)})' if self.skipped else ''
            fail_start(self, 'replay', f'bag {bag} has no message to play on a topic with an '
                       f'importable type{why}')
            return
        self.clock_pub = self.create_publisher(Clock, '/clock', 100) if clock else None
        self.clocks = clock_for_replay([self._stamp(m) for m in self.messages],
                                       [m.log_time_ns for m in self.messages]) if clock else []
        self.index = 0
        self.start_ns = 0
        self.wait_until = time.monotonic() + self.wait_timeout
        self.next_wait_report = time.monotonic() + WAIT_FIRST_REPORT_S
        self.get_logger().info(f'playing {len(self.messages)} messages on '
                               f'{len(self.publishers_by_topic)} topics from {bag} at rate '
                               f'{self.rate}')
        self.timer = self.create_timer(WAIT_POLL_S, self._wait_then_start)

    def _make_publishers(self) -> dict[str, Any]:
        """One publisher per topic of the bag whose message class can be imported."""
        publishers: dict[str, Any] = {}
        skipped = []
        for topic, msgtype in dict((m.topic, m.msgtype) for m in self.messages).items():
            try:
                publishers[topic] = self.create_publisher(message_class(msgtype), topic,
                                                          DATA_QOS)
            except (ImportError, ValueError, NameValidationException) as err:
                skipped.append(f'{topic} ({msgtype}: {" ".join(str(err).split())})')
        self.skipped = skipped
        if skipped and publishers:
            self.get_logger().warning(f'skipping topics that cannot be played: '
                                      f'{", ".join(skipped)}')
        return publishers

    def _stamp(self, message: RawMessage) -> int | None:
        """Return the header stamp of a message whose type starts with a Header, else None."""
        fields = message_class(message.msgtype).get_fields_and_field_types()
        first = next(iter(fields.values()), '')
        return header_stamp_ns(message.data) if first == 'std_msgs/Header' else None

    def _wait_then_start(self) -> None:
        """Start once every publisher (/clock too) has wait_for_subscribers subscriptions."""
        waited = dict(self.publishers_by_topic)
        if self.clock_pub is not None:
            waited['/clock'] = self.clock_pub
        counts = {t: p.get_subscription_count() for t, p in waited.items()}
        short = [t for t, count in counts.items() if count < self.wait_for]
        if short and time.monotonic() < self.wait_until:
            self._report_wait({t: counts[t] for t in short})
            return
        if short:
            self.get_logger().error(f'timed out after {self.wait_timeout} s waiting for '
                                    f'{self.wait_for} subscriber(s) on {", ".join(short)}')
            self.finished, self.exit_code = True, 1
            return
        self.timer.cancel()
        self.destroy_timer(self.timer)
        self.start_ns = time.monotonic_ns()
        self.timer = self.create_timer(0.0, self._play)

    def _report_wait(self, short: dict[str, int]) -> None:
        """Every few seconds of the wait, name the topics that lack subscribers."""
        now = time.monotonic()
        if now < self.next_wait_report:
            return
        self.next_wait_report = now + WAIT_REPORT_EVERY_S
        topics = ', '.join(f'{topic} ({count} of {self.wait_for})'
                           for topic, count in short.items())
        self.get_logger().info(f'still waiting for subscribers (wait_for_subscribers = '
                               f'{self.wait_for}) on {topics}; '
                               f'{self.wait_until - now:.0f} s left of wait_timeout')

    def _due_ns(self, message: RawMessage) -> int:
        """Monotonic time [ns] at which a message is due: log-time offset divided by rate."""
        offset = message.log_time_ns - self.messages[0].log_time_ns
        return self.start_ns + round(offset / self.rate)

    def _play(self) -> None:
        """Publish every message that is due, then sleep (timer period) until the next one."""
        now = time.monotonic_ns()
        while self.index < len(self.messages) and self._due_ns(self.messages[self.index]) <= now:
            self._publish(self.index)
            self.index += 1
        if self.index == len(self.messages):
            self.timer.cancel()
            self._finish()
            return
        self.timer.timer_period_ns = max(self._due_ns(self.messages[self.index]) - now, 1)
        self.timer.reset()

    def _publish(self, index: int) -> None:
        """Publish /clock (if asked) and the message's CDR bytes unchanged."""
        message = self.messages[index]
        if self.clock_pub is not None:
            sec, nanosec = to_stamp(self.clocks[index])
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = sec, nanosec
            self.clock_pub.publish(clock)
        self.publishers_by_topic[message.topic].publish(message.data)
        self.acks.sent()

    def _finish(self) -> None:
        """Wait until reliable subscribers have every message, then stop with exit code 0."""
        missing = self.acks.finish(self.ack_timeout)
        log = self.get_logger().warning if missing else self.get_logger().info
        log(self.acks.report('messages', missing, self.ack_timeout))
        self.finished = True


def main(args: Sequence[str] | None = None) -> int:
    """Run the replay node to the end of the bag; 1 if the bag cannot be played."""
    return run('replay', ReplayNode, args)


if __name__ == '__main__':
    sys.exit(main())
