"""Start an installed node until it logs its start line, then stop it (tests/estimation_nodes)."""
from __future__ import annotations

import os
import signal
import subprocess
import time

from node_support import node_executable


def start_and_stop(executable: str, started: str, *ros_args: str,
                   timeout: float = 30.0) -> tuple[int, str]:
    """
    Start an installed node; SIGINT it once a log line contains ``started``.

    Returns the exit code and the whole log (stdout and stderr). A node that stops by itself
    (a refused parameter: exit 2) returns at once; one that never logs ``started`` is
    stopped after ``timeout`` seconds.

    """
    proc = subprocess.Popen([str(node_executable(executable)), '--ros-args', *ros_args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ))
    assert proc.stdout is not None
    log = []
    deadline = time.monotonic() + timeout
    for line in proc.stdout:
        log.append(line)
        if started in line or time.monotonic() > deadline:
            proc.send_signal(signal.SIGINT)
            break
    try:
        log.append(proc.communicate(timeout=15)[0])
    except subprocess.TimeoutExpired:
        proc.kill()
        log.append(proc.communicate()[0])
    return proc.returncode, ''.join(log)
