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
stalled controller, a cut network link, a stopped clock all end there.  A
command is fresh when it is well formed (one finite value per joint, a finite
force) and, for efforts, its sequence number (``layout.dim[0].label``,
:func:`tdectl_ros.wire.command_label`) is newer than the last one forwarded; a
repeated sequence number is always dropped (a stuck publisher re-sending one
message does not keep the robot going), an older one is dropped unless the
guard has timed out (a restarted controller counts from 1 again).

``guard.message: omni_feedback`` relays the controller's ``geometry_msgs/Vector3``
force into the ``force`` field of ``omni_msgs/OmniFeedback`` (the omni_common
drivers' input), when that package is importable (build it in your workspace;
it has no pip wheel).  The guard publishes ``/diagnostics`` at
``diagnostics.period``.
"""

import time
from typing import Any, Dict, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from tdectl_ros import wire
from tdectl_ros.core.config import GUARD
from tdectl_ros.core.errors import ConfigError
from tdectl_ros.core.modes import GuardMessage
from tdectl_ros.ros.params import declare_node_parameters, read_config
from tdectl_ros.ros.qos import profile
from tdectl_ros.ros.spin import run_node, spin_executor

__all__ = ['CommandGuardNode', 'main']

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


class CommandGuardNode(Node):
    """
    Forward, clamp and time out commands on their way to a driver.

    Attributes
    ----------
    counters : dict
        ``forwarded``, ``clamped`` (forwarded with a value changed by the
        bounds), ``dropped`` (repeated or old sequence number), ``rejected``
        (malformed), ``timeouts`` (episodes), ``safe`` (safe commands published).
    stale : bool
        Whether the guard is publishing the safe command for lack of fresh ones.

    """

    def __init__(self, node_name: str = 'command_guard', **kwargs: Any):
        super().__init__(node_name, **kwargs)
        declare_node_parameters(self, GUARD, all_read_only=True)
        cfg = read_config(self, GUARD)
        self.config = cfg
        g = cfg.guard
        self.kind = GuardMessage(g.message)
        self.n = cfg.n_joints
        self._lo = np.asarray(g.effort_min, dtype=float)
        self._hi = np.asarray(g.effort_max, dtype=float)
        self._timeout_ns = int(round(g.timeout * 1e9))
        self._max_force = float(g.max_force)
        in_type, out_type = self._types()
        self._out_type = out_type
        self.counters: Dict[str, int] = {'forwarded': 0, 'clamped': 0, 'dropped': 0,
                                         'rejected': 0, 'timeouts': 0, 'safe': 0}
        self.stale = False
        self._last_ns: Optional[int] = None       # steady time of the last fresh command
        self._last_seq: Optional[int] = None
        self.pub = self.create_publisher(out_type, g.output_topic, profile('command'))
        self.sub = self.create_subscription(in_type, g.input_topic, self._on_command,
                                            profile('commands_in'))
        self.diag_pub = self.create_publisher(DiagnosticArray, wire.DIAGNOSTICS_TOPIC,
                                              profile('diagnostics'))
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(g.check_period, self._check, clock=steady)
        self.create_timer(cfg.diagnostics.period, self.publish_diagnostics, clock=steady)
        self.get_logger().info(
            f'guarding {g.input_topic} -> {g.output_topic} ({self.kind.value}), timeout '
            f'{g.timeout:g} s')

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
        self.get_logger().warning(f'rejected command: {why}', throttle_duration_sec=_THROTTLE)

    def _on_command(self, msg: Any) -> None:
        now = time.monotonic_ns()
        if self.kind is GuardMessage.FLOAT64_ARRAY:
            out = self._efforts(msg)
        else:
            out = self._force(msg)
        if out is None:
            return
        self.pub.publish(out)
        self.counters['forwarded'] += 1
        self._last_ns = now
        if self.stale:
            self.stale = False
            self.get_logger().info('fresh commands again: forwarding')

    def _efforts(self, msg: Any) -> Any:
        u = np.asarray(msg.data, dtype=float)
        if u.shape != (self.n,) or not np.all(np.isfinite(u)):
            self._reject(f'expected {self.n} finite efforts, got {u.tolist()}')
            return None
        label = wire.parse_command_label(msg.layout.dim[0].label) if msg.layout.dim else None
        if label is not None and label[1] >= 0:
            seq = label[1]
            last = self._last_seq
            if last is not None and (seq == last or (seq < last and not self.stale)):
                self.counters['dropped'] += 1
                return None
            self._last_seq = seq
        clipped = np.clip(u, self._lo, self._hi)
        if np.any(clipped != u):
            self.counters['clamped'] += 1
        out = type(msg)()
        out.layout = msg.layout
        out.data = clipped.tolist()
        return out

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
        if self._last_ns is None:
            return                      # nothing forwarded yet: the driver holds nothing of ours
        if time.monotonic_ns() - self._last_ns <= self._timeout_ns:
            return
        if not self.stale:
            self.stale = True
            self.counters['timeouts'] += 1
            self.get_logger().warning(
                f'no fresh command for {self._timeout_ns * 1e-9:g} s: publishing the safe '
                'command', throttle_duration_sec=_THROTTLE)
        self.pub.publish(self.safe_message())
        self.counters['safe'] += 1

    # ------------------------------------------------------------------ diagnostics
    def publish_diagnostics(self) -> None:
        """Publish the guard's status."""
        if self._last_ns is None:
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
            values=[KeyValue(key=k, value=str(v)) for k, v in self.counters.items()])]
        self.diag_pub.publish(msg)


def main(args=None) -> int:
    """Run the command guard (``ros2 run tdectl_ros command_guard``)."""
    # spin_executor publishes the safe command on the way out
    return run_node(args, executable='command_guard', table=GUARD, summary=_SUMMARY,
                    factory=CommandGuardNode, run=spin_executor, errors=(ConfigError,),
                    own_signals=True)


if __name__ == '__main__':
    raise SystemExit(main())
