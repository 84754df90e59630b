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


def _stop_during_start_up(signum: int, frame: object) -> None:
    sys.exit(0)


# Only in the installed executables (<prefix>/lib/estimation_nodes/NAME), not in a program
# that imports the package.
if Path(sys.argv[0]).parent.name == 'estimation_nodes' and \
        threading.current_thread() is threading.main_thread() and \
        signal.getsignal(signal.SIGINT) is signal.default_int_handler:
    signal.signal(signal.SIGINT, _stop_during_start_up)
