"""
A node imports only what it uses: no scipy, python-control, matplotlib or identification code.

Those are most of a node's start-up time and memory beyond a bare rclpy node (issue 9,
bench/NOTES.md). tests/sysid/test_startup_numerics.py checks that building the nodes'
estimators from their configs loads none of them either.
"""
from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = ('scipy', 'control', 'matplotlib', 'sysid.ident', 'sysid.bag', 'sysid.plots', 'rosbags')
# The CDR codec the nodes read and write their messages with: struct and numpy only.
LIGHT = ('sysid.bag', 'sysid.bag.cdr')


@pytest.mark.parametrize('node', ['kalman', 'observer'])
def test_node_module_imports_nothing_heavy(node: str) -> None:
    code = (f'import sys, estimation_nodes.{node}\n'
            f'print(sorted(m for m in sys.modules if m.startswith({HEAVY!r}) '
            f'and m not in {LIGHT!r}))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.strip().splitlines()[-1] == '[]'
