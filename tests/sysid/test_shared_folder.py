"""Tests find shared/ through ESTIMATION_NODES_SHARED, else beside the repo (issue 22 item 7)."""
from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

from support import REPO

TESTS = Path(__file__).resolve().parent.parent


def _shared(env: dict[str, str]) -> str:
    done = subprocess.run([sys.executable, '-c', 'import support; print(support.SHARED)'],
                          cwd=TESTS, env=env, capture_output=True, text=True, check=True)
    return done.stdout.strip()


def test_shared_folder_from_the_environment(tmp_path: Path) -> None:
    # a colcon workspace: the repo is ws/src/estimation_nodes, shared/ is wherever it is
    env = {k: v for k, v in os.environ.items() if k != 'ESTIMATION_NODES_SHARED'}
    assert _shared(env) == str(REPO.parent / 'shared')
    assert _shared(dict(env, ESTIMATION_NODES_SHARED=str(tmp_path))) == str(tmp_path)
