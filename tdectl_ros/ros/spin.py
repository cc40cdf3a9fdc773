"""
The executables' common ``main``, and spinning until SIGINT/SIGTERM with the safe command last.

:func:`run_node` is every node's ``main``: ``--help``, rclpy's start and
shutdown, and an invalid configuration as a one-line message with exit code 2.
:func:`spin_until_signal` serves the nodes that command a robot
(``controller``, ``command_guard``): an effort controller or a driver holds
the last command forever, so the safe one is published before the node goes
away.
"""

import contextlib
import io
import os
import sys
import tempfile
import threading
from typing import Any, Callable, Iterator, List, Optional, Set, Tuple, Type

import rclpy
from rclpy.executors import ExternalShutdownException

__all__ = ['freeze_heap', 'make_executor', 'run_node', 'set_thread_priority', 'spin_executor',
           'spin_until_signal', 'ThreadPlacement']


def set_thread_priority(priority: int) -> Tuple[bool, str]:
    """
    Run the calling thread under ``SCHED_FIFO`` at ``priority``, or back to normal with 0.

    Returns ``(done, what)``: ``what`` names the policy in force, or why the
    request was refused (no ``CAP_SYS_NICE`` and no rtprio limit, an OS without
    ``SCHED_FIFO``).  Threads the calling thread starts afterwards inherit the
    policy; processes are started here from other threads (the planner's, the
    compile's), at normal priority.  The kernel's real-time throttling (95 %
    of each second by default) still leaves the other tasks a share of a core a
    runaway loop could otherwise take.
    """
    if not hasattr(os, 'sched_setscheduler'):      # pragma: no cover - not Linux
        return False, 'SCHED_FIFO is not available on this system'
    try:
        if priority > 0:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            return True, f'SCHED_FIFO priority {priority}'
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        return True, 'SCHED_OTHER'
    except (PermissionError, OSError) as err:
        return False, (f'SCHED_FIFO priority {priority} refused ({err.strerror or err}; '
                       'needs CAP_SYS_NICE or an rtprio limit, e.g. /etc/security/limits.conf '
                       '"@realtime - rtprio 99")')


class ThreadPlacement:
    """
    The calling thread alone on one CPU, the process's other threads off it (and back).

    :meth:`pin` puts the calling thread (the control thread) on ``cpu`` and
    every other thread of the process alive then (the DDS middleware's, the
    watchdog, a planner's sender and receiver) on the process's other allowed
    CPUs; threads those start later inherit their CPUs, threads the control
    thread starts later inherit ``cpu``.  :meth:`restore` gives every thread
    the CPUs the process had before.  Linux only (``/proc/self/task``).
    """

    def __init__(self) -> None:
        self.saved: Optional[Set[int]] = None

    def pin(self, cpu: int) -> Tuple[bool, str]:
        """Return ``(done, what)``: where the threads are, or why ``cpu`` was refused."""
        if not hasattr(os, 'sched_setaffinity'):      # pragma: no cover - not Linux
            return False, 'CPU affinity is not available on this system'
        allowed = os.sched_getaffinity(0)
        if cpu not in allowed:
            return False, (f'CPU {cpu} refused: this process may use CPUs '
                           f'{_cpu_list(allowed)} only')
        others = allowed - {cpu}
        try:
            os.sched_setaffinity(0, {cpu})
        except OSError as err:
            return False, f'CPU {cpu} refused ({err.strerror or err})'
        self.saved = allowed
        moved = self._others(others) if others else 0
        where = (f'{moved} other threads on CPU {_cpu_list(others)}' if others else
                 'the only CPU of the process: the other threads share it')
        return True, f'control thread on CPU {cpu}, {where}'

    def restore(self) -> None:
        """Give this thread and the others the CPUs the process had before :meth:`pin`."""
        if self.saved is None:
            return
        saved, self.saved = self.saved, None
        os.sched_setaffinity(0, saved)
        self._others(saved)

    @staticmethod
    def _others(cpus: Set[int]) -> int:
        me = threading.get_native_id()
        moved = 0
        for entry in os.listdir('/proc/self/task'):
            tid = int(entry)
            if tid == me:
                continue
            try:
                os.sched_setaffinity(tid, cpus)
                moved += 1
            except OSError:         # a thread that ended meanwhile
                pass
        return moved


def _cpu_list(cpus: Set[int]) -> str:
    return ', '.join(str(c) for c in sorted(cpus))


def freeze_heap(*, collect: bool = False) -> None:
    """
    Put the objects alive now out of the cyclic garbage collector's reach (``gc.freeze``).

    A full collection scans every tracked object, and a node process holds
    ~125 000 after its imports (rclpy, numpy, numba): in the controller one took
    94-107 ms (``gc.callbacks``, the anticipating phase of
    ``bench/bench_nodes.py``), 100 periods of a 1 kHz loop.  Frozen, the
    objects of the set-up are never scanned again; later collections see only
    what was made after.  ``collect`` first frees the garbage there is (a pause:
    for a moment before a loop runs); without it that garbage is kept.
    """
    import gc
    if collect:
        gc.collect()
    gc.freeze()


def make_executor(context: Any = None, *, events: bool = False) -> Any:
    """
    Return rclpy's ``SingleThreadedExecutor``, or its ``EventsExecutor`` when ``events``.

    ``TDECTL_EXECUTOR=events`` or ``=single`` overrides ``events``.  The events
    executor dispatches callbacks without rebuilding a wait set for every one
    (the one-process lock-step bring-up ran 1333 steps/s on it, 481 on the
    single-threaded one, ``docs/benchmarks.md``), but rclpy 7.1's is
    experimental and it stalls: a real-time controller process started a few
    seconds after another node process went away got its first joint state and
    then no timer or subscription callback for 15 s to over 120 s (2 of 4
    starts; its main thread waiting in ``spin_once``, only the watchdog thread
    publishing the safe command), never on the single-threaded executor (0 of
    5).  A node that commands a robot must not stall: the executables spin the
    single-threaded executor, except ``sim_robot`` (no robot; see its
    ``_run_until_done``) and the lock-step bring-up (no timer, no robot,
    bounded by its timeout), which take the events executor.
    """
    from rclpy.executors import SingleThreadedExecutor

    choice = os.environ.get('TDECTL_EXECUTOR', '')
    if choice == 'single' or (choice != 'events' and not events):
        return SingleThreadedExecutor(context=context)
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


def _one_line(text: str, limit: int = 600) -> str:
    text = ' '.join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + '...'


def _rcl_message(err: BaseException) -> str:
    """Return the first part of an rcl error (without its source locations)."""
    text = str(err).split(', at /')[0]
    return text.replace('failed to initialize rcl: ', '')


class _Held:
    text = ''


@contextlib.contextmanager
def _c_stderr_held() -> Iterator[_Held]:
    """Hold what C code writes to file descriptor 2 in the block (given back as ``.text``)."""
    held = _Held()
    try:
        fd = sys.__stderr__.fileno() if sys.__stderr__ is not None else 2
        saved = os.dup(fd)
    except (OSError, ValueError, io.UnsupportedOperation):
        yield held                       # no descriptor to hold (an embedded interpreter)
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            yield held
        finally:
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            held.text = tmp.read(65536).decode('utf-8', 'replace')


def _default_name(factory: Callable[..., Any]) -> str:
    import inspect
    try:
        param = inspect.signature(factory).parameters.get('node_name')
    except (TypeError, ValueError):
        param = None
    return str(param.default) if param is not None and isinstance(param.default, str) else ''


def run_node(args: Optional[List[str]], *, executable: str, table: Any, summary: str,
             factory: Callable[[], Any], run: Callable[[Any], None],
             errors: Tuple[Type[BaseException], ...], error_label: str = 'invalid configuration',
             own_signals: bool = False, node_name: Optional[str] = None) -> int:
    """
    Run one node as an executable; return its exit code.

    ``--help`` prints the parameters of ``table`` (exit 0).  Otherwise every
    ``--params-file`` is read and must configure the node
    (:func:`tdectl_ros.ros.rosargs.check_params_files`; ``node_name``
    defaults to the factory's ``node_name`` default), then the DDS discovery
    profile is chosen (:func:`tdectl_ros.ros.discovery.use_discovery_profile`),
    rclpy is initialised (without its signal handlers when ``own_signals``: the node's
    ``run`` installs its own, see :func:`spin_until_signal`), ``factory()``
    builds the node and ``run(node)`` runs it; Ctrl-C ends it quietly.  A
    parameter file that does not configure the node, arguments rcl refuses,
    one of ``errors`` or an ``OSError`` end it with
    ``<executable>: <error_label>: <message>`` on one line of stderr and exit
    code 2.  The node is destroyed and rclpy shut down in every case.
    """
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    from tdectl_ros.core.errors import ConfigError
    from tdectl_ros.ros.params import usage, wants_help
    from tdectl_ros.ros.rosargs import check_params_files, check_sections

    def fail(label: str, message: str) -> int:
        sys.stderr.write(f'{executable}: {label}: {_one_line(message)}\n')
        return 2

    if wants_help(args):
        print(usage(table, executable, summary))
        return 0
    name = node_name or _default_name(factory)
    try:
        ros_args, files = check_params_files(sys.argv if args is None else args, name)
    except ConfigError as err:
        return fail('invalid configuration', str(err))
    from tdectl_ros.ros.discovery import use_discovery_profile
    use_discovery_profile()     # before the first participant: see tdectl_ros.ros.discovery
    try:
        with _c_stderr_held() as held:
            if own_signals:
                from rclpy.signals import SignalHandlerOptions
                rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
            else:
                rclpy.init(args=args)      # rclpy's SIGINT/SIGTERM handlers
    except _rclpy.UnknownROSArgsError as err:
        return fail('invalid arguments', f'unknown ROS arguments {err} after --ros-args')
    except _rclpy.RCLError as err:       # rcl's own log line of it is dropped: one line here
        return fail('invalid arguments', _rcl_message(err))
    sys.stderr.write(held.text)
    node = None
    code = 0
    try:
        node = factory()
        freeze_heap(collect=True)      # the set-up's objects: never scanned again
        fqn = node.get_fully_qualified_name()
        if files and fqn != ros_args.fqn(name):
            check_sections(files, fqn)    # a remap this module does not read
        run(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError as err:
        code = fail('invalid configuration', str(err))
    except errors as err:
        code = fail(error_label, str(err))
    except OSError as err:
        where = f'{err.filename}: ' if err.filename else ''
        code = fail(error_label, f'{where}{err.strerror or err}')
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
