"""
The controller on the simulated Omni through a fake omni_common driver.

One process, one private Context, one executor: ``sim_robot`` with
``sim.fake_driver: omni_common`` publishes the driver's six-joint,
position-only JointState and takes its Cartesian force; the controller runs
``config/omni_safe_start.yaml`` plus ``config/presets/omni_common.yaml``
exactly as a user would start it against the real driver.

* Lock-step: the run must reproduce :func:`tdectl_ros.core.simulate` of the
  safe-start configuration, because the force path ``tau -> F = J^-T tau
  -> J^T F`` gives back the clipped torque away from singularities, and the
  gimbal angles and the locked shoulder in the message must not matter.
* Real time: freezing the fake driver (``~/freeze``) must make the
  controller publish the zero force after ``safety.joint_state_timeout``,
  count one timeout, and resume tracking when the states return.
"""

import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
Vector3 = pytest.importorskip('geometry_msgs.msg').Vector3
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from tdectl_ros.core import load_config, load_params_file, simulate  # noqa: E402
from tdectl_ros.core.build import build_reference  # noqa: E402
from tdectl_ros.resources import config_path  # noqa: E402
from tdectl_ros.ros.adapters import OMNI_COMMON_NAMES  # noqa: E402
from tdectl_ros.ros.controller_node import ControllerNode  # noqa: E402
from tdectl_ros.ros.sim_node import SimRobotNode  # noqa: E402

SAFE_START = str(config_path('omni_safe_start.yaml'))
PRESET = str(config_path('omni_safe_start.yaml').parent / 'presets' / 'omni_common.yaml')
FORCE_TOPIC = '/tdectl/force_feedback_vector'     # the preset's output.topic
JS_TOPIC = '/phantom/joint_states'                # the preset's io.joint_states_topic
GIMBAL = [0.3, -0.2, 0.1]                         # rad; must not affect anything


def _overrides(extra):
    """Return the parameter overrides of ``--params-file SAFE_START --params-file PRESET``."""
    flat = {}
    for path in (SAFE_START, PRESET):       # later files override earlier ones
        flat.update(load_params_file(path))
    flat.update(extra)
    return [Parameter(k, value=v) for k, v in flat.items()]


class OmniLoop:
    """The fake-driver simulator, the controller and a probe in one executor."""

    def __init__(self, ctx, spin_until, *, lockstep, sim_extra=None, ctrl_extra=None):
        self._spin = spin_until
        common = {'loop.lockstep': lockstep}
        # No parameter services: nothing outside the process reaches them, and
        # they slow every executor wait down.
        self.sim = SimRobotNode(context=ctx, start_parameter_services=False,
                                parameter_overrides=_overrides({
                                    **common, 'sim.fake_driver': 'omni_common',
                                    'sim.fake_gimbal': GIMBAL, **(sim_extra or {})}))
        self.ctrl = ControllerNode(context=ctx, start_parameter_services=False,
                                   parameter_overrides=_overrides({
                                       **common, 'use_sim_time': lockstep,
                                       **(ctrl_extra or {})}))
        self.sim.trace = []
        self.probe = rclpy.create_node('probe', context=ctx, start_parameter_services=False)
        self.states = []     # (perf_counter, JointState)
        self.forces = []     # (perf_counter, force as a (3,) array)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.probe.create_subscription(
            JointState, JS_TOPIC, lambda m: self.states.append((time.perf_counter(), m)), qos)
        self.probe.create_subscription(
            Vector3, FORCE_TOPIC,
            lambda m: self.forces.append((time.perf_counter(), np.array([m.x, m.y, m.z]))),
            qos)
        self.executor = SingleThreadedExecutor(context=ctx)
        for node in (self.sim, self.ctrl, self.probe):
            self.executor.add_node(node)

    def spin_until(self, predicate, **kw):
        """Spin until ``predicate()`` holds (wall clock, ``timeout=``); return whether it held."""
        return self._spin(self.executor, predicate, **kw)

    def freeze(self, on):
        client = self.probe.create_client(SetBool, '/sim_robot/freeze')
        assert self.spin_until(client.service_is_ready)
        future = client.call_async(SetBool.Request(data=on))
        assert self.spin_until(future.done)
        assert future.result().success
        self.probe.destroy_client(client)

    def trace(self):
        """Return ``k``, ``q``, commanded ``u`` and ``applied`` of every simulated step."""
        k, q, u, applied = zip(*self.sim.trace)
        return np.array(k), np.array(q), np.array(u), np.array(applied)

    def close(self):
        self.executor.shutdown()
        for node in (self.ctrl, self.sim, self.probe):
            node.destroy_node()


def _tracking_error(k, q):
    """Return ``q - yd`` at ``t_k = k L`` for the safe-start reference, rad."""
    cfg = load_config(SAFE_START)
    yd = build_reference(cfg).evaluate(np.asarray(k) * cfg.control_period)[0]
    assert yd.shape == q.shape
    return q - yd


def test_lockstep_tracks_through_fake_driver_as_offline_simulation(ctx, spin_until):
    duration = 1.5
    loop = OmniLoop(ctx, spin_until, lockstep=True,
                    # a re-sent state would get two Vector3 answers (no stamp to
                    # tell them apart): keep re-sending out of a healthy run
                    sim_extra={'sim.duration': duration, 'sim.resend_period': 10.0})
    try:
        assert loop.spin_until(lambda: loop.sim.done, timeout=120.0)
        steps = int(round(duration / 0.001))
        lc = loop.ctrl.loop.state.counters
        assert loop.sim.k == steps and lc.steps == steps
        c = loop.ctrl.counters
        assert (c['rejected'], lc.timeouts, c['force_limited']) == (0, 0, 0)
        assert loop.sim.rejected == 0

        # What the fake driver published: six names, position only, gimbal as set,
        # the shoulder at its locked 0.5 rad.
        assert loop.spin_until(lambda: len(loop.states) >= steps)
        msg = loop.states[-1][1]
        assert tuple(msg.name) == OMNI_COMMON_NAMES
        assert len(msg.velocity) == 0 and len(msg.effort) == 0
        np.testing.assert_allclose(msg.position[3:], GIMBAL, rtol=0, atol=0)
        assert msg.position[1] == 0.5

        # Same trajectory as the offline simulation of the safe-start file (which
        # knows nothing of forces, gimbals or the shoulder in the message).
        ref = simulate(load_config(SAFE_START), duration=duration + 0.001)
        np.testing.assert_allclose(loop.sim.q, ref.q[-1], rtol=0.0, atol=1e-9)

        k, q, u, applied = loop.trace()
        err = _tracking_error(k, q)
        rmse = np.sqrt(np.mean(err ** 2, axis=0))
        # q0 = yd(0) but qd_d(0) = 0.1 rad/s: a start transient, then tracking.  Over
        # these 1.5 s: 1.1 / 1.4 mrad RMSE, i.e. 1.4 % of the 0.1 rad amplitude.
        assert np.all(rmse < 2e-3), rmse
        assert np.all(np.abs(err[k >= 1000]) < 2e-3), np.abs(err[k >= 1000]).max(axis=0)
        # Joint torques the sim received from the force, before its own clip: within
        # the +-0.20 N m limits, so the sim's saturation never acted.
        lim = 0.20
        assert np.all(np.abs(u) <= lim + 1e-12), np.abs(u).max(axis=0)
        np.testing.assert_array_equal(u, applied)
        assert np.abs(u).max() > 1e-3      # the force really drives the arm
        values = {kv.key: kv.value for kv in loop.ctrl.diagnostics_status().values}
        assert values['output_adapter'] == 'cartesian_force'
        assert values['limited'] == 'False' and float(values['sigma_min']) > 0.02
    finally:
        loop.close()


def test_watchdog_zero_force_when_fake_driver_freezes_then_recovers(ctx, spin_until, spin_for):
    # The safe-start file's 0.05 s timeout is for a real device; one Python process
    # running the simulator, the controller and the probe on a shared machine
    # sometimes stalls longer than that, which would trip the watchdog before the
    # freeze.  0.2 s keeps the test about the freeze, with the same code path.
    timeout = 0.2
    loop = OmniLoop(ctx, spin_until, lockstep=False,
                    ctrl_extra={'safety.joint_state_timeout': timeout})
    try:
        # Real time: the sim ticks on a 1 ms steady timer (slower when the one
        # executor cannot keep up; the law uses the state stamps, so only the
        # wall rate changes).  0.5 s of simulated time first.
        assert loop.spin_until(lambda: loop.sim.k >= 500)
        assert loop.ctrl.loop.state.counters.timeouts == 0
        assert np.linalg.norm(loop.forces[-1][1]) > 0.0
        k0, q0, _, _ = loop.trace()
        before = k0 >= k0.max() - 200              # the last 0.2 s before the freeze
        tracking_before = np.abs(_tracking_error(k0[before], q0[before])).max(axis=0)

        loop.freeze(True)
        n_states = len(loop.states)
        assert loop.spin_until(lambda: loop.ctrl.loop.state.counters.timeouts == 1 and any(
            not f.any() for _, f in loop.forces[-5:]))
        last_state = loop.states[-1][0]
        assert len(loop.states) <= n_states + 1      # the one in flight at most
        first_zero = next(t for t, f in loop.forces if t > last_state and not f.any())
        latency = first_zero - last_state
        # The watchdog may not fire before the timeout (less a few ms: the probe and
        # the controller see the last state in different callbacks), and fires at the
        # first 1 ms tick after it; 0.25 s of slack for a shared, loaded machine.
        assert timeout - 0.005 <= latency <= timeout + 0.25, latency
        # Until then the controller held its last (non-zero) force.
        held = [f for t, f in loop.forces if last_state < t < first_zero]
        assert all(f.any() for f in held)

        # Stay frozen 0.1 s: only zero forces, and the sim applies zero torque.
        spin_for(loop.executor, 0.1)
        assert all(not f.any() for t, f in loop.forces if t > first_zero)
        assert not loop.trace()[3][-1].any()
        assert loop.ctrl.diagnostics_status().message.startswith('joint states stale')
        assert len(loop.states) <= n_states + 1

        loop.freeze(False)
        k_resume, steps = loop.sim.k, loop.ctrl.loop.state.counters.steps
        t_resume = time.perf_counter()
        assert loop.spin_until(lambda: loop.ctrl.loop.state.counters.steps >= steps + 2000,
                               timeout=90.0)
        ts = np.array([t for t, _ in loop.states if t > t_resume])
        assert loop.ctrl.loop.state.counters.timeouts == 1, (
            'longest wait between two states after the freeze (this one process runs '
            f'the simulator and the controller): {np.diff(ts).max() * 1e3:.1f} ms')
        assert loop.ctrl.diagnostics_status().message == 'running'
        assert np.linalg.norm(loop.forces[-1][1]) > 0.0
        k, q, u, applied = loop.trace()
        assert np.all(np.abs(u) <= 0.20 + 1e-12)
        # The arm sagged under gravity with zero force during the freeze; the law
        # restarts from the measurement and the error decays with the slowest
        # closed-loop time constant 1/K1 = 0.2 s: after 2 s (10 time constants,
        # a factor e^-10 = 5e-5 on the transient) it must be well below its peak.
        after = k >= k_resume
        err = np.abs(_tracking_error(k[after], q[after]))
        peak, final = err.max(axis=0), err[-50:].max(axis=0)
        assert np.all(final <= 0.25 * peak + 1e-4), (peak, final)
        # ...and back to the tracking it had before the freeze (its max error over the
        # last 0.2 s then; the law's error on this trajectory is a few mrad), with a
        # 1.5x allowance for the part of the period the two windows cover.
        print(f'watchdog recovery: peak {peak}, final {final}, before the freeze '
              f'{tracking_before} rad')
        assert np.all(final <= 1.5 * tracking_before + 1e-4), (tracking_before, final)
    finally:
        loop.close()


# ---------------------------------------------------------------- unit level
def _node_pair(ctx, spin_until, overrides, msg_type, topic):
    """
    Return a controller, a driver node publishing JointState, the received list, executor.

    The driver's subscription is matched with the controller's command publisher, so
    the driver receives every command the controller publishes.
    """
    ctrl = ControllerNode(context=ctx, start_parameter_services=False,
                          parameter_overrides=overrides)
    driver = rclpy.create_node('driver', context=ctx, start_parameter_services=False)
    pub = driver.create_publisher(JointState, ctrl.get_parameter('io.joint_states_topic').value,
                                  10)
    got = []
    driver.create_subscription(msg_type, topic, got.append,
                               QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(ctrl)
    executor.add_node(driver)
    assert spin_until(executor, lambda: ctrl.command_pub.get_subscription_count() >= 1)
    return ctrl, driver, pub, got, executor


def _publisher(pub, names, positions):
    """Return a function publishing one JointState of ``names`` at ``positions``."""
    return lambda: pub.publish(JointState(name=list(names),
                                          position=[float(v) for v in positions]))


def test_joint_state_effort_output_carries_names_and_clipped_efforts(ctx, spin_until,
                                                                     feed_until):
    pd = {'law': 'pd', 'reference.type': 'constant', 'reference.offset': [0.0, 0.0],
          'gains.kp': [10.0, 20.0], 'gains.kd': [0.0, 0.0],
          'output.adapter': 'joint_state_effort', 'output.topic': '/cmd_js',
          'input.effort_scale': [1000.0, 1000.0]}        # the driver takes mN m
    ctrl, driver, pub, got, executor = _node_pair(
        ctx, spin_until, [Parameter(k, value=v) for k, v in pd.items()], JointState, '/cmd_js')
    try:
        assert ctrl.command_pub.topic_name == '/cmd_js'
        # u = -kp q = [-10 * 0.1, -20 * 2.0] = [-1, -40] N m, clipped to the
        # recommended limits [-16, 15] -> [-1, -16] N m -> [-1000, -16000] mN m.
        assert feed_until(executor, _publisher(pub, ['joint2', 'joint1'], [2.0, 0.1]),
                          lambda: len(got) >= 3)
        msg = got[-1]
        assert list(msg.name) == ['joint1', 'joint2']
        np.testing.assert_allclose(msg.effort, [-1000.0, -16000.0], rtol=1e-12)
        assert len(msg.position) == 0 and len(msg.velocity) == 0
        assert msg.header.stamp.sec > 0
    finally:
        executor.shutdown()
        ctrl.destroy_node()
        driver.destroy_node()


def test_cartesian_force_follows_the_adapter_and_is_zero_when_disabled(ctx, spin_until,
                                                                       feed_until, feed_for):
    from tdectl_ros.ros.adapters import cartesian_force_command

    ctrl, driver, pub, got, executor = _node_pair(
        ctx, spin_until, _overrides({'safety.joint_state_timeout': 1.0}), Vector3, FORCE_TOPIC)
    try:
        names = ['roll', 'elbow', 'pitch', 'shoulder', 'yaw', 'waist']   # any order
        pos = [float('nan'), 0.25, 1e9, 0.45, -3.0, 0.05]   # gimbal values never used
        counters = ctrl.loop.state.counters
        assert feed_until(executor, _publisher(pub, names, pos), lambda: counters.steps >= 5)
        assert ctrl.counters['rejected'] == 0
        # Stop feeding: the controller now re-publishes its last command every tick
        # (held ticks), so the last message received answers the loop's last torque
        # once the messages up to a held tick's have arrived (a count of messages
        # received since feeding stopped is not that: on a busy machine the answers
        # to the last states fed may still be in flight).
        held = counters.held
        spin_until(executor, lambda: counters.held >= held + 3, poll=0.002)
        published = ctrl.counters['commands']          # the last one a held tick's
        spin_until(executor, lambda: len(got) >= published, poll=0.002)
        assert counters.held >= held + 3 and not ctrl.loop.state.stale
        assert len(got) >= published
        # The force published is the adapter's map of the last clipped torque at the
        # message's base angles (waist 0.05, shoulder 0.45, elbow 0.25 rad).
        cmd = cartesian_force_command([0.05, 0.45, 0.25], ctrl.loop.state.last_u,
                                      ['waist', 'elbow'], ctrl.adapter.mapping)
        f = got[-1]
        np.testing.assert_allclose([f.x, f.y, f.z], cmd.force, rtol=1e-12, atol=1e-15)
        assert np.linalg.norm(cmd.force) > 0.0
        values = {kv.key: kv.value for kv in ctrl.diagnostics_status().values}
        assert values['limited'] == 'False'
        assert float(values['sigma_min']) == pytest.approx(cmd.sigma_min, rel=1e-4)

        client = driver.create_client(SetBool, '/tde_controller/set_enabled')
        assert spin_until(executor, client.service_is_ready)
        future = client.call_async(SetBool.Request(data=False))
        assert spin_until(executor, future.done) and future.result().success
        # Disabled (deactivated): the zero force goes out and stays the last command
        # (one published before the call may still have been in flight).
        spin_until(executor, lambda: got and (got[-1].x, got[-1].y, got[-1].z) == (0.0, 0.0, 0.0),
                   poll=0.002)
        n = len(got)
        assert (got[-1].x, got[-1].y, got[-1].z) == (0.0, 0.0, 0.0)
        feed_for(executor, _publisher(pub, names, pos), 0.1)    # 50 states over 0.1 s ...
        assert len(got) == n                                     # ... and nothing published
    finally:
        executor.shutdown()
        ctrl.destroy_node()
        driver.destroy_node()


def test_output_parameters_are_read_only_and_validated(ctx):
    ctrl = ControllerNode(context=ctx, start_parameter_services=False,
                          parameter_overrides=_overrides({}))
    try:
        res = ctrl.set_parameters([Parameter('output.max_force', value=10.0)])
        assert not res[0].successful
        assert ctrl.adapter.mapping.max_force == 3.3
    finally:
        ctrl.destroy_node()
    from tdectl_ros.core import ConfigError

    with pytest.raises(ConfigError, match='output.axes'):
        ControllerNode(context=ctx, start_parameter_services=False,
                       parameter_overrides=_overrides({'output.axes': [1.0] * 9}))


def test_fake_driver_needs_the_omni_model(ctx):
    from tdectl_ros.core import ConfigError

    with pytest.raises(ConfigError, match='plant.model: omni'):
        SimRobotNode(context=ctx, start_parameter_services=False,
                     parameter_overrides=[Parameter('sim.fake_driver', value='omni_common')])
