"""
The ``sim_robot`` node: the core's simulated robot behind ros2_control-style topics.

It integrates with the core :class:`~tdectl_ros.core.simulate.Plant` (model,
torque limits, disturbance, RK4 substeps), so a step here is the same
computation as a step of :func:`tdectl_ros.core.simulate`.  It publishes
``sensor_msgs/JointState`` (names = ``joints``; position, velocity, effort =
the torque applied over the last period; ``header.stamp`` = sim time
``t_k = k L``) on ``io.joint_states_topic`` and ``/clock`` when
``sim.publish_clock``, and takes ``std_msgs/Float64MultiArray`` efforts (N m,
joint order of ``joints``) on ``io.command_topic`` (reliable).

Real-time mode (default)
    A wall-clock (steady) timer at ``control_period``: each tick integrates
    one period under the last command received, then publishes the new
    state.  Until the first command arrives (``sim.wait_for_command``) the
    arm is held at its initial state, published every tick (time advances), so a
    controller that starts late finds the arm at rest rather than mid-fall.
    Once commands flow, a command older than ``sim.command_timeout`` (steady
    clock; a killed controller, a cut link) is not applied: the arm gets zero
    torque until a new command arrives, and ``/diagnostics`` says so.  A command
    whose label says it answers a state more than ``sim.command_timeout`` older
    than the current one (delivered late) is dropped as stale.

Lock-step mode (``sim.lockstep: true``)
    Once ``sim.wait_for_subscribers`` JointState subscribers and a command
    publisher are matched, it publishes ``/clock = t_0`` and state 0, then
    for every ``k``: waits for the command answering ``t_k`` (a command whose
    ``layout.dim[0].label`` is ``stamp_ns=<t_k in ns>``, or any command when
    the label is absent), integrates ``Plant.step(t_k, q, qd, u)`` with
    ``t_k = k * L`` exactly as ``simulate()`` computes it, and publishes
    ``t_{k+1}``.  A state whose command does not arrive within
    ``sim.resend_period`` (wall time) is published again with the same stamp
    (a best-effort subscriber may have dropped it).  See
    :mod:`tdectl_ros.ros.controller_node` for the controller side.

Fake Omni driver (``sim.fake_driver: omni_common``, with ``plant.model: omni``)
    The node then looks like the omni_common driver to the controller.  It
    publishes a JointState with the six names waist, shoulder, elbow, yaw,
    pitch, roll, **position only** (velocity and effort empty), the three
    base angles in the driver's convention (locked joints at their locked
    angle) and ``sim.fake_gimbal`` for the gimbal, on ``/phantom/joint_states``
    (or ``io.joint_states_topic`` when it is set to something other than
    the default ``/joint_states``).  It takes the driver's force message
    instead of efforts: ``output.message`` (``WrenchStamped`` or ``Vector3``)
    on ``output.topic`` (``''`` = ``/phantom/force_feedback``), in the frame
    and units of ``output.axes`` / ``output.force_scale``, and applies
    ``tau = J(q)^T A^T F / scale`` for the active joints, recomputed at the
    current pose every step (a force acts through the current Jacobian),
    then the plant's torque limits.  In lock-step a ``WrenchStamped``
    answers the state whose stamp its header carries; a ``Vector3`` answers
    the current state.  The ``~/freeze`` service (``std_srvs/SetBool``)
    imitates a device error: while frozen no joint state is published (the
    drivers stop their servo loop), the plant keeps moving under the last
    force and ``/clock`` keeps running; ``false`` resumes publishing.

With ``sim.duration > 0`` the node stops after ``round(duration / L)`` steps
(the states ``t_0 .. t_{K-1}``, as in ``simulate()``), sets :attr:`done`
and publishes ``true`` on ``~/done`` (transient local); :func:`main` then
exits.
"""

import array
import time
from typing import Any, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import SetBool

from tdectl_ros import wire
from tdectl_ros.core import build_disturbance, build_model, ConfigError, Plant
from tdectl_ros.core.backend import BackgroundCompile, numba_available
from tdectl_ros.core.config import SIM_ROBOT
from tdectl_ros.core.modes import FakeDriver, ForceMessage
from tdectl_ros.core.omni import PhantomOmni
from tdectl_ros.ros.adapters import (fake_omni_common_joint_state, ForceMapping,
                                     joint_torque_from_driver_force)
from tdectl_ros.ros.params import declare_node_parameters, read_config
from tdectl_ros.ros.qos import profile
from tdectl_ros.ros.rarelog import RareLog
from tdectl_ros.ros.sections import IoConfig, SimConfig
from tdectl_ros.ros.spin import make_executor, run_node

__all__ = ['SimRobotNode', 'main']

_THROTTLE = 1.0
_DEFAULT_JS_TOPIC = wire.JOINT_STATES_TOPIC
_FAKE_JS_TOPIC = '/phantom/joint_states'
_FAKE_FORCE_TOPIC = '/phantom/force_feedback'
_SUMMARY = ('Simulates the configured arm (the core Plant, as tdectl simulate) and publishes '
            'sensor_msgs/JointState; real time or lock-step; optionally imitates an Omni driver.')


class SimRobotNode(Node):
    """
    Simulate the configured robot and publish its joint states.

    Parameters
    ----------
    node_name : str
        Node name (default ``sim_robot``).
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``,
        ``parameter_overrides``, ...).

    Attributes
    ----------
    k : int
        Index of the current state ``t_k = k L``.
    q, qd : numpy.ndarray
        Current position (rad) and velocity (rad/s).
    done : bool
        True once ``sim.duration`` has been simulated.
    rejected : int
        Commands rejected (wrong length or not finite).
    frozen : bool
        Fake driver: joint states are not published (``~/freeze``).
    trace : list or None
        Set to a list to record ``(k, q, u, applied)`` per step: the position
        at ``t_k`` (rad), the commanded
        joint torque (from the force with a fake driver) before and after
        the plant's limits, N m.

    """

    def __init__(self, node_name: str = 'sim_robot', **kwargs: Any):
        super().__init__(node_name, **kwargs)
        declare_node_parameters(self, SIM_ROBOT, all_read_only=True)
        cfg = read_config(self, SIM_ROBOT)
        self.config = cfg
        self.lockstep = bool(cfg.loop.lockstep)
        self.period = cfg.control_period
        # The compiled plant kernel (the same numbers as the CPython one) is loaded here,
        # before the first step, when the cache holds it; else a separate process compiles
        # it for the next start and the CPython kernel integrates (BackgroundCompile: a
        # load while the 1 kHz loop runs would hold it up to ~70 ms).
        compiled = numba_available()
        self.plant = Plant(build_model(cfg), cfg.torque_limits, build_disturbance(cfg),
                           cfg.control_period, cfg.simulation.substeps,
                           backend='python' if compiled else 'auto')
        if compiled and self.plant.engine is not None:
            kernels = BackgroundCompile((), ('plant',), on_cached=self._on_kernels_cached)
            if kernels.cached():
                try:
                    seconds = kernels.load()
                except Exception as err:  # noqa: B902 - the CPython kernel integrates
                    self.get_logger().warning(f'numba plant kernel not loaded ({err}): '
                                              'integrating on the CPython one')
                else:
                    self.plant.switch_backend('numba')
                    self.get_logger().info(f'numba plant kernel loaded from the cache in '
                                           f'{seconds:.1f} s')
            else:
                kernels.start()
        duration = cfg.section(SimConfig).duration
        self.max_steps = int(round(duration / self.period)) if duration > 0.0 else None
        self.k = 0
        self.q = np.asarray(cfg.simulation.q0, dtype=float).copy()
        self.qd = np.asarray(cfg.simulation.qd0, dtype=float).copy()
        self.u = np.zeros(cfg.n_joints)      # held command (zero before the first)
        self.applied = np.zeros(cfg.n_joints)
        self.done = False
        self.rejected = 0
        self._rare = RareLog(self.get_logger(), _THROTTLE)
        self.command_timeouts = 0          # episodes of commands older than the timeout
        self.late_commands = 0             # commands answering a state older than the timeout
        self.timed_out = False             # currently applying zero for lack of commands
        self._command_ns: Optional[int] = None   # steady time of the newest command
        self._timeout_ns = int(round(cfg.section(SimConfig).command_timeout * 1e9))
        self._started = False
        self._k_release = 0     # step at which real time released the brakes (sim.duration)
        self._waiting_since = time.monotonic()
        self._wait_subs = cfg.section(SimConfig).wait_for_subscribers
        self._resend = cfg.section(SimConfig).resend_period
        self._names = list(cfg.joints)
        self._wait_command = cfg.section(SimConfig).wait_for_command
        self._got_command = False
        self._published_once = False
        self.frozen = False
        self.trace: Optional[list] = None
        self.fake_driver = FakeDriver(cfg.section(SimConfig).fake_driver)
        self._force = np.zeros(3)     # fake driver: the last force received (driver frame)
        self.mapping: Optional[ForceMapping] = None
        self.force_topic = ''
        js_topic = cfg.section(IoConfig).joint_states_topic
        if self.fake_driver is not FakeDriver.NONE:
            self.mapping = ForceMapping.from_output(cfg.output)
            self.force_topic = cfg.output.topic or _FAKE_FORCE_TOPIC
            self._gimbal = tuple(float(v) for v in cfg.section(SimConfig).fake_gimbal)
            if js_topic == _DEFAULT_JS_TOPIC:
                js_topic = _FAKE_JS_TOPIC

        # A recorder in another process must not miss a lock-step sample:
        # reliable with a deep history (a best-effort subscriber still matches).
        self.state_pub = self.create_publisher(
            JointState, js_topic,
            profile('joint_states_sim_lockstep' if self.lockstep else 'joint_states_sim'))
        self.clock_pub = (self.create_publisher(ClockMsg, wire.CLOCK_TOPIC, profile('clock'))
                          if cfg.section(SimConfig).publish_clock else None)
        self.done_pub = self.create_publisher(Bool, '~/done', profile('done'))
        self.diag_pub = self.create_publisher(DiagnosticArray, wire.DIAGNOSTICS_TOPIC,
                                              profile('diagnostics'))
        if self.mapping is None:
            self.command_sub = self.create_subscription(
                Float64MultiArray, cfg.section(IoConfig).command_topic, self._on_command,
                profile('commands_in'))
        else:
            self.command_sub = self.create_subscription(
                self._force_msg_type(), self.force_topic, self._on_force,
                profile('commands_in'))
            self.create_service(SetBool, '~/freeze', self._on_freeze)
        self.add_on_set_parameters_callback(self._refuse_changes)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.lockstep:
            self.timer = self.create_timer(min(0.01, self._resend), self._lockstep_poll,
                                           clock=steady)
        else:
            self.timer = self.create_timer(self.period, self._realtime_tick, clock=steady)
        self.create_timer(1.0, self.publish_diagnostics, clock=steady)

    def _refuse_changes(self, params):
        from rcl_interfaces.msg import SetParametersResult

        names = [p.name for p in params if p.name != 'use_sim_time']
        if names:
            return SetParametersResult(
                successful=False, reason=f'sim_robot: {names[0]} is fixed after start')
        return SetParametersResult(successful=True)

    @property
    def t(self) -> float:
        """Sim time of the current state, ``k * L`` (s), as ``simulate()`` computes it."""
        return self.k * self.period

    def stamp_ns(self, k: Optional[int] = None) -> int:
        """Return the stamp of state ``k`` (default the current one) in ns."""
        return int(round((self.k if k is None else k) * self.period * 1e9))

    def publish_state(self) -> None:
        """Publish the JointState of the current step (unless frozen), then ``/clock``."""
        ns = self.stamp_ns()
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        if self.mapping is None:
            msg.name = self._names
            msg.position = array.array('d', self.q.tobytes())
            msg.velocity = array.array('d', self.qd.tobytes())
            msg.effort = array.array('d', self.applied.tobytes())
        else:   # what the omni_common driver publishes: names and positions only
            names, positions = fake_omni_common_joint_state(self._omni().full_q(self.q),
                                                            self._gimbal)
            msg.name = list(names)
            msg.position = positions
        if not self.frozen:
            self.state_pub.publish(msg)
        # /clock after the state: a controller ticking on this clock then
        # usually finds the state of the same instant already received.
        if self.clock_pub is not None:
            clock = ClockMsg()
            clock.clock = msg.header.stamp
            self.clock_pub.publish(clock)
        self._waiting_since = time.monotonic()

    def _on_kernels_cached(self, seconds: float, compiled: bool) -> None:
        how = 'compiled (a cold cache)' if compiled else 'found in the cache'
        self.get_logger().info(f'numba plant kernel {how} by a separate process in '
                               f'{seconds:.1f} s: used from the next start; the CPython one '
                               'integrates until then (the same numbers)')

    def _advance(self, u: np.ndarray) -> None:
        """Integrate ``[t_k, t_k + L]`` under ``u`` and move to ``k + 1``."""
        self.applied = self.plant.limits.clip(u)
        if self.trace is not None:
            self.trace.append((self.k, self.q.copy(), np.array(u, dtype=float),
                               self.applied.copy()))
        self.q, self.qd = self.plant.step(self.t, self.q, self.qd, u)
        self.k += 1
        if self.max_steps is not None and self.k - self._k_release >= self.max_steps:
            self.finish()

    def finish(self) -> None:
        """Stop simulating and announce it on ``~/done``."""
        if self.done:
            return
        self.done = True
        self.timer.cancel()
        self.done_pub.publish(Bool(data=True))
        self.get_logger().info(
            f'done: {self.k} steps, t = {self.t:.6f} s; {self.command_timeouts} command '
            f'timeouts, {self.late_commands} late commands dropped, {self.rejected} rejected')

    def _parse(self, msg: Float64MultiArray) -> Optional[np.ndarray]:
        u = np.asarray(msg.data, dtype=float)
        if u.shape != (self.config.n_joints,) or not np.all(np.isfinite(u)):
            self.rejected += 1
            self._rare.warning('rejected', lambda: (
                f'rejected effort command {u.tolist()}: expected {self.config.n_joints} '
                'finite values'))
            return None
        return u

    def _on_command(self, msg: Float64MultiArray) -> None:
        if self.done:
            return
        u = self._parse(msg)
        if u is None:
            return
        dims = msg.layout.dim
        label = wire.parse_command_label(dims[0].label) if dims else None
        if not self.lockstep:
            if label is not None and label[0] > 0 and \
                    self.stamp_ns() - label[0] > self._timeout_ns:
                # It answers a state older than the timeout (delivered late): stale.
                self.late_commands += 1
                return
            self.u = u
            if not self._got_command:
                self.get_logger().info('first effort command received: applying it')
            self._got_command = True
            self._command_ns = time.monotonic_ns()
            return
        if label is not None and label[0] != self.stamp_ns():
            return                              # the answer to an earlier (re-sent) state
        self._lockstep_answer(u)

    def _lockstep_answer(self, u: np.ndarray) -> None:
        """Integrate the current state under its command ``u`` and publish the next."""
        if not self._started:
            return
        self._advance(u)
        if not self.done:
            self.publish_state()

    # ------------------------------------------------------------- fake driver
    def _force_msg_type(self):
        assert self.mapping is not None
        if self.mapping.message is ForceMessage.VECTOR3:
            from geometry_msgs.msg import Vector3
            return Vector3
        from geometry_msgs.msg import WrenchStamped
        return WrenchStamped

    def force_torque(self) -> np.ndarray:
        """Return the joint torque of the held force at the current pose, N m (active joints)."""
        omni = self._omni()
        assert self.mapping is not None
        return joint_torque_from_driver_force(omni.full_q(self.q), self._force, self.mapping,
                                              omni.active)

    def _omni(self) -> PhantomOmni:
        """Return the simulated Omni (the fake driver needs its base-joint conventions)."""
        model = self.plant.model
        assert isinstance(model, PhantomOmni), 'the fake driver needs plant.model: omni'
        return model

    def _on_force(self, msg: Any) -> None:
        """Take the driver's force message (the only command a fake driver accepts)."""
        if self.done:
            return
        assert self.mapping is not None
        vec = msg if self.mapping.message is ForceMessage.VECTOR3 else msg.wrench.force
        force = np.array([vec.x, vec.y, vec.z], dtype=float)
        if not np.all(np.isfinite(force)):
            self.rejected += 1
            self._rare.warning('rejected_force',
                               lambda: f'rejected force command {force.tolist()}: not finite')
            return
        if self.lockstep and self.mapping.message is ForceMessage.WRENCH_STAMPED:
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if stamp != self.stamp_ns():
                return                          # the answer to an earlier (re-sent) state
        self._force = force
        self._got_command = True
        self._command_ns = time.monotonic_ns()
        if self.lockstep:
            self._lockstep_answer(self.force_torque())

    def _on_freeze(self, request, response):
        self.frozen = bool(request.data)
        response.success = True
        response.message = ('frozen: joint states are not published' if self.frozen
                            else 'publishing joint states')
        self.get_logger().info(response.message)
        return response

    def _lockstep_poll(self) -> None:
        if self.done:
            return
        if not self._started:
            if (self.state_pub.get_subscription_count() >= self._wait_subs and
                    (self._wait_subs == 0 or self.command_sub.get_publisher_count() >= 1)):
                self._started = True
                self.publish_state()
            return
        if not self.frozen and time.monotonic() - self._waiting_since > self._resend:
            self.publish_state()

    def _realtime_tick(self) -> None:
        if not self._started:
            # Brakes on: hold the initial state until the first command arrives
            # (time still advances, so a controller on this clock ticks).
            self._started = self._got_command or not self._wait_command
            if self._published_once:
                self.k += 1
            self._published_once = True
            # sim.duration counts the closed loop, not the wait for a controller
            self._k_release = self.k
        else:
            self._advance(self._realtime_command())
            if self.done:
                return
        self.publish_state()

    def _realtime_command(self) -> np.ndarray:
        """Return the torque to hold now: the newest command, or zero once it is too old."""
        stale = (self._command_ns is None
                 or time.monotonic_ns() - self._command_ns > self._timeout_ns)
        if stale:
            if not self.timed_out:
                self.timed_out = True
                self.command_timeouts += 1
                self.get_logger().warning(
                    f'no command for more than sim.command_timeout '
                    f'({self._timeout_ns * 1e-9:g} s): applying zero torque',
                    throttle_duration_sec=_THROTTLE)
            return np.zeros(self.config.n_joints)
        if self.timed_out:
            self.timed_out = False
            self.get_logger().info('commands are back', throttle_duration_sec=_THROTTLE)
        return self.u if self.mapping is None else self.force_torque()

    def publish_diagnostics(self) -> None:
        """Publish the simulator's status: command watchdog, rejected commands."""
        if self.lockstep:
            level, text = DiagnosticStatus.OK, 'lock-step'
        elif not self._started:
            level, text = DiagnosticStatus.WARN, 'holding the initial state: no command yet'
        elif self.timed_out:
            level, text = DiagnosticStatus.ERROR, ('commands stale: applying zero torque '
                                                   '(sim.command_timeout)')
        else:
            level, text = DiagnosticStatus.OK, 'applying commands'
        values = {'step': self.k, 'command_timeouts': self.command_timeouts,
                  'late_commands': self.late_commands,
                  'rejected_commands': self.rejected, 'frozen': self.frozen,
                  'command_timeout_s': self._timeout_ns * 1e-9}
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [DiagnosticStatus(level=level, name=f'{self.get_name()}: simulated robot',
                                       message=text, hardware_id=','.join(self._names),
                                       values=[KeyValue(key=k, value=str(v))
                                               for k, v in values.items()])]
        self.diag_pub.publish(msg)


def _run_until_done(node: 'SimRobotNode') -> None:
    # The simulator (it commands no robot) keeps the events executor: on the
    # single-threaded one it published 3 states in the 1 s a SIGSTOPped controller
    # was away (test_safety_e2e), instead of the ~1000 a robot would.
    executor = make_executor(events=True)
    executor.add_node(node)
    while rclpy.ok() and not node.done:
        executor.spin_once(timeout_sec=0.1)
    if node.done:   # let ~/done and the last state reach their subscribers
        node.done_pub.wait_for_all_acked(Duration(seconds=1.0))


def main(args=None) -> int:
    """Run the simulated robot (``ros2 run tdectl_ros sim_robot``); exits when done."""
    return run_node(args, executable='sim_robot', table=SIM_ROBOT, summary=_SUMMARY,
                    factory=SimRobotNode, run=_run_until_done, errors=(ConfigError,))


if __name__ == '__main__':
    raise SystemExit(main())
