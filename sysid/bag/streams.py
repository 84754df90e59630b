"""
Stamped streams of several topics in one scan: :func:`read_stamped_streams`.

A fused estimator (:mod:`sysid.estimators.fusion`) needs each sensor's messages as a node
gets them: every message in log order with its header stamp in integer nanoseconds (a float
second of wall-clock time keeps only microseconds), its values by the names the sensor
measures and, where asked, the variance the message carries. Messages a node would refuse
(other names than the sensor's, effort not one per name) are counted, not returned, so the
offline run and the node count the same ``rejected``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
from numpy.typing import NDArray

from sysid.bag.cdr import decode_joint_state
from sysid.bag.datatypes import absolute_topic, JOINT_STATE, RawMessage, Scan, topic_list
from sysid.bag.scan import scan_bag
from sysid.errors import BagError

__all__ = ['STREAM_TYPES', 'StampedStream', 'StreamRequest', 'read_stamped_streams']

Array = NDArray[np.float64]

#: The message types a stream is read from, with their value and variance fields (JointState:
#: position by name, effort as its variances).
STREAM_TYPES: Mapping[str, tuple[str, str | None]] = {
    JOINT_STATE: ('position', 'effort'),
    'sensor_msgs/msg/FluidPressure': ('fluid_pressure', 'variance'),
    'sensor_msgs/msg/Temperature': ('temperature', 'variance'),
    'sensor_msgs/msg/Range': ('range', 'variance'),  # since ROS 2 Jazzy
}


@dataclass(frozen=True)
class StreamRequest:
    """
    One stream to read: a topic, the JointState names wanted, and whether its variance is.

    Attributes
    ----------
    topic : str
        Topic name, with or without the leading ``/``.
    names : tuple of str or None
        JointState names, in the order wanted (None: those of the first message); a
        FluidPressure, Temperature or Range message has one value.
    variance : bool
        Also return each message's variance (JointState: effort, one per name).
    required : bool
        A bag without the topic is an error; False: the stream is left out of the result.

    """

    topic: str
    names: tuple[str, ...] | None = None
    variance: bool = False
    required: bool = True


@dataclass(frozen=True)
class StampedStream:
    """
    The messages of one topic, in log order, with integer stamps.

    Attributes
    ----------
    topic : str
        The topic as recorded.
    msgtype : str
        Its message type.
    names : tuple of str
        The names of the value columns.
    stamp_ns : (N,) int64 ndarray
        Header stamps [ns], in log (arrival) order; not sorted, duplicates kept.
    log_ns : (N,) int64 ndarray
        Log (receive) times [ns] of the same messages.
    values : (N, k) ndarray
        Values, NaN kept (the estimator refuses them and counts them).
    variances : (N, k) ndarray or None
        The variance of each value, when requested.
    rejected : int
        Messages left out as a node refuses them: other names than ``names``, or effort
        not one per name when the variance is requested.
    problems : tuple of str
        What the bag reader noticed (damaged chunks, undecodable messages, rejections).

    """

    topic: str
    msgtype: str
    names: tuple[str, ...]
    stamp_ns: NDArray[np.int64]
    log_ns: NDArray[np.int64]
    values: Array
    variances: Array | None
    rejected: int
    problems: tuple[str, ...]


def read_stamped_streams(path: str | Path,
                         requests: Mapping[str, StreamRequest]) -> dict[str, StampedStream]:
    """
    Read several topics of a bag in one scan, each as a :class:`StampedStream`.

    Parameters
    ----------
    path : str or pathlib.Path
        A rosbag2 folder, a single ``.mcap`` file or a ``.db3`` file.
    requests : mapping of str to StreamRequest
        The streams to read, by a label of the caller's (a sensor's name); two labels may
        name one topic.

    Returns
    -------
    dict of str to StampedStream
        By the labels of ``requests`` (an optional one whose topic is missing left out).

    Raises
    ------
    BagError
        The bag cannot be read, a topic is missing (the message names the bag's topics),
        has a type without a value field, no readable message, no message with the names
        requested, or no variance where one is requested.

    """
    path = Path(path)
    wanted = {absolute_topic(request.topic) for request in requests.values()}
    scan = scan_bag(path, lambda name: absolute_topic(name) in wanted)
    recorded = {absolute_topic(name): name for name in scan.topics}
    by_topic: dict[str, list[RawMessage]] = {name: [] for name in scan.topics}
    for message in scan.messages:
        by_topic[message.topic].append(message)
    streams = {}
    for label, request in requests.items():
        topic = recorded.get(absolute_topic(request.topic))
        if topic is None and not request.required:
            continue
        if topic is None:
            raise BagError(f'bag {path} has no topic {request.topic} (for {label}); its '
                           f'topics: {topic_list(scan) or "none"}')
        streams[label] = _stream(path, scan, topic, request, by_topic[topic])
    return streams


def _stream(path: Path, scan: Scan, topic: str, request: StreamRequest,
            messages: list[RawMessage]) -> StampedStream:
    msgtype = scan.topics[topic].msgtype
    if msgtype not in STREAM_TYPES:
        raise BagError(f'topic {topic} of bag {path} has type {msgtype}; a stamped stream is '
                       f'read from {", ".join(STREAM_TYPES)}')
    value_field, variance_field = STREAM_TYPES[msgtype]
    if request.variance and variance_field is None:
        raise BagError(f'topic {topic} of bag {path} has type {msgtype}, which carries no '
                       'variance; read it without its variance')
    if not messages:
        lost = f' that could be read ({"; ".join(scan.damaged)})' if scan.damaged else ''
        raise BagError(f'topic {topic} of bag {path} has no messages{lost}')
    rows: list[tuple[int, int, Array, Array | None]] = []
    failed, refused, first, names = 0, 0, '', request.names
    seen: set[tuple[str, ...]] = set()
    for message in messages:
        try:
            stamp, msg_names, values, variances = _decode(
                scan, message, msgtype, value_field,
                variance_field if request.variance else None)
        except BagError as err:  # a corrupt message: skipped and counted
            failed, first = failed + 1, first or str(err)
            continue
        seen.add(msg_names)
        if msgtype != JOINT_STATE:
            rows.append((stamp, message.log_time_ns, values,
                         variances if request.variance else None))
            continue
        if names is None:
            names = msg_names
        picked = _by_name(msg_names, values, variances, names, request.variance)
        if picked is None:
            refused += 1
        else:
            rows.append((stamp, message.log_time_ns, *picked))
    if not rows:
        raise BagError(_nothing_usable(path, topic, names, seen, request.variance, first))
    problems = list(scan.problems)
    if failed:
        problems.append(f'{failed} message(s) of {topic} could not be decoded and were skipped '
                        f'(first: {first})')
    if refused:
        problems.append(f'{refused} message(s) of {topic} do not carry exactly the names '
                        f'{", ".join(names or ())}'
                        f'{" with one effort (variance) each" if request.variance else ""} '
                        'and were rejected, as a node rejects them')
    columns = names if msgtype == JOINT_STATE and names is not None else (value_field,)
    return StampedStream(
        topic, msgtype, tuple(columns), np.array([row[0] for row in rows], dtype=np.int64),
        np.array([row[1] for row in rows], dtype=np.int64),
        np.array([row[2] for row in rows], dtype=float).reshape(len(rows), len(columns)),
        np.array([row[3] for row in rows], dtype=float).reshape(len(rows), len(columns))
        if request.variance else None, refused, tuple(problems))


def _decode(scan: Scan, message: RawMessage, msgtype: str, value_field: str,
            variance_field: str | None) -> tuple[int, tuple[str, ...], Array, Array | None]:
    """
    Return the stamp [ns], names, values and variances of one message.

    ``variance_field`` None: no variance wanted (a JointState is then read straight from
    its bytes, :func:`sysid.bag.cdr.decode_joint_state`, which skips the effort).
    """
    if msgtype == JOINT_STATE and variance_field is None:
        decoded = decode_joint_state(message.data)
        if decoded is not None:
            return decoded[2], decoded[0], decoded[1], None
    msg = scan.deserialize(message)
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    if msgtype == JOINT_STATE:
        return (stamp, tuple(str(name) for name in msg.name),
                np.asarray(msg.position, dtype=float).reshape(-1),
                np.asarray(msg.effort, dtype=float).reshape(-1))
    variance = None
    if variance_field is not None:
        if not hasattr(msg, variance_field):  # an older definition (Range before Jazzy)
            raise BagError(f'a {msgtype} message of topic {message.topic} has no '
                           f'{variance_field} field in the bag\'s definition')
        variance = np.array([float(getattr(msg, variance_field))])
    return stamp, (), np.array([float(getattr(msg, value_field))]), variance


def _by_name(msg_names: tuple[str, ...], values: Array, variances: Array | None,
             names: tuple[str, ...], variance: bool) -> tuple[Array, Array | None] | None:
    """
    Values (and variances) in the order of ``names``; None where a node rejects them.

    As the kalman node reads them: without variance the message carries exactly ``names``
    (any order) or is unnamed with one value each; with variance (effort) it carries at
    least ``names``, with one effort per name.
    """
    if not variance:
        if values.size != len(names):
            return None
        if not msg_names:
            return values, None
        if len(msg_names) != values.size or set(msg_names) != set(names) or \
                len(set(msg_names)) != len(names):
            return None
        return values[[msg_names.index(name) for name in names]], None
    if variances is None or variances.size != len(msg_names) or \
            not set(names) <= set(msg_names):
        return None
    order = [msg_names.index(name) for name in names]
    if max(order) >= values.size:
        return None
    return values[order], variances[order]


def _nothing_usable(path: Path, topic: str, names: tuple[str, ...] | None,
                    seen: set[tuple[str, ...]], variance: bool, first: str) -> str:
    if not seen:
        return f'no message of topic {topic} of bag {path} decodes ({first})'
    carried = '; '.join(', '.join(found) or '(unnamed)' for found in sorted(seen)[:3])
    what = 'with one effort (variance) per name ' if variance else ''
    return (f'no message of topic {topic} of bag {path} carries exactly the names '
            f'{", ".join(names or ())} {what}(its messages carry: {carried}); set the '
            "sensor's outputs to the names its messages carry")

