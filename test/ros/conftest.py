"""
Fixtures of the node tests: a private rclpy Context per test, ROS kept local.

``.ci/run`` exports a unique ``ROS_DOMAIN_ID`` per run; when the tests are
started otherwise, one is derived from the process id so parallel runs of
other checkouts do not see each other's topics.
"""

import gc
import os
import time

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))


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
        gc.unfreeze()


#: Default bound of a wait for something that must happen, in wall-clock seconds.  Generous:
#: a wait returns as soon as its condition holds, so the bound only matters when the
#: test is about to fail, and a loaded machine (the other core busy, a child process
#: still importing or compiling) must not make a correct node fail.
WAIT = 60.0


@pytest.fixture
def spin_until():
    """Return :func:`_spin_until`."""
    return _spin_until


@pytest.fixture
def spin_for():
    """Return :func:`_spin_for`."""
    return _spin_for


def _spin_until(executor, predicate, *, timeout=WAIT, poll=0.01):
    """
    Spin ``executor`` until ``predicate()`` holds; return whether it did.

    Bounded by ``timeout`` seconds of wall-clock time (``time.monotonic``), never
    by a number of spins: one spin returns early on every callback, so a count
    bounds nothing in time.  ``poll`` is the longest single wait.
    """
    deadline = time.monotonic() + timeout
    while not predicate():
        left = deadline - time.monotonic()
        if left <= 0.0:
            return bool(predicate())
        executor.spin_once(timeout_sec=min(poll, left))
    return True


def _spin_for(executor, seconds, *, poll=0.01):
    """
    Spin ``executor`` for ``seconds`` of wall-clock time (a window in which nothing may happen).

    For the negative checks (``nothing is published while inactive``): the window is
    a duration, however many callbacks run in it.
    """
    deadline = time.monotonic() + seconds
    while True:
        left = deadline - time.monotonic()
        if left <= 0.0:
            return
        executor.spin_once(timeout_sec=min(poll, left))
