"""
The command guard in process: forwarding, clamping, sequence numbers, the timeout.

A 'controller' node publishes commands to the guard's input, a 'driver' node
records what the guard forwards; the guard's timeout is measured on the
arrival times of the driver's messages (steady clock).
"""

import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from geometry_msgs.msg import Vector3  # noqa: E402, I100
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402

from tdectl_ros import wire  # noqa: E402
from tdectl_ros.core import ConfigError  # noqa: E402
from tdectl_ros.ros.guard_node import CommandGuardNode  # noqa: E402

IN, OUT = '/test/guard_in', '/test/guard_out'


class GuardHarness:
    """The guard, a peer node publishing to its input and recording its output."""

    def __init__(self, ctx, spin_until, msg_type, **params):
        self._spin = spin_until
        overrides = {'guard.input_topic': IN, 'guard.output_topic': OUT,
                     'guard.timeout': 0.02, **params}
        self.guard = CommandGuardNode(context=ctx, parameter_overrides=[
            Parameter(k, value=v) for k, v in overrides.items()])
        self.peer = rclpy.create_node('peer', context=ctx)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.peer.create_publisher(msg_type, IN, qos)
        self.got = []        # (steady ns, message)
        self.peer.create_subscription(msg_type, OUT,
                                      lambda m: self.got.append((time.monotonic_ns(), m)), qos)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.guard)
        self.ex.add_node(self.peer)
        assert self.spin_until(lambda: self.pub.get_subscription_count() == 1 and
                               self.guard.pub.get_subscription_count() == 1)

    def spin_until(self, predicate, **kw):
        """Spin until ``predicate()`` holds (wall clock, ``timeout=``); return whether it held."""
        return self._spin(self.ex, predicate, poll=0.002, **kw)

    def close(self):
        self.ex.shutdown()
        self.guard.destroy_node()
        self.peer.destroy_node()


def efforts(values, seq):
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=wire.command_label(0, seq), size=len(values),
                                          stride=len(values))]
    msg.data = [float(v) for v in values]
    return msg


@pytest.fixture
def effort_guard(ctx, spin_until):
    h = GuardHarness(ctx, spin_until, Float64MultiArray)
    yield h
    h.close()


def test_forwards_clamped_efforts_and_drops_repeats(effort_guard):
    h = effort_guard
    h.pub.publish(efforts([3.0, -40.0], 1))        # joint 2 beyond the guard's -16
    assert h.spin_until(lambda: len(h.got) == 1)
    assert list(h.got[0][1].data) == [3.0, -16.0]
    assert h.guard.counters['clamped'] == 1
    h.pub.publish(efforts([5.0, 5.0], 1))          # the same sequence number again
    h.pub.publish(efforts([6.0, 6.0], 0))          # an older one
    h.pub.publish(efforts([1.0], 2))               # wrong length
    h.pub.publish(efforts([float('nan'), 1.0], 3))  # not finite
    h.pub.publish(efforts([7.0, 7.0], 4))
    assert h.spin_until(lambda: len(h.got) == 2)
    assert list(h.got[1][1].data) == [7.0, 7.0]
    c = h.guard.counters
    assert (c['dropped'], c['rejected']) == (2, 2)


def test_safe_command_within_the_timeout_when_commands_stop(effort_guard):
    h = effort_guard
    for seq in range(1, 20):
        h.pub.publish(efforts([2.0, -3.0], seq))
        h.ex.spin_once(timeout_sec=0.001)
    assert h.spin_until(lambda: any(list(m.data) == [0.0, 0.0] for _, m in h.got))
    # From the guard's receipt of the last command (its own steady-clock time) to the
    # peer's receipt of the zero: the timeout plus at most a few check periods (1 ms)
    # and callback latency.  (Not from the peer's receipt of the last forwarded
    # command: in one executor that callback can run late, after the guard's.)
    # A stall of this process longer than the timeout while it was still feeding
    # commands makes the guard send zero in between, correctly; the zero that
    # matters is the first one after the last command forwarded (the guard's
    # output arrives in the order it was published).

    def zero_after_last():
        data = [list(m.data) for _, m in h.got]
        last = max(i for i, d in enumerate(data) if d == [2.0, -3.0])
        return next((h.got[i][0] for i in range(last + 1, len(data))
                     if data[i] == [0.0, 0.0]), None)

    assert h.spin_until(lambda: zero_after_last() is not None)
    last_in = h.guard._last_ns
    latency = (zero_after_last() - last_in) * 1e-9
    assert 0.02 <= latency <= 0.02 + 0.03, latency
    assert h.guard.stale and h.guard.counters['timeouts'] >= 1
    # a restarted controller counts from 1 again: accepted after the timeout
    h.pub.publish(efforts([1.0, 1.0], 1))
    assert h.spin_until(lambda: list(h.got[-1][1].data) == [1.0, 1.0])
    assert not h.guard.stale


def test_a_stuck_publisher_repeating_one_command_is_timed_out(effort_guard):
    h = effort_guard
    h.pub.publish(efforts([2.0, 2.0], 5))
    assert h.spin_until(lambda: len(h.got) == 1)
    end = time.monotonic() + 0.1
    while time.monotonic() < end:            # the same message, over and over
        h.pub.publish(efforts([2.0, 2.0], 5))
        h.ex.spin_once(timeout_sec=0.001)
    assert h.guard.stale
    assert list(h.got[-1][1].data) == [0.0, 0.0]


def test_force_is_bounded_and_zeroed_on_timeout(ctx, spin_until):
    h = GuardHarness(ctx, spin_until, Vector3,
                     **{'guard.message': 'vector3', 'guard.max_force': 1.5})
    try:
        h.pub.publish(Vector3(x=3.0, y=0.0, z=4.0))          # |F| = 5 N
        assert h.spin_until(lambda: h.got)
        f = h.got[0][1]
        np.testing.assert_allclose([f.x, f.y, f.z], [0.9, 0.0, 1.2])   # 5 N scaled to 1.5 N
        assert h.spin_until(lambda: (h.got[-1][1].x, h.got[-1][1].y, h.got[-1][1].z)
                            == (0.0, 0.0, 0.0))
    finally:
        h.close()


def test_omni_feedback_relay_needs_omni_msgs(ctx):
    try:
        import omni_msgs.msg  # noqa: F401
    except ImportError:
        with pytest.raises(ConfigError, match='guard.message: omni_feedback needs the '
                                              'omni_msgs package'):
            CommandGuardNode(context=ctx, parameter_overrides=[
                Parameter('guard.message', value='omni_feedback')])
    else:  # pragma: no cover - a workspace with omni_msgs
        node = CommandGuardNode(context=ctx, parameter_overrides=[
            Parameter('guard.message', value='omni_feedback')])
        assert type(node.safe_message()).__name__ == 'OmniFeedback'
        node.destroy_node()
