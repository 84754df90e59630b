"""
ROS 2 layer of estimation_nodes: thin rclpy nodes over the sysid library.

Importing it makes a SIGINT that arrives while the executables are still importing their
modules (numpy, scipy and rclpy take seconds on a busy machine) a quiet exit with code 0,
like a SIGINT later on; :func:`estimation_nodes.runner.run` puts Python's own handler back
before it starts rclpy.
"""
from pathlib import Path
import signal
import sys
import threading
from typing import Any


def _stop_during_start_up(signum: int, frame: Any) -> None:
    if _importing(frame):
        # Raised inside a C extension's initialization (rclpy's, numpy's), the exit would
        # become an ImportError with a traceback: leave once that import is done.
        signal.signal(signal.SIGALRM, _stop_during_start_up)
        signal.setitimer(signal.ITIMER_REAL, 0.05)
        return
    sys.exit(0)


def _importing(frame: Any) -> bool:
    while frame is not None:
        if frame.f_code.co_filename.startswith('<frozen importlib'):
            return True
        frame = frame.f_back
    return False


# Only in the installed executables (<prefix>/lib/estimation_nodes/NAME), not in a program
# that imports the package.
if Path(sys.argv[0]).parent.name == 'estimation_nodes' and \
        threading.current_thread() is threading.main_thread() and \
        signal.getsignal(signal.SIGINT) is signal.default_int_handler:
    signal.signal(signal.SIGINT, _stop_during_start_up)
