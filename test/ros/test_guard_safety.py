"""
The command guard against unlabelled repeats, mixed upstreams, and with a deadman.

In process, a private Context: 'controller' nodes publish to the guard's
input, a 'driver' node records what the guard forwards (with its steady
arrival time).  Waits are wall-clock bounded; the windows in which something
must keep happening are wall-clock durations.

* Unlabelled input (no layout, a label that is not tdectl's, no sequence
  number, every force message) is timed out by arrival and content: the same
  values are fresh for ``guard.timeout`` from their first arrival, no longer.
  Before, a stuck publisher repeating one such command was forwarded 100 % of
  the time and never timed out.
* Two publishers on the input: refused, the safe command instead (before: 600
  of 601 forwarded commands flipped by 20 N m between the two).
* ``guard.deadman_topic``: force only while pressed and fresh.
"""

import time

import pytest

rclpy = pytest.importorskip('rclpy')

from geometry_msgs.msg import Vector3  # noqa: E402, I100
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import Joy  # noqa: E402
from std_msgs.msg import Bool, Float64MultiArray, MultiArrayDimension  # noqa: E402

from tdectl_ros import wire  # noqa: E402
from tdectl_ros.core import ConfigError  # noqa: E402
from tdectl_ros.ros.guard_node import CommandGuardNode  # noqa: E402

IN, OUT, DEADMAN = '/test/guard_in', '/test/guard_out', '/test/deadman'
TIMEOUT = 0.02
QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


class Rig:
    """The guard, upstream publishers, a deadman publisher and the driver's record."""

    def __init__(self, ctx, msg_type=Float64MultiArray, **params):
        overrides = {'guard.input_topic': IN, 'guard.output_topic': OUT,
                     'guard.timeout': TIMEOUT, **params}
        self.guard = CommandGuardNode(context=ctx, parameter_overrides=[
            Parameter(k, value=v) for k, v in overrides.items()])
        self.ctx = ctx
        self.msg_type = msg_type
        self.driver = rclpy.create_node('driver', context=ctx)
        self.got = []        # (steady ns, values)
        self.driver.create_subscription(msg_type, OUT, self._record, QOS)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.guard)
        self.ex.add_node(self.driver)
        self.upstreams = []

    def _record(self, m):
        values = list(m.data) if isinstance(m, Float64MultiArray) else [m.x, m.y, m.z]
        self.got.append((time.monotonic_ns(), values))

    def upstream(self, name='controller'):
        node = rclpy.create_node(name, context=self.ctx)
        self.ex.add_node(node)
        pub = node.create_publisher(self.msg_type, IN, QOS)
        self.upstreams.append(node)
        assert self.spin_until(lambda: self.guard.sub.get_publisher_count() ==
                               len(self.upstreams) and self.guard.pub.get_subscription_count())
        return node, pub

    def spin_until(self, predicate, limit=60.0):
        end = time.monotonic() + limit
        while not predicate() and time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.002)
        return predicate()

    def feed(self, seconds, make, pubs):
        """Publish ``make(k)`` on each of ``pubs`` in turn for ``seconds`` (about 1 kHz)."""
        end = time.monotonic() + seconds
        k = 0
        while time.monotonic() < end:
            for pub in pubs:
                pub.publish(make(k, pub))
            k += 1
            self.ex.spin_once(timeout_sec=0.001)

    def close(self):
        self.ex.shutdown()
        for node in [self.guard, self.driver, *self.upstreams]:
            node.destroy_node()


def efforts(values, label=None):
    msg = Float64MultiArray()
    if label is not None:
        msg.layout.dim = [MultiArrayDimension(label=label, size=len(values), stride=len(values))]
    msg.data = [float(v) for v in values]
    return msg


@pytest.fixture
def rig(ctx):
    r = Rig(ctx)
    yield r
    r.close()


@pytest.mark.parametrize('label', [None, 'hello, not a label', 'stamp_ns=5', 'seq=3'])
def test_an_unlabelled_repeated_command_is_stale_after_the_timeout(rig, label):
    _, pub = rig.upstream()
    first = time.monotonic_ns()
    rig.feed(0.3, lambda k, p: efforts([4.0, -4.0], label), [pub])
    assert rig.spin_until(lambda: rig.got and rig.got[-1][1] == [0.0, 0.0])
    held = [t for t, v in rig.got if v == [4.0, -4.0]]
    assert held, 'the first arrival is fresh'
    # forwarded only within the timeout of the values' first arrival at the guard (+ delivery)
    since = rig.guard._same_since_ns
    assert first <= since and (held[-1] - since) * 1e-9 <= TIMEOUT + 0.05, held[-1] - since
    assert rig.guard.counters['repeated'] > 10 * rig.guard.counters['forwarded'] / 10
    assert rig.guard.stale and rig.guard.counters['timeouts'] == 1
    zeros = [t for t, v in rig.got if v == [0.0, 0.0] and t > held[-1]]
    assert zeros and (zeros[0] - held[0]) * 1e-9 <= TIMEOUT + 0.1


def test_unlabelled_commands_that_change_are_forwarded(rig):
    _, pub = rig.upstream()
    rig.feed(0.2, lambda k, p: efforts([1e-3 * k, 0.0]), [pub])
    assert rig.spin_until(lambda: len(rig.got) >= 50)
    assert rig.guard.counters['repeated'] == 0 and not rig.guard.stale
    assert all(v != [0.0, 0.0] or t == rig.got[0][0] for t, v in rig.got[1:-5])


def test_a_repeated_force_is_stale_after_the_timeout(ctx):
    r = Rig(ctx, Vector3, **{'guard.message': 'vector3'})
    try:
        _, pub = r.upstream()
        r.feed(0.3, lambda k, p: Vector3(x=1.0, y=0.5, z=0.0), [pub])
        assert r.spin_until(lambda: r.got and r.got[-1][1] == [0.0, 0.0, 0.0])
        held = [t for t, v in r.got if v == [1.0, 0.5, 0.0]]
        assert held and (held[-1] - held[0]) * 1e-9 <= TIMEOUT + 0.05
        assert r.guard.counters['repeated'] > 0
    finally:
        r.close()


def test_two_upstream_publishers_are_refused(rig):
    _, a = rig.upstream('controller_a')
    seq = {}

    def labelled(k, pub):
        seq[pub] = seq.get(pub, 0) + 1
        value = 10.0 if pub is a else -10.0
        return efforts([value, value], wire.command_label(0, seq[pub]))

    rig.feed(0.1, labelled, [a])
    assert rig.spin_until(lambda: rig.got and rig.got[-1][1] == [10.0, 10.0])
    _, b = rig.upstream('controller_b')          # matched: the guard sees two publishers
    forwarded = rig.guard.counters['forwarded']
    rig.feed(0.3, labelled, [a, b])
    assert rig.spin_until(lambda: rig.got and rig.got[-1][1] == [0.0, 0.0])
    assert [-10.0, -10.0] not in [v for _, v in rig.got]   # not one of the second upstream
    assert rig.guard.counters['forwarded'] == forwarded    # nor of the first, while mixed
    assert rig.guard.counters['refused'] > 100
    assert 'publishers on /test/guard_in' in rig.guard.fault
    # the second one goes away: the first one's fresh commands are forwarded again
    node_b = rig.upstreams.pop()
    rig.ex.remove_node(node_b)
    node_b.destroy_node()
    assert rig.spin_until(lambda: rig.guard.sub.get_publisher_count() == 1)
    rig.feed(0.05, labelled, [a])
    assert rig.spin_until(lambda: rig.got[-1][1] == [10.0, 10.0])
    assert rig.guard.fault == ''


def test_mixed_upstreams_can_be_allowed(ctx):
    r = Rig(ctx, **{'guard.allow_multiple_publishers': True})
    try:
        _, a = r.upstream('controller_a')
        _, b = r.upstream('controller_b')
        r.feed(0.1, lambda k, p: efforts([1e-3 * k + (1.0 if p is a else -1.0), 0.0]), [a, b])
        assert r.spin_until(lambda: len(r.got) >= 20)
        assert r.guard.counters['refused'] == 0
    finally:
        r.close()


class Deadman:
    """A deadman publisher (Bool or Joy) on the rig's executor."""

    def __init__(self, rig, msg_type=Bool):
        self.node = rclpy.create_node('stylus', context=rig.ctx)
        rig.ex.add_node(self.node)
        self.pub = self.node.create_publisher(msg_type, DEADMAN, QOS)
        self.msg_type = msg_type
        assert rig.spin_until(lambda: rig.guard.deadman_sub.get_publisher_count() == 1)

    def message(self, pressed, button=0):
        if self.msg_type is Bool:
            return Bool(data=pressed)
        buttons = [0, 0, 0]
        buttons[button] = 1 if pressed else 0
        return Joy(buttons=buttons)


def _labelled():
    count = [0]

    def make(k, pub):
        count[0] += 1
        return efforts([3.0, 3.0], wire.command_label(0, count[0]))
    return make


@pytest.fixture
def deadman_rig(ctx):
    r = Rig(ctx, **{'guard.deadman_topic': DEADMAN, 'guard.deadman_timeout': 0.1})
    yield r
    r.close()


def test_the_deadman_gates_the_force_pressed_and_fresh(deadman_rig):
    r = deadman_rig
    _, pub = r.upstream()
    stylus = Deadman(r)
    make = _labelled()
    # never pressed: nothing of the controller reaches the driver
    r.feed(0.1, make, [pub])
    assert [3.0, 3.0] not in [v for _, v in r.got] and r.guard.counters['deadman'] > 0
    # pressed (a stream of presses): forwarded
    r.feed(0.1, lambda k, p: stylus.pub.publish(stylus.message(True)) or make(k, p), [pub])
    assert r.spin_until(lambda: r.got and r.got[-1][1] == [3.0, 3.0])
    assert r.guard.deadman_ok()
    # released: the safe command within a few check periods, nothing forwarded
    stylus.pub.publish(stylus.message(False))
    assert r.spin_until(lambda: not r.guard.deadman_ok())    # the guard has the release
    forwarded = r.guard.counters['forwarded']
    r.feed(0.1, make, [pub])
    assert r.spin_until(lambda: r.got[-1][1] == [0.0, 0.0])
    assert r.guard.counters['forwarded'] == forwarded and 'deadman' in r.guard.fault
    # pressed once, then no more deadman messages: stale after deadman_timeout
    stylus.pub.publish(stylus.message(True))
    published = time.monotonic_ns()
    r.feed(0.3, make, [pub])
    pressed = r.guard._deadman_ns                            # its arrival at the guard
    forwarded = [t for t, v in r.got if v == [3.0, 3.0] and t > published]
    assert forwarded, 'forwarded while the press is fresh'
    assert (forwarded[-1] - pressed) * 1e-9 <= 0.1 + 0.05
    assert r.got[-1][1] == [0.0, 0.0]


def test_a_joy_button_with_no_age_limit_needs_its_publisher(ctx):
    r = Rig(ctx, **{'guard.deadman_topic': DEADMAN, 'guard.deadman_message': 'joy',
                    'guard.deadman_button': 1, 'guard.deadman_timeout': 0.0})
    try:
        _, pub = r.upstream()
        stylus = Deadman(r, Joy)
        make = _labelled()
        stylus.pub.publish(stylus.message(True, button=0))     # the other button
        r.feed(0.05, make, [pub])
        assert [3.0, 3.0] not in [v for _, v in r.got]
        stylus.pub.publish(stylus.message(True, button=1))     # an event: pressed, held
        r.feed(0.3, make, [pub])
        assert r.got[-1][1] == [3.0, 3.0]                      # no age limit: still forwarded
        r.ex.remove_node(stylus.node)
        stylus.node.destroy_node()                             # the driver went away
        assert r.spin_until(lambda: r.guard.deadman_sub.get_publisher_count() == 0)
        r.feed(0.05, make, [pub])
        assert r.spin_until(lambda: r.got[-1][1] == [0.0, 0.0])
    finally:
        r.close()


def test_the_omni_button_deadman_needs_omni_msgs(ctx):
    try:
        import omni_msgs.msg  # noqa: F401
    except ImportError:
        with pytest.raises(ConfigError, match='guard.deadman_message: omni_button needs the '
                                              'omni_msgs package'):
            CommandGuardNode(context=ctx, parameter_overrides=[
                Parameter('guard.deadman_topic', value='/phantom/button'),
                Parameter('guard.deadman_message', value='omni_button')])
    else:  # pragma: no cover - a workspace with omni_msgs
        from omni_msgs.msg import OmniButtonEvent
        from tdectl_ros.ros.guard_node import deadman_pressed
        from tdectl_ros.core.modes import DeadmanMessage
        kind = DeadmanMessage.OMNI_BUTTON
        assert deadman_pressed(kind, 0, OmniButtonEvent(grey_button=1, white_button=0))
        assert not deadman_pressed(kind, 1, OmniButtonEvent(grey_button=1, white_button=0))
