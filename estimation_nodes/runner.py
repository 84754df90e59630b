"""Start, spin and stop a node the same way for every executable of the package."""
from __future__ import annotations

import sys
from typing import Callable, Sequence

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from sysid.errors import SysidError

__all__ = ['EXIT_BAD_PARAMETERS', 'run']

EXIT_BAD_PARAMETERS = 2


def _one_line(err: BaseException) -> str:
    return ' '.join(str(err).split('\n')[0].split()) or type(err).__name__


def run(name: str, make_node: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """
    Init rclpy, build the node, spin until it is finished or stopped, and clean up.

    A node whose parameters are bad is not started: one line ``NAME: error: ...`` on stderr
    and exit code 2. SIGINT and SIGTERM end the spin normally. A node may set
    ``finished = True`` to stop by itself and ``exit_code`` to report a result.

    """
    try:
        rclpy.init(args=list(args) if args is not None else sys.argv)
    except Exception as err:  # rclpy raises RCLError for unreadable --params-file YAML
        print(f'{name}: error: cannot start: {_one_line(err)}', file=sys.stderr)
        return EXIT_BAD_PARAMETERS
    node = None
    try:
        try:
            node = make_node()
        except (SysidError, ParameterException) as err:
            print(f'{name}: error: {_one_line(err)}', file=sys.stderr)
            return EXIT_BAD_PARAMETERS
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not getattr(node, 'finished', False):
            executor.spin_once(timeout_sec=0.1)
        return int(getattr(node, 'exit_code', 0))
    except (KeyboardInterrupt, ExternalShutdownException):
        return int(getattr(node, 'exit_code', 0))
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
