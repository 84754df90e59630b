"""
replay on damaged bags (issue 25 item 5) and far log times (item 15): refused in one line
with exit 1, or played in part with warnings that count what was skipped (allow_damaged).
"""
from __future__ import annotations

from pathlib import Path
import shutil
import sys

import numpy as np
import pytest

from sysid.bag.writing import write_joint_state_bag

from node_support import REPO, run_node

sys.path.insert(0, str(REPO / 'tests' / 'sysid'))
from bag_faults import chunked_bag, flip_in_chunk  # noqa: E402


def _last_error(stderr: str) -> str:
    return stderr.strip().splitlines()[-1]


@pytest.fixture(scope='module')
def flipped_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Issue 25: a flip in chunk 2 of 13 played 262 of 6000 messages with exit 0."""
    bag = chunked_bag(tmp_path_factory.mktemp('bags') / 'flipped')
    flip_in_chunk(next(bag.glob('*.mcap')), 2)
    return bag


def test_replay_refuses_a_damaged_bag(ros_domain: int, flipped_bag: Path) -> None:
    done = run_node('replay', '-p', f'bag:={flipped_bag}', '-p', 'rate:=1000.0')
    assert done.returncode == 1 and 'Traceback' not in done.stderr
    last = _last_error(done.stderr)
    assert last.startswith('replay: error: bag ') and 'is damaged' in last
    assert 'chunk 2 of 13' in last and '462 messages' in last and 'allow_damaged' in last


def test_replay_plays_what_it_can_when_allowed(ros_domain: int, flipped_bag: Path) -> None:
    done = run_node('replay', '-p', f'bag:={flipped_bag}', '-p', 'rate:=1000.0',
                    '-p', 'allow_damaged:=true')
    assert done.returncode == 0, done.stderr
    assert 'playing the 5538 messages that can be read' in done.stderr
    assert 'playing 5538 messages on 2 topics' in done.stderr


def test_replay_reads_a_file_named_twice_once(ros_domain: int, tmp_path: Path) -> None:
    bag = chunked_bag(tmp_path / 'twice', samples=200, chunks=2)
    meta = bag / 'metadata.yaml'
    meta.write_text(meta.read_text().replace('  - twice.mcap\n', '  - twice.mcap\n' * 2))
    done = run_node('replay', '-p', f'bag:={bag}', '-p', 'rate:=1000.0')
    assert done.returncode == 1 and 'names twice.mcap 2 times' in _last_error(done.stderr)
    done = run_node('replay', '-p', f'bag:={bag}', '-p', 'rate:=1000.0',
                    '-p', 'allow_damaged:=true')
    assert done.returncode == 0 and 'playing 400 messages' in done.stderr


def test_replay_refuses_a_log_time_years_away(ros_domain: int, tmp_path: Path) -> None:
    """Issue 25 item 15: one log time in 2038 made replay wait 24 days."""
    t = 1.7e9 + np.arange(50) * 0.1
    bag = write_joint_state_bag(tmp_path / 'far', {
        '/plant/input': (np.r_[t, 2.14e9], ['u'], np.ones(51))})
    done = run_node('replay', '-p', f'bag:={bag}', timeout=30.0)
    assert done.returncode == 1 and 'Traceback' not in done.stderr
    last = _last_error(done.stderr)
    assert 'logged far from the others (first: /plant/input at 2037-' in last
    assert 'the other 50 span' in last and 'allow_damaged' in last
    done = run_node('replay', '-p', f'bag:={bag}', '-p', 'allow_damaged:=true', timeout=30.0)
    assert done.returncode == 0 and 'skipped them' in done.stderr
    assert 'playing 50 messages' in done.stderr
    shutil.rmtree(bag)
