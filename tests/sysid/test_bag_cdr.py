"""The CDR decoder of sysid.bag.cdr equals rosbags' deserialization, message by message."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores

from sysid import read_signal, write_joint_state_bag
from sysid.bag.cdr import (
    decode_joint_state,
    decode_joint_states,
    decode_numbers,
    JointStateDecoder,
    JointStateEncoder,
)
from sysid.bag.datatypes import JOINT_STATE, SCALAR_TYPES, USABLE_TYPES
from sysid.bag.scan import scan_bag
from sysid.bag.signals import _build_signal, _sample

ROOT = Path(__file__).resolve().parents[2]
STORE = get_typestore(Stores.ROS2_JAZZY)
SHARED_BAGS = ROOT.parent / 'shared' / 'rosbag2-samples'
SAMPLE_BAGS = [ROOT / 'bags' / 'fopdt_prbs', ROOT / 'bags' / 'tank_step',
               *[SHARED_BAGS / name for name in ('cdr_test', 'talker')
                 if (SHARED_BAGS / name).exists()]]


def expected(data: bytes, msgtype: str) -> tuple[tuple[str, ...], np.ndarray, int | None]:
    msg = STORE.deserialize_cdr(data, msgtype)
    sample = _sample(msg, msgtype, 0)
    return sample.names, sample.values, sample.stamp_ns


def check(data: bytes, msgtype: str) -> None:
    names, values, stamp = expected(data, msgtype)
    if msgtype == JOINT_STATE:
        got = decode_joint_state(data)
        assert got is not None
        assert got[0] == names and got[2] == stamp
        np.testing.assert_array_equal(got[1], values)
    else:
        got_values = decode_numbers(data, msgtype)
        assert got_values is not None
        np.testing.assert_array_equal(got_values, values)


@pytest.mark.parametrize('bag', SAMPLE_BAGS, ids=lambda p: p.name)
def test_every_message_of_the_sample_bags(bag: Path) -> None:
    scan = scan_bag(bag, lambda _topic: True)
    usable = [m for m in scan.messages if m.msgtype in USABLE_TYPES]
    for message in usable:
        check(message.data, message.msgtype)
    # And read_signal (column decoding where the layout is fixed) equals the rosbags path.
    for topic in {m.topic for m in usable}:
        mine = read_signal(bag, topic)
        msgs = [m for m in scan.messages if m.topic == topic]
        ref = _build_signal(topic, msgs[0].msgtype,
                            [_sample(scan.deserialize(m), m.msgtype, m.log_time_ns)
                             for m in msgs], None, scan.problems)
        assert mine.names == ref.names and mine.stamp_source == ref.stamp_source
        assert mine.problems == ref.problems
        np.testing.assert_array_equal(mine.t, ref.t)
        np.testing.assert_array_equal(mine.values, ref.values)


def joint_state(rng: np.random.Generator, names: list[str], sizes: tuple[int, int, int],
                frame: str) -> bytes:
    js, hdr = STORE.types[JOINT_STATE], STORE.types['std_msgs/msg/Header']
    stamp = STORE.types['builtin_interfaces/msg/Time'](sec=int(rng.integers(-2**31, 2**31)),
                                                       nanosec=int(rng.integers(0, 10**9)))
    arrays = [rng.standard_normal(n) * 10.0 ** rng.integers(-300, 300) for n in sizes]
    msg = js(header=hdr(stamp=stamp, frame_id=frame), name=names, position=arrays[0],
             velocity=arrays[1], effort=arrays[2])
    return bytes(STORE.serialize_cdr(msg, JOINT_STATE))


def random_names(rng: np.random.Generator, count: int) -> list[str]:
    letters = list('abcxyz_0123é')  # é: a two-byte UTF-8 name
    return [''.join(rng.choice(letters, size=int(rng.integers(0, 9)))) for _ in range(count)]


def test_random_joint_states() -> None:
    rng = np.random.default_rng(42)
    for _ in range(500):
        k = int(rng.integers(0, 6))
        sizes = tuple(int(rng.choice([0, k, int(rng.integers(0, 7))])) for _ in range(3))
        frame = ''.join(rng.choice(list('frame/'), size=int(rng.integers(0, 6))))
        check(joint_state(rng, random_names(rng, k), sizes, frame), JOINT_STATE)  # type: ignore


def test_a_stream_decoder_follows_every_change_of_layout() -> None:
    """A subscription's decoder equals rosbags on runs of one layout and at every change."""
    rng = np.random.default_rng(7)
    decoder = JointStateDecoder()
    names = random_names(rng, 2)
    for i in range(600):
        if i % 7 == 0:  # a new layout now and then: names, frame, array lengths
            names = random_names(rng, int(rng.integers(0, 4)))
        k = len(names) or int(rng.integers(0, 3))
        frame = 'base' if i % 5 else ''.join(rng.choice(list('ab/'), size=int(rng.integers(0, 4))))
        sizes = (k, int(rng.integers(0, 2)) * k, 0)
        data = joint_state(rng, names, sizes, frame)  # type: ignore[arg-type]
        want = expected(data, JOINT_STATE)
        got = decoder.decode(data)
        assert got is not None and got[0] == want[0] and got[2] == want[2]
        np.testing.assert_array_equal(got[1], want[1])
    assert decoder.decode(b'\x00\x00\x00\x00' + bytes(40)) is None  # big-endian: rosbags


@pytest.mark.parametrize('sizes', [(0, 0, 0), (20000, 0, 0), (3, 3, 3), (0, 5, 0), (0, 0, 7)])
def test_empty_and_large_arrays(sizes: tuple[int, int, int]) -> None:
    rng = np.random.default_rng(sum(sizes))
    check(joint_state(rng, random_names(rng, 3), sizes, 'odom'), JOINT_STATE)


def test_a_topic_of_one_layout_decodes_as_columns() -> None:
    rng = np.random.default_rng(3)
    names = ['pump', 'valve']
    datas = [joint_state(rng, names, (2, 0, 0), '') for _ in range(300)]
    cols = decode_joint_states(datas)
    assert cols is not None and cols.names == tuple(names)
    for data, row, stamp in zip(datas, cols.position, cols.stamp_ns):
        _, values, ns = expected(data, JOINT_STATE)
        np.testing.assert_array_equal(row, values)
        assert ns == stamp
    # Different names (same length) or lengths: not one layout, decoded one by one.
    other = joint_state(rng, ['pomp', 'valve'], (2, 0, 0), '')
    assert decode_joint_states([*datas, other]) is None
    assert decode_joint_states([*datas, joint_state(rng, names, (2, 1, 0), '')]) is None


@pytest.mark.parametrize('msgtype', [*SCALAR_TYPES, 'std_msgs/msg/Float64MultiArray',
                                     'std_msgs/msg/Float32MultiArray'])
def test_scalars_and_multi_arrays(msgtype: str) -> None:
    rng = np.random.default_rng(7)
    cls = STORE.types[msgtype]
    for _ in range(50):
        if 'MultiArray' in msgtype:
            dim = STORE.types['std_msgs/msg/MultiArrayDimension']
            layout = STORE.types['std_msgs/msg/MultiArrayLayout'](
                dim=[dim(label=''.join(rng.choice(list('abc'), size=int(rng.integers(0, 4)))),
                         size=int(rng.integers(0, 9)), stride=int(rng.integers(0, 9)))
                     for _ in range(int(rng.integers(0, 3)))],
                data_offset=int(rng.integers(0, 5)))
            dtype = np.float32 if 'Float32' in msgtype else np.float64
            msg: Any = cls(layout=layout,
                           data=rng.standard_normal(int(rng.integers(0, 12))).astype(dtype))
        else:
            kind = msgtype.rsplit('/', 1)[1].lower()
            if kind.startswith('float'):
                value: Any = float(rng.standard_normal() * 1e6)
            else:
                info = np.iinfo(getattr(np, kind))
                value = int(rng.integers(info.min, info.max, endpoint=True, dtype=np.int64)
                            if info.max < 2**63 else rng.integers(0, 2**63))
            msg = cls(data=value)
        check(bytes(STORE.serialize_cdr(msg, msgtype)), msgtype)


def test_bad_bytes_fall_back_to_rosbags(tmp_path: Path) -> None:
    assert decode_joint_state(b'\x00\x01\x00\x00\x01') is None
    assert decode_joint_state(b'\x00\x00\x00\x00' + bytes(40)) is None  # big-endian: rosbags
    assert decode_numbers(b'\x00\x01', 'std_msgs/msg/Float64') is None
    bag = write_joint_state_bag(tmp_path / 'b', {'/s': ([0.0, 0.1], ['a'], [[1.0], [2.0]])})
    np.testing.assert_array_equal(read_signal(bag, 's').values, [[1.0], [2.0]])


def test_the_encoder_writes_what_rosbags_writes() -> None:
    rng = np.random.default_rng(11)
    js, hdr = STORE.types[JOINT_STATE], STORE.types['std_msgs/msg/Header']
    for _ in range(300):
        count = int(rng.integers(0, 7))
        names = random_names(rng, count) if rng.random() < 0.8 else []
        frame = ''.join(rng.choice(list('frame/é'), size=int(rng.integers(0, 6))))
        encoder = JointStateEncoder(names, count, frame)
        for _ in range(3):  # the same encoder, refilled
            values = rng.standard_normal(count) * 10.0 ** rng.integers(-300, 300)
            ns = int(rng.integers(-2**62, 2**62))
            sec, nanosec = divmod(ns, 10**9)
            if not -2**31 <= sec < 2**31:
                continue
            stamp = STORE.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)
            want = js(header=hdr(stamp=stamp, frame_id=frame), name=names, position=values,
                      velocity=np.zeros(0), effort=np.zeros(0))
            assert encoder.encode(values, ns) == bytes(STORE.serialize_cdr(want, JOINT_STATE))


def test_the_encoder_refuses_names_that_do_not_fit_the_values() -> None:
    with pytest.raises(ValueError, match='2 names for 3 values'):
        JointStateEncoder(['a', 'b'], 3)
