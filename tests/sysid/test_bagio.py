"""Tests of sysid.bagio on real bag files: rosbag2's own samples and bags written here."""
from __future__ import annotations

from pathlib import Path

from mcap.writer import Writer as McapFileWriter
import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

from sysid.bag.datatypes import USABLE_TYPES
from sysid.bag.reading import bag_info, read_raw_messages
from sysid.bag.signals import parse_topic_spec, read_signal
from sysid.bag.writing import BagWriter, write_joint_state_bag
from sysid.errors import BagError, ConfigError

JAZZY = get_typestore(Stores.ROS2_JAZZY)
N = 300
T = np.arange(N) * 0.01 + 5.0


@pytest.fixture
def two_topic_bag(tmp_path: Path) -> Path:
    """A closed MCAP bag with input (1 name) and measurement (2 names), seeded values."""
    rng = np.random.default_rng(1)
    return write_joint_state_bag(tmp_path / 'bag', {
        'plant/input': (T, ['pump'], rng.normal(size=(N, 1))),
        'plant/measurement': (T, ['h1', 'h2'], rng.normal(size=(N, 2))),
    })


def _killed_bag(tmp_path: Path, flushes: int = 4, per_flush: int = 50) -> tuple[Path, int]:
    """
    Write like the recorder, flush `flushes` times, add unflushed data, cut the file there.

    Returns the folder (no metadata.yaml, like after SIGKILL) and the number of flushed messages.
    """
    writer = BagWriter(tmp_path / 'live')
    writer.add_topic('plant/input', 'sensor_msgs/msg/JointState')
    msgs = read_raw_messages(write_joint_state_bag(tmp_path / 'src', {
        'plant/input': (np.arange(400) * 0.01, ['pump'], np.arange(400.0))}))[0]
    for i, msg in enumerate(msgs[:flushes * per_flush]):
        writer.write('plant/input', msg.log_time_ns, msg.data)
        if i % per_flush == per_flush - 1:
            writer.flush()
    data = (tmp_path / 'live' / 'live.mcap').read_bytes()
    for msg in msgs[flushes * per_flush:]:  # written but never flushed: lost in a kill
        writer.write('plant/input', msg.log_time_ns, msg.data)
    killed = tmp_path / 'killed'
    killed.mkdir()
    (killed / 'killed.mcap').write_bytes(data[:-5])  # also cut inside the last index record
    return killed, flushes * per_flush


def test_round_trip_values_and_times_exact(two_topic_bag: Path) -> None:
    written = np.random.default_rng(1)
    u, y = written.normal(size=(N, 1)), written.normal(size=(N, 2))
    sig_u = read_signal(two_topic_bag, 'plant/input')
    sig_y = read_signal(two_topic_bag, '/plant/measurement')
    assert sig_u.names == ('pump',) and sig_y.names == ('h1', 'h2')
    assert sig_u.stamp_source == 'header' and sig_u.problems == ()
    np.testing.assert_array_equal(sig_u.values, u)  # CDR float64 is lossless
    np.testing.assert_array_equal(sig_y.values, y)
    # stamps are stored as whole ns: the round trip is exact to 1 ns
    np.testing.assert_allclose(sig_u.t, T, rtol=0, atol=1e-9)
    assert sig_u.values.shape == (N, 1) and sig_u.t.shape == (N,)


def test_names_pick_columns_and_unknown_names_list_available(two_topic_bag: Path) -> None:
    sig = read_signal(two_topic_bag, 'plant/measurement', ['h2'])
    assert sig.names == ('h2',) and sig.values.shape == (N, 1)
    with pytest.raises(BagError, match=r'no name\(s\) level; available names: h1, h2'):
        read_signal(two_topic_bag, 'plant/measurement', ['level'])


def test_bag_info_counts_times_rates(two_topic_bag: Path) -> None:
    info = bag_info(two_topic_bag)
    assert info.storage == 'mcap' and info.complete and info.problems == ()
    assert info.message_count == 2 * N
    assert [t.name for t in info.topics] == ['/plant/input', '/plant/measurement']
    topic = info.topics[0]
    assert topic.count == N and topic.msgtype == 'sensor_msgs/msg/JointState'
    assert topic.start == pytest.approx(5.0, abs=1e-9)
    assert topic.duration == pytest.approx((N - 1) * 0.01, abs=1e-9)
    assert topic.rate_hz == pytest.approx(100.0, rel=1e-6)
    assert (two_topic_bag / 'metadata.yaml').exists()


def test_shared_rosbag2_bags_are_read(shared_bags: Path) -> None:
    talker = bag_info(shared_bags / 'talker')
    counts = {t.name: t.count for t in talker.topics}
    assert counts == {'/topic': 10, '/rosout': 10, '/parameter_events': 0}
    assert talker.complete and talker.problems == ()
    cdr = bag_info(shared_bags / 'cdr_test')
    assert {t.name: t.msgtype for t in cdr.topics} == {
        '/array_topic': 'test_msgs/msg/Arrays', '/test_topic': 'test_msgs/msg/BasicTypes'}
    assert cdr.message_count == 7


@pytest.mark.parametrize('bag', ['talker', 'cdr_test'])
def test_shared_bags_have_no_usable_topic(shared_bags: Path, bag: str) -> None:
    with pytest.raises(BagError, match='has no topic with usable numbers .*usable types: '
                                       'sensor_msgs/msg/JointState'):
        read_signal(shared_bags / bag, 'plant/input')


@pytest.mark.parametrize(('bag', 'topic', 'msgtype'), [
    ('talker', '/topic', 'std_msgs/msg/String'),
    ('cdr_test', 'test_topic', 'test_msgs/msg/BasicTypes')])
def test_non_numeric_topic_says_which_type(shared_bags: Path, bag: str, topic: str,
                                           msgtype: str) -> None:
    with pytest.raises(BagError, match=f'has type {msgtype}, which holds no numbers sysid can '
                                       'use; usable types: '):
        read_signal(shared_bags / bag, topic)


def test_missing_topic_lists_topics_with_types(two_topic_bag: Path) -> None:
    with pytest.raises(BagError, match=r'has no topic plant/state; its topics: /plant/input '
                                       r'\(sensor_msgs/msg/JointState\), /plant/measurement'):
        read_signal(two_topic_bag, 'plant/state')


def test_missing_path_and_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(BagError, match='does not exist'):
        bag_info(tmp_path / 'nothing')
    (tmp_path / 'notes.txt').write_text('hello')
    with pytest.raises(BagError, match='is not a bag: give a rosbag2 folder'):
        bag_info(tmp_path)
    with pytest.raises(BagError, match='is not a bag'):
        bag_info(tmp_path / 'notes.txt')


def test_corrupt_metadata_says_so(two_topic_bag: Path) -> None:
    (two_topic_bag / 'metadata.yaml').write_text('{{{ this is not yaml')
    with pytest.raises(BagError, match='metadata of bag .* is unreadable or corrupt') as err:
        bag_info(two_topic_bag)
    assert '\n' not in str(err.value)
    (two_topic_bag / 'metadata.yaml').write_text('just: a mapping\n')
    with pytest.raises(BagError, match='unreadable or corrupt'):
        bag_info(two_topic_bag)


def test_killed_recorder_bag_is_recovered_up_to_last_flush(tmp_path: Path) -> None:
    killed, flushed = _killed_bag(tmp_path)
    info = bag_info(killed)
    assert not info.complete
    # the last flushed chunk is complete, only its trailing index record was cut
    assert info.message_count == flushed
    assert any(p.startswith(f'the bag was not closed cleanly: recovered {flushed} messages '
                            'up to t=1.990 s') and p.endswith('later data is lost')
               for p in info.problems)
    sig = read_signal(killed, 'plant/input')
    np.testing.assert_array_equal(sig.values[:, 0], np.arange(flushed))


def test_chunk_cut_in_the_middle_is_dropped_whole(tmp_path: Path) -> None:
    killed, flushed = _killed_bag(tmp_path)
    data = (killed / 'killed.mcap').read_bytes()
    (killed / 'killed.mcap').write_bytes(data[:len(data) - 1500])  # inside the 4th chunk
    info = bag_info(killed)
    assert info.message_count == flushed - 50 and not info.complete


def test_nothing_recoverable_says_why(tmp_path: Path) -> None:
    folder = tmp_path / 'empty'
    folder.mkdir()
    (folder / 'empty.mcap').write_bytes(b'')
    with pytest.raises(BagError, match='is empty: the recorder stopped before'):
        bag_info(folder)
    (folder / 'empty.mcap').write_bytes(b'\x89MCAP0\r\n\x01\x10')
    with pytest.raises(BagError, match='holds no complete chunk .*nothing can be recovered'):
        bag_info(folder)
    (folder / 'empty.mcap').write_bytes(b'PK\x03\x04 zip, not mcap')
    with pytest.raises(BagError, match='is not an MCAP file'):
        bag_info(folder)


def test_sqlite3_bag(tmp_path: Path) -> None:
    bag = write_joint_state_bag(tmp_path / 'sq', {'u': (T, ['pump'], np.arange(N, dtype=float))},
                                storage='sqlite3')
    assert any(p.suffix == '.db3' for p in bag.iterdir())
    info = bag_info(bag)
    assert info.storage == 'sqlite3' and info.topics[0].count == N
    np.testing.assert_array_equal(read_signal(bag, 'u').values[:, 0], np.arange(N))


def _foxglove_like_file(path: Path) -> Path:
    """A single .mcap file written by the mcap package (no metadata.yaml), schemas embedded."""
    with path.open('wb') as stream:
        writer = McapFileWriter(stream)
        writer.start(profile='ros2', library='test')
        topics = {'/level': 'std_msgs/msg/Float64', '/vec': 'std_msgs/msg/Float32MultiArray',
                  '/count': 'std_msgs/msg/Int32'}
        ids = {}
        for topic, msgtype in topics.items():
            schema = writer.register_schema(msgtype, 'ros2msg',
                                            JAZZY.generate_msgdef(msgtype)[0].encode())
            ids[topic] = writer.register_channel(topic, 'cdr', schema)
        types = JAZZY.types
        for k in range(10):
            ns = 10**9 + k * 10**8
            msgs = {'/level': types['std_msgs/msg/Float64'](data=0.5 * k),
                    '/vec': types['std_msgs/msg/Float32MultiArray'](
                        layout=types['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0),
                        data=np.array([k, -k], dtype=np.float32)),
                    '/count': types['std_msgs/msg/Int32'](data=k)}
            for topic, msg in msgs.items():
                writer.add_message(ids[topic], log_time=ns, publish_time=ns,
                                   data=bytes(JAZZY.serialize_cdr(msg, topics[topic])))
        writer.finish()
    return path


def test_single_mcap_file_with_scalar_and_array_types(tmp_path: Path) -> None:
    path = _foxglove_like_file(tmp_path / 'fox.mcap')
    info = bag_info(path)
    assert info.complete and info.message_count == 30 and info.problems == ()
    level = read_signal(path, 'level')
    assert level.names == ('data',) and level.stamp_source == 'log'
    np.testing.assert_array_equal(level.values[:, 0], 0.5 * np.arange(10))
    np.testing.assert_allclose(level.t, 1.0 + 0.1 * np.arange(10), atol=1e-9)
    vec = read_signal(path, 'vec', ['data1'])
    np.testing.assert_array_equal(vec.values[:, 0], -np.arange(10))
    np.testing.assert_array_equal(read_signal(path, 'count').values[:, 0], np.arange(10))


def test_rosbag2_writer_bag_with_float64(tmp_path: Path) -> None:
    """A bag as rosbags (and rosbag2) write it, with a non-JointState usable type."""
    with Writer(tmp_path / 'f', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/x', 'std_msgs/msg/Float64', typestore=JAZZY)
        for k in range(5):
            msg = JAZZY.types['std_msgs/msg/Float64'](data=float(k * k))
            writer.write(conn, 2 * 10**9 + k, JAZZY.serialize_cdr(msg, 'std_msgs/msg/Float64'))
    sig = read_signal(tmp_path / 'f', 'x')
    np.testing.assert_array_equal(sig.values[:, 0], [0, 1, 4, 9, 16])


def test_nan_values_are_kept(tmp_path: Path) -> None:
    values = np.array([1.0, np.nan, 3.0])
    bag = write_joint_state_bag(tmp_path / 'n', {'u': (np.arange(3.0), ['a'], values)})
    np.testing.assert_array_equal(read_signal(bag, 'u').values[:, 0], values)


def test_parse_topic_spec() -> None:
    assert parse_topic_spec('plant/input:pump') == ('plant/input', ('pump',))
    assert parse_topic_spec('plant/input') == ('plant/input', None)
    assert parse_topic_spec('/y:h1,h2') == ('/y', ('h1', 'h2'))
    with pytest.raises(ConfigError, match='malformed'):
        parse_topic_spec('plant/input:')


def test_writer_refuses_existing_folder_and_bad_shapes(two_topic_bag: Path,
                                                        tmp_path: Path) -> None:
    with pytest.raises(BagError, match='exists already'):
        write_joint_state_bag(two_topic_bag, {'u': (np.arange(2.0), ['a'], np.zeros(2))})
    with pytest.raises(ConfigError, match=r'signal u: .*k = len\(names\) = 2'):
        write_joint_state_bag(tmp_path / 'x', {'u': (np.arange(2.0), ['a', 'b'], np.zeros(2))})
    with pytest.raises(ConfigError, match='finite and >= 0'):
        write_joint_state_bag(tmp_path / 'y', {'u': (np.array([-1.0]), ['a'], np.zeros(1))})


def test_usable_types_are_the_documented_list() -> None:
    assert USABLE_TYPES[0] == 'sensor_msgs/msg/JointState' and len(USABLE_TYPES) == 13
