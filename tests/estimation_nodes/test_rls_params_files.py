"""
The rls node follows the params-file rules of every other node (issue 22 item 7).

A file with no section for it stops it with one line naming the sections (rcl would ignore
the whole file, and rls would run on defaults without a word); a shared ``/**`` file
(config/tank.yaml, or ``/**`` with only Ts and noise.R) is read for what rls uses and the
rest is ignored with one info line, as plant, kalman and observer do.
"""
from __future__ import annotations

from pathlib import Path

from startup import start_and_stop

from node_support import config_file, run_node

STARTED = 'ARX(1, 1)'  # the rls node's start line


def test_a_file_without_an_rls_section_stops_rls(ros_domain: int, tmp_path: Path) -> None:
    other = tmp_path / 'kalman_only.yaml'
    other.write_text('kalman:\n  ros__parameters:\n    Ts: 0.2\n')
    result = run_node('rls', '--params-file', str(other), timeout=30)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and 'no section of params file' in lines[0], result.stderr
    assert '/rls' in lines[0] and 'kalman' in lines[0]


def test_rls_reads_the_shared_tank_file(ros_domain: int) -> None:
    code, log = start_and_stop('rls', STARTED, '--params-file', str(config_file('tank.yaml')))
    assert code == 0, log
    assert 'Ts = 0.1 s' in log and 'ignoring' in log and 'model.A' in log, log
    assert 'unknown parameter' not in log


def test_rls_reads_a_wildcard_section_with_ts_and_noise_r(ros_domain: int,
                                                          tmp_path: Path) -> None:
    shared = tmp_path / 'shared.yaml'
    shared.write_text('/**:\n  ros__parameters:\n    Ts: 0.2\n    noise:\n      R: [0.01]\n')
    code, log = start_and_stop('rls', STARTED, '--params-file', str(shared))
    assert code == 0, log
    assert 'Ts = 0.2 s' in log and 'noise.R' in log, log


def test_a_typo_in_the_rls_section_still_stops_it(ros_domain: int, tmp_path: Path) -> None:
    typo = tmp_path / 'typo.yaml'
    typo.write_text('/**:\n  ros__parameters:\n    Ts: 0.2\n'
                    'rls:\n  ros__parameters:\n    forgeting: 0.9\n')
    result = run_node('rls', '--params-file', str(typo), timeout=30)
    assert result.returncode == 2, result.stderr
    assert "unknown parameter 'forgeting' for node 'rls'" in result.stderr
