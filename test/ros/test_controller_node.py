"""
In-process tests of the controller node: one private Context, wall-clock bounded waits.

Most tests use the PD law with a constant zero reference and ``kd = 0``, so
the expected command is a hand calculation: ``u = clip(-kp * q)``.  The loop
primes its delay line with the first joint state after activation, so the
first command answers the second state.
"""

import math

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from lifecycle_msgs.msg import State, Transition  # noqa: E402, I100
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

from tdectl_ros import wire  # noqa: E402
from tdectl_ros.core import build_disturbance, build_model, Config, Plant  # noqa: E402
from tdectl_ros.ros.controller_node import ControllerNode  # noqa: E402

PD = {'law': 'pd', 'reference.type': 'constant', 'reference.offset': [0.0, 0.0],
      'gains.kp': [10.0, 20.0], 'gains.kd': [0.0, 0.0]}


class Harness:
    """A controller plus a 'driver' node that publishes states and records commands."""

    def __init__(self, ctx, overrides, spin_until, feed_until):
        self._spin = spin_until
        self._feed = feed_until
        self.ctrl = ControllerNode(
            context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        self.driver = rclpy.create_node('driver', context=ctx)
        self.js_pub = self.driver.create_publisher(JointState, '/joint_states', 10)
        self.commands = []
        self.labels = []
        self.states = []

        def on_command(m):
            self.commands.append(list(m.data))
            self.labels.append(m.layout.dim[0].label if m.layout.dim else '')

        self.driver.create_subscription(
            Float64MultiArray, '/effort_controller/commands', on_command,
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.driver.create_subscription(Float64MultiArray, '/tde_controller/state',
                                        lambda m: self.states.append(m), 100)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.ctrl)
        self.executor.add_node(self.driver)
        if self.ctrl.command_pub is not None:
            assert self.spin_until(lambda: (self.js_pub.get_subscription_count() >= 1 and
                                            self.ctrl.command_pub.get_subscription_count() >= 1))

    def publish(self, names, positions, velocities=(), efforts=()):
        msg = JointState()
        msg.header.stamp = self.driver.get_clock().now().to_msg()
        msg.name = list(names)
        msg.position = [float(v) for v in positions]
        msg.velocity = [float(v) for v in velocities]
        msg.effort = [float(v) for v in efforts]
        self.js_pub.publish(msg)

    def spin_until(self, predicate, **kw):
        return self._spin(self.executor, predicate, **kw)

    def feed_until(self, names, positions, predicate, **kw):
        """Publish a state every ~2 ms (wall clock) until ``predicate()`` holds (``timeout=``)."""
        return self._feed(self.executor, lambda: self.publish(names, positions), predicate, **kw)

    def feed_for(self, names, positions, seconds):
        """Publish a state every ~2 ms (wall clock) for ``seconds``, spinning."""
        self.feed_until(names, positions, lambda: False, timeout=seconds)

    def call(self, srv_type, name, request):
        client = self.driver.create_client(srv_type, name)
        assert self.spin_until(client.service_is_ready)
        future = client.call_async(request)
        assert self.spin_until(future.done)
        return future.result()

    def close(self):
        self.executor.shutdown()
        self.ctrl.destroy_node()
        self.driver.destroy_node()


@pytest.fixture
def harness(ctx, request, spin_until, feed_until):
    overrides = dict(PD)
    overrides.update(getattr(request, 'param', {}))
    h = Harness(ctx, overrides, spin_until, feed_until)
    yield h
    h.close()


NAMES = ['joint1', 'joint2']


def test_no_command_before_the_first_joint_states(harness, spin_for):
    # ~100 timer periods (0.1 s) pass with no input: nothing may be published.
    spin_for(harness.executor, 0.1)
    assert harness.commands == []
    assert harness.ctrl.counters['commands'] == 0
    assert harness.ctrl.diagnostics_status().message.startswith('waiting')
    assert harness.feed_until(NAMES, [0.1, 0.2], lambda: harness.commands)
    # PD, zero reference: u = -kp q = [-10 * 0.1, -20 * 0.2].
    np.testing.assert_allclose(harness.commands[0], [-1.0, -4.0], rtol=1e-12)
    # every command carries the stamp it answers and an increasing sequence number
    parsed = [wire.parse_command_label(lbl) for lbl in harness.labels]
    assert all(p is not None and p[0] > 0 for p in parsed)
    seqs = [p[1] for p in parsed]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)


def test_autostart_closes_the_loop_and_reports_the_backend(harness):
    assert harness.ctrl.lifecycle_state == 'active'
    values = {kv.key: kv.value for kv in harness.ctrl.diagnostics_status().values}
    assert values['lifecycle'] == 'active'
    # the node starts on the CPython kernels at once and, with the .[fast] extra, switches
    # to the compiled ones (the same numbers) at a period boundary once they are loaded
    from tdectl_ros.core.backend import numba_module
    want = 'numba' if numba_module() is not None else 'python'
    assert values['backend'] in ('python', want)
    ctrl = harness.ctrl
    assert harness.feed_until(NAMES, [0.1, 0.2],
                              lambda: ctrl.loop.controller.backend == want and
                              len(harness.commands) > 3, timeout=120.0)
    values = {kv.key: kv.value for kv in ctrl.diagnostics_status().values}
    assert values['backend'] == want


def test_joints_mapped_by_name_shuffled_with_extras(harness):
    names = ['elbow_extra', 'joint2', 'wrist_extra', 'joint1']
    positions = [7.0, 0.2, float('nan'), 0.1]    # NaN in an unused joint does not matter
    assert harness.feed_until(names, positions, lambda: len(harness.commands) >= 3)
    # joint1 = 0.1, joint2 = 0.2 -> u = [-10 * 0.1, -20 * 0.2] in configured order.
    np.testing.assert_allclose(harness.commands[-1], [-1.0, -4.0], rtol=1e-12)
    assert harness.ctrl.counters['rejected'] == 0


@pytest.mark.parametrize('harness', [{'gains.kp': [2e5, 3e4],    # just below Mbar / L^2
                                      'safety.max_joint_speed': [1e308, 1e308]}],
                         indirect=True)
def test_limits_never_exceeded_on_the_wire(harness):
    lo, hi = np.array([-16.0, -16.0]), np.array([15.0, 15.0])
    inputs = [[1e300, -1e300], [-1e-3, 1e-3], [3.0, -2.0], [-1e308, 1e308], [0.0, 0.0]]
    for q in inputs:
        n = len(harness.commands)
        assert harness.feed_until(['joint2', 'joint1'], q[::-1],
                                  lambda: len(harness.commands) >= n + 2)
    u = np.array(harness.commands)
    assert np.all(np.isfinite(u))
    assert np.all(u >= lo) and np.all(u <= hi)
    # Both limits (asymmetric: -16 / +15) are reached, so the clip is really exercised.
    assert (u == hi).any() and (u == lo).any()


@pytest.mark.parametrize('harness', [{'safety.joint_state_timeout': 0.02}], indirect=True)
def test_timeout_gives_zero_effort_then_recovers(harness):
    q = [0.1, 0.2]
    assert harness.feed_until(NAMES, q, lambda: len(harness.commands) >= 5)
    assert harness.commands[-1] == pytest.approx([-1.0, -4.0])
    # Input stops: within the timeout (20 ms) plus a tick, the safe effort (0) goes out.
    counters = harness.ctrl.loop.state.counters
    assert harness.spin_until(lambda: harness.commands[-1] == [0.0, 0.0]
                              and counters.timeouts == 1)
    assert 'stale' in harness.ctrl.diagnostics_status().message
    # Input returns: the law resumes from the measurement.
    assert harness.feed_until(NAMES, q, lambda: harness.commands[-1] != [0.0, 0.0])
    assert harness.commands[-1] == pytest.approx([-1.0, -4.0])
    assert harness.ctrl.diagnostics_status().message == 'running'
    assert harness.ctrl.loop.state.counters.timeouts == 1


def test_nan_and_wrong_length_input_rejected_and_counted(harness, spin_for):
    harness.publish(NAMES, [float('nan'), 0.2])       # non-finite position
    harness.publish(NAMES, [0.1])                     # wrong length
    harness.publish(['joint1', 'joint3'], [0.1, 0.2])                # joint2 missing
    harness.publish(NAMES, [0.1, 0.2], [1.0])         # velocity wrong length
    assert harness.spin_until(lambda: harness.ctrl.counters['rejected'] == 4)
    spin_for(harness.executor, 0.02)               # ~20 timer periods more
    assert harness.commands == []                  # nothing reached the law
    values = {kv.key: kv.value for kv in harness.ctrl.diagnostics_status().values}
    assert values['rejected_messages'] == '4'
    assert 'JointState.velocity' in values['node_error']   # the last of the four


def test_zero_stamps_after_stamped_states_are_rejected(harness):
    assert harness.feed_until(NAMES, [0.1, 0.2], lambda: len(harness.commands) >= 2)
    msg = JointState()
    msg.name, msg.position = NAMES, [0.1, 0.2]          # header.stamp left at zero
    for _ in range(5):
        harness.js_pub.publish(msg)
    assert harness.spin_until(lambda: harness.ctrl.loop.state.counters.zero_stamps == 5)


def test_invalid_parameter_update_refused_with_reason(harness):
    ctrl = harness.ctrl
    # a gain that would make the law bang-bang within one period
    result = ctrl.set_parameters([Parameter('gains.kd', value=[1000.0, 1.0])])[0]
    assert not result.successful
    assert 'gains.kd[0]: expected a value below Mbar/L = 250' in result.reason
    # a gain outside its absolute range, whatever the other gains (issue: kd := 1e300)
    result = ctrl.set_parameters([Parameter('gains.kd', value=[1e300, 1e300])])[0]
    assert not result.successful
    assert 'gains.kd: expected values >= 0.0 and <= 100000.0' in result.reason
    result = ctrl.set_parameters([Parameter('gains.k1', value=[-1.0, 2.0])])[0]
    assert not result.successful
    assert 'gains.k1' in result.reason and '> 0.0' in result.reason
    result = ctrl.set_parameters([Parameter('gains.kp', value=[1.0])])[0]
    assert not result.successful and 'expected 2 values' in result.reason
    result = ctrl.set_parameters([Parameter('gains.mu', value=1.0)])[0]
    assert not result.successful and 'gains.mu' in result.reason
    assert list(ctrl.get_parameter('gains.kp').value) == [10.0, 20.0]


@pytest.mark.parametrize('harness', [{'safety.gain_ramp_time': 0.0}], indirect=True)
def test_valid_gain_update_swapped_in_at_next_cycle(harness):
    q = [0.1, 0.2]
    assert harness.feed_until(NAMES, q, lambda: len(harness.commands) >= 2)
    result = harness.ctrl.set_parameters([Parameter('gains.kp', value=[30.0, 5.0])])[0]
    assert result.successful
    # Pending until the top of the next cycle: the law still has the old gains.
    np.testing.assert_array_equal(harness.ctrl.loop.controller.params.kp, [10.0, 20.0])
    assert harness.feed_until(NAMES, q, lambda: harness.commands[-1] == pytest.approx(
        [-3.0, -1.0]))
    np.testing.assert_array_equal(harness.ctrl.loop.controller.params.kp, [30.0, 5.0])
    assert harness.ctrl.loop.config.gains.kp == (30.0, 5.0)


@pytest.mark.parametrize('name, value', [
    ('joints', ['a', 'b']), ('limits.effort_max', [100.0, 100.0]),
    ('limits.effort_min', [-1.0, -1.0]), ('law', 'proposed'), ('control_period', 0.002),
    ('io.command_topic', '/other'), ('safety.joint_state_timeout', 10.0),
    ('safety.max_joint_speed', [1e6, 1e6]), ('use_sim_time', True),
    ('loop.jitter_tolerance', 0.0),
])
def test_read_only_parameters_cannot_change(harness, name, value):
    result = harness.ctrl.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful
    assert 'read-only' in result.reason
    assert harness.ctrl.describe_parameter(name).read_only


def test_descriptors_carry_unit_range_and_choices(harness):
    d = harness.ctrl.describe_parameter('gains.mu')
    assert d.floating_point_range[0].from_value == 0.0
    assert d.floating_point_range[0].to_value == 1.0
    assert '> 0.0, < 1.0' in d.description          # open bounds stated in the text
    d = harness.ctrl.describe_parameter('options.compensation')
    assert 'derived' in d.description and 'paper' in d.description
    assert '[s]' in harness.ctrl.describe_parameter('safety.joint_state_timeout').description
    # Node defaults are the table's, which are config/recommended.yaml's.
    assert list(harness.ctrl.get_parameter('gains.j').value) == [50.0, 50.0]


@pytest.mark.parametrize('harness', [{'loop.autostart': False}], indirect=True)
def test_no_autostart_waits_unconfigured(harness):
    assert harness.ctrl.lifecycle_state == 'unconfigured'
    assert harness.ctrl.loop is None
    response = harness.call(SetBool, '/tde_controller/set_enabled', SetBool.Request(data=True))
    assert response.success and harness.ctrl.lifecycle_state == 'active'


def test_set_enabled_service_is_the_lifecycle(harness):
    q = [0.1, 0.2]
    assert harness.feed_until(NAMES, q, lambda: len(harness.commands) >= 2)
    response = harness.call(SetBool, '/tde_controller/set_enabled', SetBool.Request(data=False))
    assert response.success and harness.ctrl.lifecycle_state == 'inactive'
    assert harness.spin_until(lambda: harness.commands[-1] == [0.0, 0.0])
    n = len(harness.commands)
    harness.feed_for(NAMES, q, 0.06)               # 30 states over 0.06 s ...
    assert len(harness.commands) == n              # ... inactive: publishes nothing more
    assert 'inactive' in harness.ctrl.diagnostics_status().message
    response = harness.call(SetBool, '/tde_controller/set_enabled', SetBool.Request(data=True))
    assert response.success and harness.ctrl.lifecycle_state == 'active'
    assert harness.feed_until(NAMES, q, lambda: harness.commands[-1] != [0.0, 0.0])
    assert harness.commands[-1] == pytest.approx([-1.0, -4.0])


def _lifecycle(harness, transition_id):
    req = ChangeState.Request()
    req.transition = Transition(id=transition_id)
    return harness.call(ChangeState, '/tde_controller/change_state', req).success


def _state(harness):
    return harness.call(GetState, '/tde_controller/get_state', GetState.Request()).current_state


@pytest.mark.parametrize('harness', [{'loop.autostart': False,
                                      'safety.joint_state_timeout': 1.0}], indirect=True)
def test_lifecycle_transitions_through_the_services(harness):
    q = [0.1, 0.2]
    assert _state(harness).id == State.PRIMARY_STATE_UNCONFIGURED
    assert _lifecycle(harness, Transition.TRANSITION_CONFIGURE)
    assert _state(harness).id == State.PRIMARY_STATE_INACTIVE
    assert harness.spin_until(lambda: harness.ctrl.command_pub.get_subscription_count() >= 1)
    harness.feed_for(NAMES, q, 0.06)               # configured, inactive: nothing out
    assert harness.commands == []
    assert _lifecycle(harness, Transition.TRANSITION_ACTIVATE)
    assert harness.feed_until(NAMES, q, lambda: len(harness.commands) >= 3)
    assert harness.commands[-1] == pytest.approx([-1.0, -4.0])
    # deactivate: the safe effort goes out, then nothing more
    assert _lifecycle(harness, Transition.TRANSITION_DEACTIVATE)
    assert harness.spin_until(lambda: harness.commands[-1] == [0.0, 0.0])
    n = len(harness.commands)
    harness.feed_for(NAMES, q, 0.06)
    assert len(harness.commands) == n
    # activate again: the law restarts from the measurement, no jump in the hand value
    assert _lifecycle(harness, Transition.TRANSITION_ACTIVATE)
    assert harness.feed_until(NAMES, q, lambda: harness.commands[-1] != [0.0, 0.0])
    assert harness.commands[-1] == pytest.approx([-1.0, -4.0])
    # shutdown leaves the safe effort on the wire
    assert _lifecycle(harness, Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert harness.spin_until(lambda: harness.commands[-1] == [0.0, 0.0])
    assert harness.ctrl.lifecycle_state == 'finalized'


def test_state_topic_layout(harness):
    assert harness.feed_until(NAMES, [0.1, 0.2], lambda: harness.states)
    msg = harness.states[-1]
    signals, joints = wire.parse_labels(msg.layout.dim[0].label, msg.layout.dim[1].label)
    assert signals == wire.STATE_SIGNALS and joints == ('joint1', 'joint2')
    data = np.array(msg.data).reshape(len(wire.STATE_SIGNALS), 2)
    row = dict(zip(wire.STATE_SIGNALS, data))
    np.testing.assert_array_equal(row['q'], [0.1, 0.2])
    np.testing.assert_allclose(row['u'], [-1.0, -4.0])
    np.testing.assert_array_equal(row['error'], [0.1, 0.2])
    assert math.isnan(row['theta_hat'][0])      # PD has no adaptive bound: NaN, not 0
    np.testing.assert_array_equal(row['effort_max'], [15.0, 15.0])


def _stamped(k_ns, q):
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(k_ns), 1_000_000_000)
    msg.name = ['joint1', 'joint2']
    msg.position = [float(v) for v in q]
    return msg


@pytest.mark.parametrize('harness', [{'loop.stamp_source': 'header'}], indirect=True)
def test_law_steps_at_sample_stamps_and_skips_stale_ones(harness):
    # Driven by hand (subscription callback, then the timer callback), so the stamps
    # are exact.  PD with kd = 0: u = -kp q; what matters here is when the law steps.
    ctrl = harness.ctrl
    loop = ctrl.loop
    base = 10 ** 12
    for k, q in enumerate(([0.1, 0.1], [0.11, 0.1])):
        ctrl._on_joint_state(_stamped(base + (k + 1) * 1_000_000, q))
        ctrl._on_timer()
    assert loop.state.counters.steps == 1                   # the first one primes
    assert loop.state.law_ns == 1_000_000                   # t = stamp - first stamp
    # An older stamp (out of order) is not a new measurement: the command is held.
    ctrl._on_joint_state(_stamped(base + 1_500_000, [0.9, 0.9]))
    ctrl._on_timer()
    assert loop.state.counters.steps == 1 and loop.state.counters.out_of_order == 1
    np.testing.assert_allclose(loop.state.last_u, [-1.1, -2.0])
    # A newer one is stepped over its interval (here 3 ms after the previous).
    ctrl._on_joint_state(_stamped(base + 5_000_000, [0.13, 0.1]))
    ctrl._on_timer()
    assert loop.state.counters.steps == 2
    assert loop.state.law_ns == 4_000_000


def test_integer_list_for_a_float_parameter_is_a_clear_error(ctx):
    from tdectl_ros.core import ConfigError
    with pytest.raises(ConfigError, match=r'gains.k1: expected a float\[\] value '
                                          r'\(write 2.0, not 2\)'):
        ControllerNode(context=ctx, parameter_overrides=[Parameter('gains.k1', value=[1, 2])])


def test_unknown_parameter_in_the_overrides_is_a_clear_error(ctx):
    from tdectl_ros.core import ConfigError
    with pytest.raises(ConfigError, match=r'gains.kk2: unknown parameter \(did you mean '
                                          r"'gains.k2'\?\)"):
        ControllerNode(context=ctx, parameter_overrides=[Parameter('gains.kk2',
                                                                   value=[1.0, 2.0])])


def test_two_joint_state_publishers_are_refused(harness):
    assert harness.feed_until(NAMES, [0.1, 0.2], lambda: len(harness.commands) >= 2)
    other = harness.driver.create_publisher(JointState, '/joint_states', 10)
    assert harness.spin_until(lambda: harness.ctrl.loop.state.external_fault is not None)
    assert harness.feed_until(NAMES, [0.1, 0.2], lambda: harness.commands[-1] == [0.0, 0.0])
    assert 'publishers' in harness.ctrl.diagnostics_status().message
    harness.driver.destroy_publisher(other)
    assert harness.spin_until(lambda: harness.ctrl.loop.state.external_fault is None)
    assert harness.feed_until(NAMES, [0.1, 0.2], lambda: harness.commands[-1] != [0.0, 0.0])


class PlantDriver:
    """
    Stamped joint states of the core Plant, fed to the node's callbacks by hand.

    The states carry the torque applied over the last period as their effort,
    as the simulator's do (``options.u_prev: measured`` then takes it).
    """

    def __init__(self, cfg):
        self.cfg = cfg
        self.plant = Plant(build_model(cfg), cfg.torque_limits, build_disturbance(cfg),
                           cfg.control_period)
        self.q = np.array(cfg.simulation.q0)
        self.qd = np.zeros(2)
        self.applied = np.zeros(2)
        self.k = 0

    def message(self):
        msg = _stamped(10 ** 12 + self.k * 1_000_000, self.q)
        msg.effort = [float(v) for v in self.applied]
        return msg

    def apply(self, u):
        self.applied = self.plant.limits.clip(np.asarray(u))
        self.q, self.qd = self.plant.step(self.k * 1e-3, self.q, self.qd, np.asarray(u))
        self.k += 1


def _step(ctrl, driver):
    ctrl._on_joint_state(driver.message())
    ctrl._on_timer()
    last = ctrl.loop.state.last_u
    u = np.zeros(2) if last is None else last.copy()
    driver.apply(u)
    return u


def test_reset_service_is_bumpless_on_a_law_with_memory(ctx, spin_until, feed_until):
    # The proposed law (observer, auxiliary system, adaptive bound) on the core
    # plant, driven tick by tick; ~/reset mid-run must not step the torque.
    h = Harness(ctx, {'joints': NAMES}, spin_until, feed_until)
    try:
        response = h.call(Trigger, '/tde_controller/reset', Trigger.Request())
        assert not response.success and 'no valid joint state' in response.message
        driver = PlantDriver(Config())
        us = [_step(h.ctrl, driver) for _ in range(700)]
        own = np.abs(np.diff(us[-50:], axis=0)).max()
        before = us[-1]
        response = h.call(Trigger, '/tde_controller/reset', Trigger.Request())
        assert response.success
        after = _step(h.ctrl, driver)
        # the first command after the reset moves no more than the law's own
        # largest per-period change over the 50 periods before it
        assert np.abs(after - before).max() <= own
        assert np.abs(before).max() > 10.0 * own    # a cold restart would jump by far more
    finally:
        h.close()


class _BothExecutors:
    """Spin the controller's executor (up to ``timeout_sec``), then the probe's (no wait)."""

    def __init__(self, first, second):
        self.first, self.second = first, second

    def spin_once(self, timeout_sec):
        self.first.spin_once(timeout_sec=timeout_sec)
        self.second.spin_once(timeout_sec=0.0)


def test_watchdog_thread_publishes_the_safe_command_when_the_executor_stops(
        ctx, spin_until, feed_until):
    # The executor thread stops (a callback that never returns, a stopped spin):
    # nothing in it can publish, so the watchdog thread must.  The probe listens
    # from a second context with its own executor; the controller's is not spun
    # after the loop is closed.
    import time
    from rclpy.context import Context

    h = Harness(ctx, PD, spin_until, feed_until)
    ctx2 = Context()
    rclpy.init(context=ctx2)
    probe = rclpy.create_node('probe', context=ctx2)
    got = []
    probe.create_subscription(
        Float64MultiArray, '/effort_controller/commands',
        lambda m: got.append((time.monotonic_ns(), list(m.data))),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    ex2 = SingleThreadedExecutor(context=ctx2)
    ex2.add_node(probe)
    try:
        assert h.spin_until(lambda: h.ctrl.command_pub.get_subscription_count() >= 2)
        assert feed_until(_BothExecutors(h.executor, ex2), lambda: h.publish(NAMES, [0.1, 0.2]),
                          lambda: any(any(u) for _, u in got)), 'the loop never closed'
        # from here on, only ex2 spins
        stopped = h.ctrl._last_publish_ns
        n = len(got)
        assert spin_until(ex2, lambda: any(not any(u) for _, u in got[n:]), poll=0.005)
        first_zero = next(t for t, u in got[n:] if not any(u))
        settings = h.ctrl.loop.settings
        timeout = settings.timeout_ns + max(5 * settings.period_ns, settings.timeout_ns // 2)
        poll = max(settings.period_ns, timeout // 20)
        latency = first_zero - stopped
        # not before the executor's own (stale -> safe) path would have acted, and
        # within timeout + one poll (+ 50 ms for a loaded machine's scheduling)
        assert timeout <= latency <= timeout + poll + 50_000_000, (latency, timeout, poll)
        assert all(any(u) for _, u in got[n:] if _ < first_zero)   # held until then
        assert h.ctrl.counters['watchdog'] >= 1
    finally:
        ex2.shutdown()
        probe.destroy_node()
        rclpy.try_shutdown(context=ctx2)
        ctx2.destroy()   # the DDS participant too, not at garbage collection
        h.close()


def test_command_joint_state_echo_carries_the_names_and_the_published_efforts(
        ctx, spin_until, feed_until):
    # io.command_joint_state_topic: every command again as a JointState with the joint
    # names, the same wire efforts (here x2 by input.effort_scale), stamped now.
    h = Harness(ctx, {**PD, 'io.command_joint_state_topic': '/test/command_echo',
                      'input.effort_scale': [2.0, 2.0]}, spin_until, feed_until)
    echoes = []
    h.driver.create_subscription(JointState, '/test/command_echo', echoes.append,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    try:
        assert h.spin_until(lambda: h.ctrl.command_js_pub.get_subscription_count() >= 1)
        assert h.feed_until(NAMES, [0.1, 0.2], lambda: len(echoes) >= 3 and h.commands)
        h.spin_until(lambda: len(echoes) >= len(h.commands))
        # PD, zero reference: u = -kp q = [-1, -4] N m, on the wire x2
        np.testing.assert_allclose(h.commands[-1], [-2.0, -8.0], rtol=1e-12)
        last = echoes[-1]
        assert list(last.name) == NAMES
        np.testing.assert_allclose(list(last.effort), [-2.0, -8.0], rtol=1e-12)
        assert last.header.stamp.sec > 0
    finally:
        h.close()
