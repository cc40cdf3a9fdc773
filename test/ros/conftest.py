"""
Fixtures of the node tests: a private rclpy Context per test, ROS kept local.

``.ci/run`` exports a unique ``ROS_DOMAIN_ID`` per run; when the tests are
started otherwise, one is derived from the process id so parallel runs of
other checkouts do not see each other's topics.
"""

import gc
import os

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


@pytest.fixture
def spin_until():
    """Return :func:`_spin_until`."""
    return _spin_until


def _spin_until(executor, predicate, *, max_iterations=2000, timeout_sec=0.01):
    """
    Spin ``executor`` until ``predicate()`` holds; return whether it did.

    Bounded: at most ``max_iterations`` waits of ``timeout_sec`` each.
    """
    for _ in range(max_iterations):
        if predicate():
            return True
        executor.spin_once(timeout_sec=timeout_sec)
    return predicate()
