"""Tests of ``sysid info BAG`` through sysid.cli.main and the installed executable."""
from __future__ import annotations

from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

from sysid.bag.reading import read_raw_messages
from sysid.bag.writing import BagWriter, write_joint_state_bag
from sysid.cli import main


def _info(capsys: pytest.CaptureFixture[str], bag: Path) -> tuple[int, str, str]:
    code = main(['info', str(bag)])
    out, err = capsys.readouterr()
    return code, out, err


def test_shared_bags(capsys: pytest.CaptureFixture[str], shared_bags: Path) -> None:
    code, out, _ = _info(capsys, shared_bags / 'talker')
    assert code == 0
    assert 'closed cleanly: yes' in out and 'messages:       20' in out
    assert '2020-04-02T22:23:55.112Z (1585866235.112 s)' in out
    for topic, msgtype in [('/topic', 'std_msgs/msg/String'),
                           ('/rosout', 'rcl_interfaces/msg/Log'),
                           ('/parameter_events', 'rcl_interfaces/msg/ParameterEvent')]:
        assert any(line.split()[:2] == [topic, msgtype] for line in out.splitlines())
    code, out, _ = _info(capsys, shared_bags / 'cdr_test')
    assert code == 0 and '/array_topic' in out and 'test_msgs/msg/BasicTypes' in out


def test_table_row_has_count_times_and_rate(capsys: pytest.CaptureFixture[str],
                                            tmp_path: Path) -> None:
    t = 100.0 + 0.02 * np.arange(51)  # 50 Hz for 1 s
    bag = write_joint_state_bag(tmp_path / 'b', {'plant/input': (t, ['pump'], np.zeros(51))})
    code, out, _ = _info(capsys, bag)
    row = next(line.split() for line in out.splitlines() if line.startswith('/plant/input'))
    assert code == 0
    assert row == ['/plant/input', 'sensor_msgs/msg/JointState', '51', '100.000', '101.000',
                   '1.000', '50.00']


def test_single_mcap_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    bag = write_joint_state_bag(tmp_path / 'b', {'u': (np.arange(3.0), ['a'], np.zeros(3))})
    code, out, _ = _info(capsys, bag / 'b.mcap')
    assert code == 0 and 'b.mcap' in out and '/u ' in out and 'messages:       3' in out


def test_sqlite3_bag(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(tmp_path / 'sq', version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conn = writer.add_connection('/level', 'std_msgs/msg/Float64', typestore=store)
        for k in range(4):
            msg = store.types['std_msgs/msg/Float64'](data=float(k))
            writer.write(conn, 10**9 * (k + 1), store.serialize_cdr(msg, 'std_msgs/msg/Float64'))
    code, out, _ = _info(capsys, tmp_path / 'sq')
    assert code == 0 and 'storage:        sqlite3' in out
    assert any(line.split()[:3] == ['/level', 'std_msgs/msg/Float64', '4']
               for line in out.splitlines())


def test_truncated_bag_warns_and_exits_0(capsys: pytest.CaptureFixture[str],
                                         tmp_path: Path) -> None:
    source = write_joint_state_bag(tmp_path / 'src', {
        'u': (np.arange(100) * 0.1, ['a'], np.zeros(100))})
    writer = BagWriter(tmp_path / 'killed')
    writer.add_topic('u', 'sensor_msgs/msg/JointState')
    for i, msg in enumerate(read_raw_messages(source)[0]):
        writer.write('u', msg.log_time_ns, msg.data)
        if i == 59:
            writer.flush()
    # the process "dies" here: no close(), so no summary, footer or metadata.yaml
    code, out, _ = _info(capsys, tmp_path / 'killed')
    assert code == 0
    assert 'closed cleanly: NO' in out
    assert 'the bag was not closed cleanly: recovered 60 messages up to t=5.900 s' in out
    assert any(line.split()[:3] == ['/u', 'sensor_msgs/msg/JointState', '60']
               for line in out.splitlines())


@pytest.mark.parametrize('make', ['missing', 'not_a_bag', 'bad_metadata'])
def test_bad_bag_exits_1_with_one_line(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                       make: str) -> None:
    bag = tmp_path / 'bag'
    if make != 'missing':
        bag.mkdir()
    if make == 'bad_metadata':
        (bag / 'metadata.yaml').write_text(': : :\n- [')
    code, out, err = _info(capsys, bag)
    assert code == 1 and out == ''
    assert err.startswith('sysid: error: ') and err.count('\n') == 1
    expected = {'missing': 'does not exist', 'not_a_bag': 'is not a bag',
                'bad_metadata': 'unreadable or corrupt'}[make]
    assert expected in err


def test_info_loads_no_identification_code() -> None:
    # Each subcommand module loads what its command needs: info must not pay for the fits'
    # imports (1.5 s, 90 MB of scipy.signal, python-control and the FOPDT fit).
    bag = Path(__file__).resolve().parents[2] / 'bags' / 'tank_step'
    code = ('import sys; from sysid.cli import main; code = main(["info", sys.argv[1]]); '
            'heavy = [m for m in ("sysid.ident.fopdt.fit", "sysid.cli.fit", "scipy.signal", '
            '"control", "matplotlib") if m in sys.modules]; print(code, heavy)')
    done = subprocess.run([sys.executable, '-c', code, str(bag)], capture_output=True,
                          text=True, timeout=120, check=True)
    assert done.stdout.splitlines()[-1] == '0 []', done.stdout + done.stderr
