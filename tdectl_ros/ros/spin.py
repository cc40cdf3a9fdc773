"""
Spinning a node until SIGINT/SIGTERM and leaving the safe command on the wire.

Used by the nodes that command a robot (``controller``, ``command_guard``):
an effort controller or a driver holds the last command forever, so the safe
one is published before the node goes away.
"""

import io
import sys
from typing import Any, List

import rclpy
from rclpy.executors import ExternalShutdownException

__all__ = ['make_executor', 'spin_until_signal']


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
