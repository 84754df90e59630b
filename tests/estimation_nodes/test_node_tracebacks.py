"""
Node failures that used to end in tracebacks (issue 8), through the installed executables:
each is one line with exit code 2 (parameters) or 1 (run time), or a clean exit.
"""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
import numpy as np
import pytest
from rosbags.typesys import get_types_from_msg

from estimation_nodes.interfaces import check_registered, UnregisteredType
from estimation_nodes.pipeline import Collector
from estimation_nodes.record import message_class
from sysid.bag.reading import bag_info
from sysid.bag.writing import BagWriter

from node_support import config_file, node_executable, REPO, run_node


def _one_line(result: subprocess.CompletedProcess[str], node: str, code: int,
              expected: str) -> None:
    errors = [line for line in result.stderr.splitlines() if line.startswith(f'{node}: error:')]
    assert result.returncode == code, (result.returncode, result.stderr)
    assert 'Traceback' not in result.stderr, result.stderr
    assert len(errors) == 1 and expected in errors[0], result.stderr


def test_message_types_import_only_registered_interfaces() -> None:
    """Issue 8: a bag with type os/path/join imported os.path."""
    assert message_class('sensor_msgs/msg/JointState').__name__ == 'JointState'
    assert check_registered('std_msgs/msg/Float64') == ('std_msgs', 'msg', 'Float64')
    for bad in ('os/path/join', 'os/msg/Path', 'sensor_msgs/msg/NoSuchType',
                'sensor_msgs/srv/JointState', '../x/msg/Y', 'sensor_msgs/msg/JointState/x'):
        with pytest.raises(UnregisteredType):
            message_class(bad)


def test_record_refuses_invalid_topic_names(ros_domain: int, tmp_path: Path) -> None:
    result = run_node('record', '-p', f'output:={tmp_path / "bag"}',
                      '-p', 'topics:=["bad name!", "plant/input"]')
    _one_line(result, 'record', 2, 'topics: ')
    assert not (tmp_path / 'bag').exists()


def _bag_with(path: Path, topics: dict[str, str]) -> Path:
    """A bag whose topics have the given (possibly unplayable) names and types."""
    writer = BagWriter(path)
    writer.typestore.register(get_types_from_msg('float64 data', 'evil_pkg/msg/Thing'))
    for topic, msgtype in topics.items():
        writer.add_topic(topic, msgtype)
    for k in range(5):
        for topic, msgtype in topics.items():
            cls = writer.typestore.types[msgtype]
            data = writer.typestore.serialize_cdr(cls(data=float(k)), msgtype)
            writer.write(topic, 10**9 + k * 10**8, bytes(data))
    writer.close()
    return path


def test_replay_of_unplayable_topics_is_one_line(ros_domain: int, tmp_path: Path) -> None:
    """Issue 8: bags with invalid topic names or unknown types gave tracebacks."""
    bag = _bag_with(tmp_path / 'bad', {'/bad name!': 'std_msgs/msg/Float64',
                                       '/evil': 'evil_pkg/msg/Thing'})
    result = run_node('replay', '-p', f'bag:={bag}')
    _one_line(result, 'replay', 1, 'no message to play')
    assert 'evil_pkg/msg/Thing' in result.stderr and '/bad name!' in result.stderr


def test_replay_with_a_tiny_rate_is_one_line(ros_domain: int) -> None:
    """Issue 8: rate 1e-300 overflowed the timer."""
    result = run_node('replay', '-p', f'bag:={REPO / "bags" / "tank_step"}',
                      '-p', 'rate:=1.0e-300')
    _one_line(result, 'replay', 2, 'rate 1e-300 would take')


def _started(cmd: list[str], log: Path) -> subprocess.Popen[bytes]:
    with open(log, 'wb') as out:
        return subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT,
                                env=dict(os.environ))


@pytest.mark.parametrize('delay', [0.0, 0.3, 0.8, 1.5, 3.0])
def test_sigint_during_start_up_exits_cleanly(ros_domain: int, tmp_path: Path,
                                              delay: float) -> None:
    """Issue 8: SIGINT during start-up gave an RCLError from the wait set (rc 1)."""
    log = tmp_path / 'kalman.log'
    proc = _started([str(node_executable('kalman')), '--ros-args', '--params-file',
                     str(config_file('kalman_fopdt.yaml'))], log)
    # Before the package's code runs, a SIGINT is Python's own start-up: the interpreter's
    # site module (the ROS wheels re-exec it once, to set the library path) and the entry
    # script setuptools writes (it imports importlib.metadata, a tenth of a second, longer
    # on a busy machine). The delay counts from numpy's extension being loaded, which the
    # executables import only after estimation_nodes has taken over SIGINT.
    maps = Path(f'/proc/{proc.pid}/maps')
    deadline = time.monotonic() + 30.0
    while '_multiarray_umath' not in maps.read_text():
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.005)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    code = proc.wait(30)
    text = log.read_text()
    assert 'Traceback' not in text, text
    assert code == 0, (code, text)


def test_sigint_while_working_through_a_backlog_exits_cleanly(ros_domain: int,
                                                              tmp_path: Path) -> None:
    log = tmp_path / 'kalman.log'
    kalman = _started([str(node_executable('kalman')), '--ros-args', '--params-file',
                       str(config_file('kalman_fopdt.yaml'))], log)
    plant = subprocess.run(
        [str(node_executable('plant')), '--ros-args', '--params-file',
         str(config_file('plant_fopdt.yaml')), '-p', 'samples:=3000',
         '-p', 'real_time_factor:=1000.0', '-p', 'wait_for_subscribers:=1'],
        capture_output=True, text=True, timeout=120, env=dict(os.environ))
    assert plant.returncode == 0, plant.stderr
    kalman.send_signal(signal.SIGINT)  # it is still working through what it was sent
    code = kalman.wait(30)
    text = log.read_text()
    assert code == 0 and 'Traceback' not in text, (code, text)


def test_record_writes_chunk_crcs(ros_domain: int, tmp_path: Path) -> None:
    out = tmp_path / 'bag'
    record = _started([str(node_executable('record')), '--ros-args', '-p', f'output:={out}',
                       '-p', 'max_messages:=300', '-p', 'flush_period:=0.2'],
                      tmp_path / 'record.log')
    subprocess.run([str(node_executable('plant')), '--ros-args', '--params-file',
                    str(config_file('plant.yaml')), '-p', 'samples:=100',
                    '-p', 'real_time_factor:=20.0', '-p', 'wait_for_subscribers:=1',
                    '-p', 'wait_for_state_subscribers:=1'],
                   capture_output=True, timeout=120, env=dict(os.environ), check=True)
    assert record.wait(60) == 0
    with next(out.glob('*.mcap')).open('rb') as file:
        chunks = [r for r in StreamReader(file, emit_chunks=True, validate_crcs=True).records
                  if isinstance(r, Chunk)]
    assert chunks and all(chunk.uncompressed_crc != 0 for chunk in chunks)


def _mount_tmpfs(where: Path, size: str) -> bool:
    where.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={size}', 'tmpfs', str(where)],
                          capture_output=True)
    return done.returncode == 0


def test_record_on_a_full_disk_stops_in_one_line_and_keeps_what_was_flushed(
        ros_domain: int, tmp_path: Path) -> None:
    """Issue 8: record on a full disk gave two tracebacks."""
    small = tmp_path / 'small'
    if os.geteuid() != 0 or not _mount_tmpfs(small, '200k'):
        pytest.skip('needs root to mount a 200 kB tmpfs')
    try:
        out = small / 'bag'
        record = _started([str(node_executable('record')), '--ros-args', '-p', f'output:={out}',
                           '-p', 'flush_period:=0.1'], tmp_path / 'record.log')
        plant = subprocess.Popen(
            [str(node_executable('plant')), '--ros-args', '--params-file',
             str(config_file('plant.yaml')), '-p', 'samples:=20000',
             '-p', 'real_time_factor:=50.0', '-p', 'wait_for_subscribers:=1',
             '-p', 'wait_for_state_subscribers:=1'],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=dict(os.environ))
        code = record.wait(120)
        plant.send_signal(signal.SIGINT)
        plant.wait(30)
        text = (tmp_path / 'record.log').read_text()
        assert code == 1, text
        assert 'Traceback' not in text, text
        errors = [line for line in text.splitlines() if line.startswith('record: error:')]
        assert len(errors) == 1 and 'No space left on device' in errors[0], text
        info = bag_info(out)
        assert not info.complete and info.message_count > 300, info
    finally:
        subprocess.run(['umount', str(small)], check=False)


@pytest.mark.soak
def test_a_flood_at_10x_the_nominal_rate_for_60_s(ros_domain: int, tmp_path: Path,
                                                  figures: list[str]) -> None:
    """6000 tank samples in 60 s (100 Hz for Ts = 0.1 s) through a time-varying kalman."""
    kalman = _started([str(node_executable('kalman')), '--ros-args', '--params-file',
                       str(config_file('kalman.yaml'))], tmp_path / 'kalman.log')
    collector = Collector(ros_domain, 'flood')
    diagnostics: list[DiagnosticArray] = []
    collector.node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)

    def latest(key: str) -> str | None:
        for array in reversed(diagnostics):
            for pair in array.status[0].values:
                if pair.key == key:
                    return str(pair.value)
        return None

    def rss_kb() -> int:
        status = Path(f'/proc/{kalman.pid}/status').read_text()
        return int(next(line.split()[1] for line in status.splitlines()
                        if line.startswith('VmRSS:')))
    try:
        assert collector.spin_until(lambda: bool(diagnostics), 30.0), 'no kalman diagnostics'
        plant = subprocess.Popen(
            [str(node_executable('plant')), '--ros-args', '--params-file',
             str(config_file('plant.yaml')), '-p', 'samples:=6000',
             '-p', 'real_time_factor:=10.0', '-p', 'wait_for_subscribers:=1'],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=dict(os.environ))
        collector.spin_until(lambda: latest('samples') not in (None, '0'), 30.0)
        start_rss = rss_kb()
        peak = start_rss
        deadline = time.monotonic() + 120.0
        while plant.poll() is None and time.monotonic() < deadline:
            collector.spin_until(lambda: False, 1.0)
            peak = max(peak, rss_kb())
        assert plant.wait(30) == 0
        counted = ('samples', 'rejected_input', 'rejected_measurement', 'late')
        assert collector.spin_until(lambda: latest('samples') == '6000', 30.0), \
            {k: latest(k) for k in counted}
        growth_mb = (peak - start_rss) / 1024
        figures.append(f'flood: 6000 samples at 100 Hz; kalman RSS {start_rss / 1024:.1f} MB '
                       f'at the start, peak {peak / 1024:.1f} MB (+{growth_mb:.2f} MB); '
                       + ', '.join(f'{k} {latest(k)}' for k in counted))
        assert growth_mb < 20.0
        assert kalman.poll() is None, 'kalman ended'
        assert np.isfinite(float(latest('nis_mean') or 'nan'))
    finally:
        kalman.send_signal(signal.SIGINT)
        kalman.wait(30)
        collector.close()
    assert 'Traceback' not in (tmp_path / 'kalman.log').read_text()
