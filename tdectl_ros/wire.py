"""
The wire contract of tdectl: what crosses between the nodes, and what bags hold.

Topic names, their QoS, the label a command carries, and the layout of the
controller's ``~/state`` message, in one place.  Imports nothing (not even
numpy or rclpy), so the simulator, the guard, the recorder, the bag reader and
the tests all read the contract from here; the ROS layer turns the QoS below
into ``rclpy`` profiles (:func:`tdectl_ros.ros.qos.profile`).

Commands (``std_msgs/Float64MultiArray`` efforts, one per joint, N m x
``input.effort_scale``) carry ``layout.dim[0].label`` =
``'stamp_ns=<S>;seq=<N>'``: ``S`` is the header stamp (ns) of the joint state
the command answers (0 for a safe command that answers none), ``N`` a sequence
number that increases by one per published command of one controller run.
``size`` and ``stride`` of that dimension are the number of joints, so the
message is still the flat vector ``JointGroupEffortController`` takes (it
ignores the layout).  The simulator pairs lock-step commands with its states by
``S``; the command guard drops repeated or old sequence numbers, and times
out a command without this label (or without ``seq``) by its content: the
same values are fresh for ``guard.timeout`` from their first arrival.

The ``~/state`` message is a matrix of ``len(STATE_SIGNALS)`` rows by ``n``
joints, row-major: ``data[i * n + j]`` is signal ``i`` of joint ``j``.
``layout.dim[0]`` is labelled ``'signal:' + ','.join(STATE_SIGNALS)`` and
``layout.dim[1]`` ``'joint:' + ','.join(joint_names)``, so a bag is
self-describing.  Row ``stamp`` holds the control-step time (s, the law's time
since activation); ``saturated`` is 1.0 or 0.0.  Quantities a law does not
have are NaN.
"""

from dataclasses import dataclass
from typing import Iterable, Optional, Tuple

__all__ = [
    'CLOCK_TOPIC', 'COMMAND_TOPIC', 'DIAGNOSTIC_SIGNALS', 'DIAGNOSTICS_TOPIC', 'KERNEL_SIGNALS',
    'PLANNING_SIGNALS', 'STEP_SIGNALS', 'JOINT_STATES_TOPIC', 'QoS',
    'RECORDED_TOPICS', 'STATE_SIGNALS', 'STATE_TOPIC', 'CONTROLLER_NODE', 'command_label',
    'joint_label', 'parse_command_label', 'parse_labels', 'signal_label', 'QOS',
]

#: Node name of the controller (its private topics live under it).
CONTROLLER_NODE = 'tde_controller'

JOINT_STATES_TOPIC = '/joint_states'
COMMAND_TOPIC = '/effort_controller/commands'
STATE_TOPIC = f'/{CONTROLLER_NODE}/state'
DIAGNOSTICS_TOPIC = '/diagnostics'
CLOCK_TOPIC = '/clock'
#: ``sim_robot``: ``true`` once ``sim.duration`` has been simulated (transient local).
SIM_DONE_TOPIC = '/sim_robot/done'
#: ``command_guard``: the commands it forwards, by default.
GUARDED_COMMAND_TOPIC = '/tdectl/guarded_commands'

#: What ``recorder`` records by default: the closed loop.
RECORDED_TOPICS = (JOINT_STATES_TOPIC, COMMAND_TOPIC, STATE_TOPIC, DIAGNOSTICS_TOPIC,
                   CLOCK_TOPIC)

# Message types (ROS 2 names, as bags store them).
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
MULTIARRAY_TYPE = 'std_msgs/msg/Float64MultiArray'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'


@dataclass(frozen=True)
class QoS:
    """A QoS profile as data: ``reliable`` or best effort, history depth, latched or not."""

    reliable: bool
    depth: int
    transient_local: bool = False


#: The QoS of each endpoint of the contract.
QOS = {
    # ros2_control's JointGroupEffortController subscribes reliable, depth 1; a
    # best-effort driver subscription matches a reliable publisher too.
    'command': QoS(reliable=True, depth=1),
    # The simulator's joint states: reliable with a deep history, so that a recorder
    # or a probe in another process that falls behind for a while misses no sample
    # (a reliable writer drops what falls out of its history before it is acknowledged).
    'joint_states_sim': QoS(reliable=True, depth=100),
    'joint_states_sim_lockstep': QoS(reliable=True, depth=1000),
    # The controller takes joint states best effort: that matches reliable and
    # best-effort publishers alike, and a late sample is worth nothing.
    'joint_states_in': QoS(reliable=False, depth=10),
    'commands_in': QoS(reliable=True, depth=10),
    # ~/state at up to 1 kHz: the same reason (a recorder must get every step).
    'state': QoS(reliable=True, depth=1000),
    'diagnostics': QoS(reliable=True, depth=10),
    'clock': QoS(reliable=True, depth=10),
    'done': QoS(reliable=True, depth=1, transient_local=True),
}

STATE_SIGNALS: Tuple[str, ...] = (
    'stamp',      # s, time of the control step
    'q',          # rad, measured position used by the step
    'qd_est',     # rad/s, velocity used by the law
    'yd',         # rad, reference
    'yd_dot',     # rad/s, reference velocity
    'error',      # rad, q - yd
    'tau_cmd',    # N m, commanded torque (before saturation)
    'u',          # N m, applied torque (what was published)
    'saturated',  # 1.0 where tau_cmd lies outside the limits
    'D_hat',      # rad/s^2, TDE-error estimate
    'theta_hat',  # adaptive saturation-deviation bound
    'lambda1',    # rad, auxiliary state
    'lambda2',    # rad/s, auxiliary state
    'e1',         # rad, backstepping error
    'e2',         # rad/s, backstepping error
    'acc_est',    # rad/s^2, delayed acceleration estimate
    'effort_min',  # N m, lower torque limit (constant; makes a bag self-describing)
    'effort_max',  # N m, upper torque limit
    # the planning law (PLANNING_SIGNALS; NaN for the others): what it planned and learned
    'plan_offset',        # rad, planned reference minus yd
    'tau_plan',           # N m, torque the plan expects
    'demand_hat',         # N m, learned torque demand along yd
    'inertia_hat',        # kg m^2, learned effective inertia
    'model_error',        # N m, forward-validation RMS error of the demand model
    'anticipation_mode',  # 0 reactive, 1 learning, 2 active, 3 fallback
)

#: Rows of ``~/state`` the controller fills from the step itself (time, measurement, the
#: torques, the limits); every other row is a law diagnostic.
STEP_SIGNALS: Tuple[str, ...] = ('stamp', 'q', 'tau_cmd', 'u', 'saturated', 'effort_min',
                                 'effort_max')
#: Rows a planning law fills around its tracker's step (NaN for the other laws).
PLANNING_SIGNALS: Tuple[str, ...] = ('plan_offset', 'tau_plan', 'demand_hat', 'inertia_hat',
                                     'model_error', 'anticipation_mode')
#: The law diagnostics (``StepResult.diagnostics``), in ``STATE_SIGNALS`` order; a law that
#: lacks a quantity reports NaN for it (never a zero that looks real).
DIAGNOSTIC_SIGNALS: Tuple[str, ...] = tuple(s for s in STATE_SIGNALS if s not in STEP_SIGNALS)
#: The diagnostics a scalar law kernel writes: one output row each, in this order.
KERNEL_SIGNALS: Tuple[str, ...] = tuple(s for s in DIAGNOSTIC_SIGNALS
                                        if s not in PLANNING_SIGNALS)

_STAMP = 'stamp_ns='
_SEQ = 'seq='


def command_label(stamp_ns: int, seq: int) -> str:
    """Label of ``layout.dim[0]`` of a command answering the state stamped ``stamp_ns``."""
    return f'{_STAMP}{int(stamp_ns)};{_SEQ}{int(seq)}'


def parse_command_label(label: str) -> Optional[Tuple[int, int]]:
    """
    Return ``(stamp_ns, seq)`` of a command label, or None if it is not one.

    A label with only ``stamp_ns=<S>`` (older bags) gives ``seq = -1``.
    """
    if not label.startswith(_STAMP):
        return None
    head, _, tail = label[len(_STAMP):].partition(';')
    try:
        stamp = int(head)
        seq = int(tail[len(_SEQ):]) if tail.startswith(_SEQ) else -1
    except ValueError:
        return None
    return stamp, seq


def signal_label() -> str:
    """Label of ``layout.dim[0]`` of ``~/state``."""
    return 'signal:' + ','.join(STATE_SIGNALS)


def joint_label(joints: Iterable[str]) -> str:
    """Label of ``layout.dim[1]`` of ``~/state``."""
    return 'joint:' + ','.join(joints)


def parse_labels(signal_lbl: str, joint_lbl: str) -> Tuple[Tuple[str, ...], Tuple[str, ...]]:
    """Return ``(signals, joints)`` from the two dimension labels of ``~/state``."""
    if not signal_lbl.startswith('signal:') or not joint_lbl.startswith('joint:'):
        raise ValueError(f'not a tdectl state layout: {signal_lbl!r}, {joint_lbl!r}')
    return (tuple(signal_lbl[len('signal:'):].split(',')),
            tuple(joint_lbl[len('joint:'):].split(',')))
