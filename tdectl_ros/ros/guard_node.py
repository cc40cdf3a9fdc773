"""
The ``command_guard`` node: the robot side's own watchdog, for drivers that hold the last command.

The Omni drivers and ros2_control's forward controllers apply the last command
they received until a new one comes, however old it is.  Run this node on the
same machine as the driver, between the controller and the driver::

    controller --(guard.input_topic)--> command_guard --(guard.output_topic)--> driver

It forwards every fresh command, clamped to its own bounds (``guard.effort_min``
/ ``guard.effort_max`` per joint for efforts, ``guard.max_force`` on the force
magnitude), and publishes the safe command (zero effort, zero force) when no
fresh command arrived for ``guard.timeout`` on its steady clock: a killed or
stalled controller, a cut network link, a stopped clock all end there.

Which command is fresh:

* well formed: one finite value per joint, a finite force;
* labelled efforts (tdectl's ``layout.dim[0].label = 'stamp_ns=<S>;seq=<N>'``,
  :func:`tdectl_ros.wire.command_label`): a sequence number newer than the
  last one forwarded; a repeated one is always dropped (a stuck publisher
  re-sending one message does not keep the robot going), an older one is
  dropped unless the guard has timed out (a restarted controller counts from 1
  again);
* unlabelled input (efforts without a layout, with a label that is not
  tdectl's or without a sequence number, and every force message, which has
  no label): timed out by arrival and content.  Such a command is fresh from
  the first arrival of its values; the same values again count from that first
  arrival, so a repeat of one command for longer than ``guard.timeout`` is
  stale (dropped, counted ``repeated``) and the safe command follows, as for a
  silent controller.  A controller that holds one exact command longer than
  ``guard.timeout`` on purpose must label it (tdectl's does).

Mixed upstreams: while more than one node publishes on ``guard.input_topic``
(two controllers, a leftover test publisher) every command is refused and the
safe command published, unless ``guard.allow_multiple_publishers`` (the
controller's rule for joint states, ``safety.allow_multiple_publishers``).

Deadman (``guard.deadman_topic``, off by default): commands are forwarded only
while the deadman is pressed and fresh: its last message says pressed
(``std_msgs/Bool`` ``data``, ``sensor_msgs/Joy`` ``buttons[guard.deadman_button]``,
``omni_msgs/OmniButtonEvent`` grey (0) or white (1) button), it is younger
than ``guard.deadman_timeout`` (0: no age limit, for drivers that publish
their buttons only when they change) and its publisher is still there.
Released, the guard publishes the safe command every check period.

``guard.message: omni_feedback`` relays the controller's ``geometry_msgs/Vector3``
force into the ``force`` field of ``omni_msgs/OmniFeedback`` (the omni_common
drivers' input), when that package is importable (build it in your workspace;
it has no pip wheel).  The guard publishes ``/diagnostics`` at
``diagnostics.period``.

What the guard cannot do: it is a process like any other.  Stopped (SIGSTOP, a
debugger) or killed (SIGKILL, the OOM killer, a crash of its machine), it
publishes nothing, and a driver that holds its last command applies it for as
long: only a timeout or a deadman inside the driver (or the device) ends that.
"""

import time
from typing import Any, Dict, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from tdectl_ros import wire
from tdectl_ros.core.config import GUARD
from tdectl_ros.core.errors import ConfigError
from tdectl_ros.core.modes import DeadmanMessage, GuardMessage
from tdectl_ros.ros.params import declare_node_parameters, read_config
from tdectl_ros.ros.qos import profile
from tdectl_ros.ros.rarelog import RareLog
from tdectl_ros.ros.sections import diagnostics_of, guard_of
from tdectl_ros.ros.spin import run_node, spin_executor

__all__ = ['CommandGuardNode', 'deadman_pressed', 'main']

_THROTTLE = 1.0
_SUMMARY = ('Sits between the controller and a driver that holds the last command: forwards '
            'fresh commands clamped to its own bounds, publishes the safe command when they '
            'stop or go stale.')


def _omni_feedback_type() -> Any:
    try:
        from omni_msgs.msg import OmniFeedback
    except ImportError:
        raise ConfigError('guard.message: omni_feedback needs the omni_msgs package (build '
                          'omni_msgs from the omni_common driver repository in your colcon '
                          'workspace and source it)') from None
    return OmniFeedback


def _deadman_type(kind: DeadmanMessage) -> Any:
    if kind is DeadmanMessage.BOOL:
        from std_msgs.msg import Bool
        return Bool
    if kind is DeadmanMessage.JOY:
        from sensor_msgs.msg import Joy
        return Joy
    try:
        from omni_msgs.msg import OmniButtonEvent
    except ImportError:
        raise ConfigError('guard.deadman_message: omni_button needs the omni_msgs package '
                          '(build it from the omni_common driver repository in your colcon '
                          "workspace), or use the driver's sensor_msgs/Joy topic with joy"
                          ) from None
    return OmniButtonEvent


def deadman_pressed(kind: DeadmanMessage, button: int, msg: Any) -> bool:
    """Return whether a deadman message says pressed (a missing button is released)."""
    if kind is DeadmanMessage.BOOL:
        return bool(msg.data)
    if kind is DeadmanMessage.JOY:
        buttons = list(msg.buttons)
        return 0 <= button < len(buttons) and buttons[button] != 0
    field = {0: 'grey_button', 1: 'white_button'}.get(button)
    return field is not None and bool(getattr(msg, field, 0))


class CommandGuardNode(Node):
    """
    Forward, clamp and time out commands on their way to a driver.

    Attributes
    ----------
    counters : dict
        ``forwarded``, ``clamped`` (forwarded with a value changed by the
        bounds), ``dropped`` (repeated or old sequence number), ``repeated``
        (unlabelled values repeated past ``guard.timeout``), ``rejected``
        (malformed), ``refused`` (more than one upstream publisher),
        ``deadman`` (not forwarded: the deadman released or stale),
        ``timeouts`` (episodes), ``safe`` (safe commands published).
    stale : bool
        Whether the guard is publishing the safe command for lack of fresh ones.
    fault : str
        Why the guard refuses commands now (``''`` when it does not): mixed
        upstreams, a released deadman.

    """

    def __init__(self, node_name: str = 'command_guard', **kwargs: Any):
        super().__init__(node_name, **kwargs)
        declare_node_parameters(self, GUARD, all_read_only=True)
        cfg = read_config(self, GUARD)
        self.config = cfg
        g = guard_of(cfg)
        self.kind = GuardMessage(g.message)
        self.n = cfg.n_joints
        self._lo = np.asarray(g.effort_min, dtype=float)
        self._hi = np.asarray(g.effort_max, dtype=float)
        self._timeout_ns = int(round(g.timeout * 1e9))
        self._max_force = float(g.max_force)
        self._allow_mixed = bool(g.allow_multiple_publishers)
        in_type, out_type = self._types()
        self._out_type = out_type
        self.counters: Dict[str, int] = {'forwarded': 0, 'clamped': 0, 'dropped': 0,
                                         'repeated': 0, 'rejected': 0, 'refused': 0,
                                         'deadman': 0, 'timeouts': 0, 'safe': 0}
        self.stale = False
        self._rare = RareLog(self.get_logger(), _THROTTLE)
        self.fault = ''
        self.upstreams = 0
        self._last_ns: Optional[int] = None       # steady time of the last fresh command
        self._last_seq: Optional[int] = None
        self._same: Optional[Tuple[float, ...]] = None   # unlabelled: the values last seen
        self._same_since_ns = 0                   # ... and their first arrival
        self.pub = self.create_publisher(out_type, g.output_topic, profile('command'))
        self.sub = self.create_subscription(in_type, g.input_topic, self._on_command,
                                            profile('commands_in'))
        self._deadman_kind = DeadmanMessage(g.deadman_message)
        self._deadman_button = int(g.deadman_button)
        self._deadman_timeout_ns = int(round(g.deadman_timeout * 1e9))
        self._deadman_pressed = False
        self._deadman_ns: Optional[int] = None
        self.deadman_sub = None
        if g.deadman_topic:
            self.deadman_sub = self.create_subscription(
                _deadman_type(self._deadman_kind), g.deadman_topic, self._on_deadman,
                profile('commands_in'))
        self.diag_pub = self.create_publisher(DiagnosticArray, wire.DIAGNOSTICS_TOPIC,
                                              profile('diagnostics'))
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(g.check_period, self._check, clock=steady)
        self.create_timer(diagnostics_of(cfg).period, self.publish_diagnostics, clock=steady)
        deadman = (f', deadman {g.deadman_topic} ({self._deadman_kind.value})'
                   if g.deadman_topic else '')
        self.get_logger().info(
            f'guarding {g.input_topic} -> {g.output_topic} ({self.kind.value}), timeout '
            f'{g.timeout:g} s{deadman}')

    def _types(self):
        if self.kind is GuardMessage.FLOAT64_ARRAY:
            from std_msgs.msg import Float64MultiArray
            return Float64MultiArray, Float64MultiArray
        if self.kind is GuardMessage.WRENCH_STAMPED:
            from geometry_msgs.msg import WrenchStamped
            return WrenchStamped, WrenchStamped
        from geometry_msgs.msg import Vector3
        if self.kind is GuardMessage.OMNI_FEEDBACK:
            return Vector3, _omni_feedback_type()
        return Vector3, Vector3

    # ------------------------------------------------------------------ commands
    def _reject(self, why: str) -> None:
        self.counters['rejected'] += 1
        self._rare.warning('rejected', f'rejected command: {why}')

    def _on_command(self, msg: Any) -> None:
        now = time.monotonic_ns()
        if self._refusing(now):
            return
        if self.kind is GuardMessage.FLOAT64_ARRAY:
            out, labelled = self._efforts(msg)
        else:
            out, labelled = self._force(msg), False
        if out is None:
            return
        fresh_since = now
        if not labelled:
            # by arrival and content: the same values count from their first arrival
            values = self._values(out)
            if values == self._same:
                fresh_since = self._same_since_ns
                if now - fresh_since > self._timeout_ns:
                    self.counters['repeated'] += 1
                    return
            else:
                self._same, self._same_since_ns = values, now
        self.pub.publish(out)
        self.counters['forwarded'] += 1
        self._last_ns = fresh_since
        if self.stale and now - fresh_since <= self._timeout_ns:
            self.stale = False
            self.get_logger().info('fresh commands again: forwarding')

    def _values(self, out: Any) -> Tuple[float, ...]:
        if self.kind is GuardMessage.FLOAT64_ARRAY:
            return tuple(out.data)
        vec = out.wrench.force if self.kind is GuardMessage.WRENCH_STAMPED else (
            out.force if self.kind is GuardMessage.OMNI_FEEDBACK else out)
        return (vec.x, vec.y, vec.z)

    def _refusing(self, now: int) -> bool:
        """Whether commands are refused now (mixed upstreams, deadman); counts the refusal."""
        n = self.sub.get_publisher_count()
        self.upstreams = n
        if n > 1 and not self._allow_mixed:
            self._set_fault(f'{n} publishers on {guard_of(self.config).input_topic}: refusing '
                            'mixed commands (guard.allow_multiple_publishers)')
            self.counters['refused'] += 1
            return True
        if self.deadman_sub is not None and not self.deadman_ok(now):
            self._set_fault(f'deadman {guard_of(self.config).deadman_topic} released or stale')
            self.counters['deadman'] += 1
            return True
        self._set_fault('')
        return False

    def _set_fault(self, why: str) -> None:
        if why and why != self.fault:
            self.get_logger().error(f'{why}: publishing the safe command')
        elif not why and self.fault:
            self.get_logger().info(f'cleared ({self.fault}): waiting for a fresh command')
        if why and not self.fault:
            self.stale = True        # a command after the fault may count from 1 again
        self.fault = why

    def deadman_ok(self, now: Optional[int] = None) -> bool:
        """Whether the deadman is pressed and fresh (always, without ``guard.deadman_topic``)."""
        if self.deadman_sub is None:
            return True
        if not self._deadman_pressed or self._deadman_ns is None:
            return False
        now = time.monotonic_ns() if now is None else now
        if self._deadman_timeout_ns and now - self._deadman_ns > self._deadman_timeout_ns:
            return False
        return self.deadman_sub.get_publisher_count() >= 1

    def _on_deadman(self, msg: Any) -> None:
        self._deadman_ns = time.monotonic_ns()
        self._deadman_pressed = deadman_pressed(self._deadman_kind, self._deadman_button, msg)

    def _efforts(self, msg: Any) -> Tuple[Any, bool]:
        u = np.asarray(msg.data, dtype=float)
        if u.shape != (self.n,) or not np.all(np.isfinite(u)):
            self._reject(f'expected {self.n} finite efforts, got {u.tolist()[:8]}')
            return None, False
        label = wire.parse_command_label(msg.layout.dim[0].label) if msg.layout.dim else None
        labelled = label is not None and label[1] >= 0
        if labelled:
            assert label is not None
            seq = label[1]
            last = self._last_seq
            if last is not None and (seq == last or (seq < last and not self.stale)):
                self.counters['dropped'] += 1
                return None, True
            self._last_seq = seq
        clipped = np.clip(u, self._lo, self._hi)
        if np.any(clipped != u):
            self.counters['clamped'] += 1
        out = type(msg)()
        out.layout = msg.layout
        out.data = clipped.tolist()
        return out, labelled

    def _force(self, msg: Any) -> Any:
        vec = msg.wrench.force if self.kind is GuardMessage.WRENCH_STAMPED else msg
        f = np.array([vec.x, vec.y, vec.z], dtype=float)
        if not np.all(np.isfinite(f)):
            self._reject(f'expected a finite force, got {f.tolist()}')
            return None
        norm = float(np.linalg.norm(f))
        if norm > self._max_force:
            f = f * (self._max_force / norm)
            self.counters['clamped'] += 1
        return self._force_message(f, msg)

    def _force_message(self, f: np.ndarray, template: Any = None) -> Any:
        from geometry_msgs.msg import Vector3

        vec = Vector3(x=float(f[0]), y=float(f[1]), z=float(f[2]))
        if self.kind is GuardMessage.VECTOR3:
            return vec
        out = self._out_type()
        if self.kind is GuardMessage.OMNI_FEEDBACK:
            out.force = vec
            return out
        if template is not None:
            out.header = template.header
        out.wrench.force = vec
        return out

    def publish_safe_stop(self, wait: float = 0.5) -> bool:
        """Publish the safe command once and wait until it is acknowledged."""
        from rclpy.duration import Duration

        self.pub.publish(self.safe_message())
        return self.pub.wait_for_all_acked(Duration(seconds=wait))

    def safe_message(self) -> Any:
        """Return the safe command: zero effort per joint, or zero force."""
        if self.kind is GuardMessage.FLOAT64_ARRAY:
            out = self._out_type()
            out.data = [0.0] * self.n
            return out
        return self._force_message(np.zeros(3))

    def _check(self) -> None:
        now = time.monotonic_ns()
        if self._last_ns is None:
            return                      # nothing forwarded yet: the driver holds nothing of ours
        if self._refusing_now(now):
            self.pub.publish(self.safe_message())
            self.counters['safe'] += 1
            return
        if now - self._last_ns <= self._timeout_ns:
            return
        if not self.stale:
            self.stale = True
            self.counters['timeouts'] += 1
            self.get_logger().warning(
                f'no fresh command for {self._timeout_ns * 1e-9:g} s: publishing the safe '
                'command', throttle_duration_sec=_THROTTLE)
        self.pub.publish(self.safe_message())
        self.counters['safe'] += 1

    def _refusing_now(self, now: int) -> bool:
        """Check the faults between commands (a second publisher, the deadman let go)."""
        n = self.sub.get_publisher_count()
        self.upstreams = n
        mixed = n > 1 and not self._allow_mixed
        released = self.deadman_sub is not None and not self.deadman_ok(now)
        if mixed:
            self._set_fault(f'{n} publishers on {guard_of(self.config).input_topic}: refusing '
                            'mixed commands (guard.allow_multiple_publishers)')
        elif released:
            self._set_fault(f'deadman {guard_of(self.config).deadman_topic} released or stale')
        return mixed or released

    # ------------------------------------------------------------------ diagnostics
    def publish_diagnostics(self) -> None:
        """Publish the guard's status."""
        if self.fault:
            level, text = DiagnosticStatus.ERROR, f'{self.fault}: publishing the safe command'
        elif self._last_ns is None:
            level, text = DiagnosticStatus.WARN, 'waiting for the first command'
        elif self.stale:
            level, text = DiagnosticStatus.ERROR, 'commands stale: publishing the safe command'
        else:
            level, text = DiagnosticStatus.OK, 'forwarding'
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [DiagnosticStatus(
            level=level, name=f'{self.get_name()}: command guard', message=text,
            hardware_id=','.join(self.config.joints),
            values=[KeyValue(key=k, value=str(v)) for k, v in self.counters.items()] + [
                KeyValue(key='publishers', value=str(self.upstreams)),
                KeyValue(key='deadman', value='off' if self.deadman_sub is None else
                         ('pressed' if self.deadman_ok() else 'released'))])]
        self.diag_pub.publish(msg)


def main(args=None) -> int:
    """Run the command guard (``ros2 run tdectl_ros command_guard``)."""
    # spin_executor publishes the safe command on the way out
    return run_node(args, executable='command_guard', table=GUARD, summary=_SUMMARY,
                    factory=CommandGuardNode, run=spin_executor, errors=(ConfigError,),
                    own_signals=True)


if __name__ == '__main__':
    raise SystemExit(main())
