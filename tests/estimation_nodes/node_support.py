"""Helpers for tests that run the installed nodes (needs rclpy; tests/estimation_nodes only)."""
from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

import pytest

from estimation_nodes.pipeline import executable

from support import REPO

PREFIX = Path(sys.prefix)


def node_executable(name: str) -> Path:
    """Return the installed executable of a node; fail clearly if the package is not installed."""
    path = executable(name)
    if not path.exists():
        pytest.fail(f'{path} is missing: install the package first (make install)')
    return path


def run_node(name: str, *ros_args: str, timeout: float = 60.0,
             args: tuple[str, ...] = ()) -> subprocess.CompletedProcess[str]:
    """Run an installed node to completion with --ros-args and return its result."""
    cmd = [str(node_executable(name)), *args]
    if ros_args:
        cmd += ['--ros-args', *ros_args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ))


def config_file(name: str) -> Path:
    """Return a params file shipped in config/."""
    return REPO / 'config' / name

