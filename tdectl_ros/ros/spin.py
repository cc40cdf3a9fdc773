"""
The executables' common ``main``, and spinning until SIGINT/SIGTERM with the safe command last.

:func:`run_node` is every node's ``main``: ``--help``, rclpy's start and
shutdown, and an invalid configuration as a one-line message with exit code 2.
:func:`spin_until_signal` serves the nodes that command a robot
(``controller``, ``command_guard``): an effort controller or a driver holds
the last command forever, so the safe one is published before the node goes
away.
"""

import io
import sys
from typing import Any, Callable, List, Optional, Tuple, Type

import rclpy
from rclpy.executors import ExternalShutdownException

__all__ = ['make_executor', 'run_node', 'spin_executor', 'spin_until_signal']


def make_executor(context: Any = None) -> Any:
    """
    Return rclpy's ``EventsExecutor`` when this rclpy has it, else a ``SingleThreadedExecutor``.

    The events executor dispatches callbacks without rebuilding a wait set for
    every one (the single-threaded executor's cost grows with every timer,
    subscription and service of every node it spins).
    """
    from rclpy.executors import SingleThreadedExecutor

    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:       # pragma: no cover - older rclpy
        return SingleThreadedExecutor(context=context)
    # It calls faulthandler.enable(), which needs a stderr with a file descriptor;
    # under a capturing runner (pytest's capsys) hand it the process's own.
    saved = sys.stderr
    try:
        if sys.__stderr__ is not None:
            sys.stderr = sys.__stderr__
        return EventsExecutor(context=context)
    except (io.UnsupportedOperation, ValueError):
        return SingleThreadedExecutor(context=context)
    finally:
        sys.stderr = saved


def spin_until_signal(node: Any, executor: Any) -> None:
    """
    Spin ``node`` until SIGINT/SIGTERM, then publish its safe effort.

    rclpy's own signal handlers would shut the context down before the node
    could publish, so :func:`main` initialises rclpy without them.  The
    handlers installed here only set a flag (an exception raised from a handler
    while rclpy is inside its C++ code surfaces as a ``RuntimeError``, not as
    ``KeyboardInterrupt``).  The bounded wait of each spin sees the flag within 0.1 s.
    """
    import signal

    stop: List[int] = []

    def _stop(signum, frame):
        stop.append(signum)

    previous = {sig: signal.signal(sig, _stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        while not stop and rclpy.ok(context=node.context):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if rclpy.ok(context=node.context) and hasattr(node, 'publish_safe_stop'):
            node.publish_safe_stop()


def spin_executor(node: Any) -> None:
    """Spin ``node`` on :func:`make_executor` until SIGINT/SIGTERM, then its safe stop."""
    executor = make_executor()
    executor.add_node(node)
    spin_until_signal(node, executor)


def run_node(args: Optional[List[str]], *, executable: str, table: Any, summary: str,
             factory: Callable[[], Any], run: Callable[[Any], None],
             errors: Tuple[Type[BaseException], ...], error_label: str = 'invalid configuration',
             own_signals: bool = False) -> int:
    """
    Run one node as an executable; return its exit code.

    ``--help`` prints the parameters of ``table`` (exit 0).  Otherwise rclpy is
    initialised (without its signal handlers when ``own_signals``: the node's
    ``run`` installs its own, see :func:`spin_until_signal`), ``factory()``
    builds the node and ``run(node)`` runs it; Ctrl-C ends it quietly, one of
    ``errors`` ends it with ``<executable>: <error_label>: <message>`` on stderr
    and exit code 2.  The node is destroyed and rclpy shut down in every case.
    """
    from tdectl_ros.ros.params import usage, wants_help

    if wants_help(args):
        print(usage(table, executable, summary))
        return 0
    if own_signals:
        from rclpy.signals import SignalHandlerOptions
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    else:
        rclpy.init(args=args)      # rclpy's SIGINT/SIGTERM handlers
    node = None
    code = 0
    try:
        node = factory()
        run(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except errors as err:
        sys.stderr.write(f'{executable}: {error_label}: {err}\n')
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
