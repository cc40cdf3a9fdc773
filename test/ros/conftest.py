"""
Fixtures of the node tests: a private rclpy Context per test, ROS kept local.

``.ci/run`` exports a unique ``ROS_DOMAIN_ID`` per run; when the tests are
started otherwise, one is derived from the process id so parallel runs of
other checkouts do not see each other's topics.
"""

import contextlib
import gc
import os
import queue
import signal
import subprocess
import sys
import threading
import time
import types

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))


@pytest.fixture(scope='session', autouse=True)
def compiled_kernels():
    """
    Fill the compiled kernels' on-disk cache once, before the first node test runs.

    A node process starts on the CPython kernels and, when the cache is cold, compiles
    the numba ones in a child process of its own (README, "the first start"): 17-30 s
    of CPU per process, 106 s with the other core busy.  On a fresh machine the first
    real-time tests of this folder would each pay that compile beside the 1 kHz loops
    they judge; seen: the cut-link test's loop at 84 % non-zero commands after the link
    came back (aim 90 %) with a busy core and a cold cache, 100 % with the cache warm.
    The cold start has its own measurements (``bench/bench_startup.py``) and a node
    test of the switch (``test_controller_node.py``); here the kernels are compiled
    once, in a child, as a node would.
    """
    from tdectl_ros.core.backend import numba_module
    from tdectl_ros.core.laws import all_laws
    if numba_module() is None:
        return
    laws = [a for name, spec in all_laws().items() if spec.kernel is not None
            for a in ('--law', name)]
    subprocess.run([sys.executable, '-m', 'tdectl_ros.core.warm', '--group', 'step',
                    '--group', 'plant', *laws], check=True, timeout=900,
                   stdout=subprocess.DEVNULL)


@pytest.fixture
def ctx():
    """
    Yield an initialised private Context; shut it down afterwards.

    The garbage of earlier tests is collected first and what survives is frozen
    (``gc.freeze``) for the test: by this point of a full run the test process
    holds ~250 000 objects, and a full collection inside a test (measured: up to
    221 ms, nodes and contexts of earlier tests being finalised) stalls every
    node the test runs in this process, longer than the 20-200 ms timeouts the
    tests check.  A node's own process carries no such heap.
    """
    rclpy = pytest.importorskip('rclpy')
    from rclpy.context import Context

    gc.collect()
    gc.freeze()
    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)
        context.destroy()   # the DDS participant too, not at garbage collection
        gc.unfreeze()


#: Default bound of a wait for something that must happen, in wall-clock seconds.  Generous:
#: a wait returns as soon as its condition holds, so the bound only matters when the
#: test is about to fail, and a loaded machine (the other core busy, a child process
#: still importing or compiling) must not make a correct node fail.
WAIT = 60.0

#: Bound of a wait for the first message (or the first entity) of a node process the
#: test has just started: its imports and its kernels' cold numba compile come first,
#: and that compile took up to 106 s on this 2-core machine with the other core busy.
FIRST_WAIT = 120.0

#: Interval between two states a feeding helper publishes, wall-clock seconds.
FEED_PERIOD = 0.002


@pytest.fixture
def wait_bounds():
    """Return the wait bounds, s: ``wait`` (:data:`WAIT`) and ``first`` (:data:`FIRST_WAIT`)."""
    return types.SimpleNamespace(wait=WAIT, first=FIRST_WAIT)


@pytest.fixture
def controller_until():
    """Return :func:`_controller_until`."""
    return _controller_until


@contextlib.contextmanager
def _controller_until(params_file, overrides, needle, *, timeout=FIRST_WAIT):
    """
    Run the controller node as a process until it logs a line holding ``needle``.

    Yields ``(proc, line)``: the process, still running, and that line (the
    wait is bounded by ``timeout``, wall clock; a process that exits before
    fails the test with its output).  The process gets SIGTERM on exit.
    """
    cmd = [sys.executable, '-m', 'tdectl_ros.ros.controller_node', '--ros-args',
           '--params-file', str(params_file)]
    for override in overrides:
        cmd += ['-p', override]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ))
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
    said = []
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not any(needle in x for x in said):
            try:
                said.append(lines.get(timeout=0.5))
            except queue.Empty:
                assert proc.poll() is None, ''.join(said)
        line = next((x for x in said if needle in x), None)
        assert line is not None, ''.join(said)
        yield proc, line
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


@pytest.fixture
def spin_until():
    """Return :func:`_spin_until`."""
    return _spin_until


@pytest.fixture
def spin_for():
    """Return :func:`_spin_for`."""
    return _spin_for


@pytest.fixture
def feed_until():
    """Return :func:`_feed_until`."""
    return _feed_until


@pytest.fixture
def feed_for():
    """Return :func:`_feed_for`."""
    return _feed_for


def _spin_until(executor, predicate, *, timeout=WAIT, poll=0.01):
    """
    Spin ``executor`` until ``predicate()`` holds; return whether it did.

    Bounded by ``timeout`` seconds of wall-clock time (``time.monotonic``), never
    by a number of spins: one spin returns early on every callback, so a count
    bounds nothing in time.  ``poll`` is the longest single wait, the same in
    every spin (see :func:`_feed_until` for why), so the bound may be passed by
    up to one ``poll``.
    """
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() >= deadline:
            return bool(predicate())
        executor.spin_once(timeout_sec=poll)
    return True


def _spin_for(executor, seconds, *, poll=0.01):
    """
    Spin ``executor`` for ``seconds`` of wall-clock time (a window in which nothing may happen).

    For the negative checks (``nothing is published while inactive``): the window is
    a duration, however many callbacks run in it (at least ``seconds``, at most one
    ``poll`` more: every spin waits the same ``poll``, see :func:`_feed_until`).
    """
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=poll)


def _feed_until(executor, publish, predicate, *, timeout=WAIT, period=FEED_PERIOD,
                poll=FEED_PERIOD / 2):
    """
    Call ``publish()`` every ``period`` s while spinning, until ``predicate()`` holds.

    Returns whether it held.  Bounded by ``timeout`` seconds of wall-clock time;
    the states are paced by the clock too (one per ``period``, never a burst to
    catch up after a stall), and the predicate is checked after every callback,
    so the wait ends as soon as it holds.  ``executor`` is anything with
    ``spin_once(timeout_sec=...)``.

    Every spin waits the same ``poll``: rclpy's executor starts a new wait (and
    drops the callbacks already found ready) whenever ``spin_once`` is called
    with other arguments than the last time, and a new wait lists the timers
    before the subscriptions, so a timeout that changed from call to call left
    the controller's 1 kHz timer, ready at every wait on a busy machine, the only
    callback that ever ran: the states fed were never taken.
    """
    now = time.monotonic()
    deadline, due = now + timeout, now
    while not predicate():
        now = time.monotonic()
        if now >= deadline:
            return bool(predicate())
        if now >= due:
            publish()
            due = now + period
        executor.spin_once(timeout_sec=poll)
    return True


def _feed_for(executor, publish, seconds, *, period=FEED_PERIOD):
    """
    Call ``publish()`` every ``period`` s while spinning, for ``seconds`` of wall-clock time.

    For the negative checks under input (``inactive: nothing is published
    however many states arrive``): a window of time, one state per ``period``.
    """
    _feed_until(executor, publish, lambda: False, timeout=seconds, period=period)
