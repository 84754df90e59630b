"""
replay says what it waits for while it waits (issue 22 item 7).

With ``wait_for_subscribers`` set and nobody listening, it used to log ``playing N
messages`` and then wait ``wait_timeout`` seconds in silence before it exited 1. Now it
names the topics that lack subscribers, with their counts, every few seconds of the wait.
"""
from __future__ import annotations

from node_support import run_node
from support import REPO

BAG = REPO / 'bags' / 'tank_step'


def test_replay_names_the_topics_it_waits_for(ros_domain: int) -> None:
    result = run_node('replay', '-p', f'bag:={BAG}', '-p', 'wait_for_subscribers:=1',
                      '-p', 'wait_timeout:=7.0', timeout=40)
    assert result.returncode == 1, result.stderr
    waiting = [line for line in result.stderr.splitlines() if 'still waiting for' in line]
    # at 1 s and then every 5 s of the 7 s: two lines before the one that gives up
    assert len(waiting) == 2, result.stderr
    for line in waiting:
        assert '/plant/state (0 of 1)' in line and '/plant/measurement (0 of 1)' in line, line
        assert 's left' in line, line
    assert 'timed out after 7.0 s' in result.stderr
