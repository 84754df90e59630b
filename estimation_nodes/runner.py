"""Start, spin and stop a node the same way for every executable of the package."""
from __future__ import annotations

import signal
import sys
from typing import Any, Callable, Sequence

import numpy as np
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos_overriding_options import InvalidQosOverridesError
from rclpy.utilities import ok, try_shutdown

from estimation_nodes.executor import make_executor
from sysid.errors import SysidError
from sysid.io.config import parameters_section, read_params_document

__all__ = ['EXIT_BAD_PARAMETERS', 'fail_start', 'run']

EXIT_BAD_PARAMETERS = 2


def _one_line(err: BaseException) -> str:
    return ' '.join(str(err).split('\n')[0].split()) or type(err).__name__


def _unreadable_params_file(args: Sequence[str]) -> str | None:
    """Check --params-file arguments before rcl does, to say what is wrong in one line."""
    for flag, path in zip(args, args[1:]):
        if flag != '--params-file':
            continue
        try:
            document = read_params_document(path)
            for key, section in document.items():
                parameters_section(f'params file {path}', str(key), section)
        except SysidError as err:  # the reader contract's one line, naming the file
            return str(err)
        mixed = _mixed_list(document)
        if mixed:
            return (f'params file {path}: {mixed[0]} mixes integers and decimals {mixed[1]!r}; '
                    'write every number of a list with a decimal point (ROS 2 needs one type '
                    'per list)')
    return None


def _mixed_list(node: Any, name: str = '') -> tuple[str, list[Any]] | None:
    if isinstance(node, dict):
        for key, value in node.items():
            found = _mixed_list(value, f'{name}.{key}' if name else str(key))
            if found:
                return found
    elif isinstance(node, list):
        kinds = {type(v) for v in node}
        if int in kinds and float in kinds:
            return name.split('ros__parameters.')[-1], node
    return None


def fail_start(node: Node, name: str, message: str) -> None:
    """Report a start-up failure (not a parameter error) in one line; stop with exit code 1."""
    print(f'{name}: error: {message}', file=sys.stderr)
    node.finished = True  # type: ignore[attr-defined]
    node.exit_code = 1  # type: ignore[attr-defined]


def run(name: str, make_node: Callable[[Sequence[str]], Node],
        args: Sequence[str] | None = None) -> int:
    """
    Init rclpy, build the node, spin until it is finished or stopped, and clean up.

    ``make_node`` always gets the command line: every node checks the params files it names
    by the same rules (estimation_nodes.params.params_files_from_args); a node that could
    be built without it would skip them without a word. A node whose parameters are bad
    is not started: one line ``NAME: error: ...`` on stderr and exit code 2. SIGINT and
    SIGTERM end the spin normally. A node may set ``finished = True`` to stop by itself
    and ``exit_code`` to report a result.

    """
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)  # see estimation_nodes
    try:
        return _run(name, make_node, args)
    except KeyboardInterrupt:  # before rclpy handles SIGINT (during its init)
        return 0


def _run(name: str, make_node: Callable[[Sequence[str]], Node], args: Sequence[str] | None) -> int:
    argv = list(args) if args is not None else sys.argv
    problem = _unreadable_params_file(argv)
    if problem:
        print(f'{name}: error: {problem}', file=sys.stderr)
        return EXIT_BAD_PARAMETERS
    try:
        rclpy.init(args=argv)
    except Exception as err:  # rclpy raises RCLError for unreadable --params-file YAML
        print(f'{name}: error: cannot start: {_one_line(err)}', file=sys.stderr)
        return EXIT_BAD_PARAMETERS
    node = None
    try:
        # Made before the node: a node prints its start-up line at the end of its
        # construction, and a SIGINT sent on that line must not land inside the executor's
        # own construction (rclpy then complains from a half-made executor's __del__).
        executor = make_executor()
        try:
            node = make_node(argv)
        except (SysidError, ParameterException, InvalidQosOverridesError) as err:
            print(f'{name}: error: {_one_line(err)}', file=sys.stderr)
            return EXIT_BAD_PARAMETERS
        except _rclpy.RCLError as err:  # before RuntimeError, of which it is a subclass
            if not ok():  # SIGINT during construction: the context is shut down
                return 0
            print(f'{name}: error: {_one_line(err)}', file=sys.stderr)
            return EXIT_BAD_PARAMETERS
        except RuntimeError as err:  # rclpy's message for a qos_overrides value it cannot read
            if 'QoS override' not in str(err):
                raise
            print(f'{name}: error: {_one_line(err)}', file=sys.stderr)
            return EXIT_BAD_PARAMETERS
        except (np.linalg.LinAlgError, FloatingPointError, OverflowError, MemoryError) as err:
            # sysid checks values and sizes first; this is what slips past those checks.
            print(f'{name}: error: the parameters give a numerically unusable model: '
                  f'{type(err).__name__}: {_one_line(err)}', file=sys.stderr)
            return EXIT_BAD_PARAMETERS
        executor.add_node(node)
        while ok() and not getattr(node, 'finished', False):
            try:
                executor.spin_once(timeout_sec=0.1)
            except _rclpy.RCLError:
                # A SIGINT shuts the context down while the wait set is in use; that is a
                # normal stop. An RCLError while the context is still valid is not.
                if ok():
                    raise
        return int(getattr(node, 'exit_code', 0))
    except (KeyboardInterrupt, ExternalShutdownException):
        return int(getattr(node, 'exit_code', 0))
    finally:
        if node is not None:
            node.destroy_node()
        try:
            try_shutdown()
        except _rclpy.RCLError:
            # rclpy's SIGINT handler may shut the context down between try_shutdown's
            # check and its shutdown ("rcl_shutdown already called"): a normal stop.
            if ok():
                raise
