"""
Output adapters: from the controller's clipped joint torques to what a driver takes.

Pure numpy conversions plus thin message builders that import their message
classes only when called (importing this module needs no ROS).  The
adapter is chosen by the node parameter ``output.adapter``; there is one
class per kind (:class:`Float64ArrayAdapter`, :class:`JointStateEffortAdapter`,
:class:`CartesianForceAdapter`), made by :func:`make_output_adapter`:

================== ============================== =====================================
adapter            message                        fits
================== ============================== =====================================
float64_array      std_msgs/Float64MultiArray,    ros2_control JointGroupEffortController
(default)          one effort per joint (N m x    (reliable, depth 1; holds the last
                   input.effort_scale)            command: publish zeros to stop); a
                                                  bridge to HD_CURRENT_JOINT_TORQUE
                                                  (mN m, raw torque: see
                                                  core.omni.raw_torque_from_joint_torque)
joint_state_effort sensor_msgs/JointState, names  drivers or loggers taking named
                   and effort only                joint efforts
cartesian_force    geometry_msgs/WrenchStamped    Phantom Omni / Geomagic Touch drivers
                   (output.frame_id) or           taking a Cartesian force in N (no
                   geometry_msgs/Vector3          maintained ROS 2 driver takes joint
                   (output.message)               torques)
================== ============================== =====================================

Phantom Omni drivers (from their public sources; details in docs/omni.md).
All publish the names waist, shoulder, elbow, yaw, pitch, roll.

================ ======================== ========================== ===================
driver           joint states             force input (N)            output.axes
================ ======================== ========================== ===================
omni_common [1]  /phantom/joint_states,   omni_msgs/OmniFeedback on  OMNI_COMMON_AXES
                 position only, waist =   /phantom/force_feedback    (driver swaps
                 -raw0, elbow = raw2 -    (field ``force``)          y and z) [2]
                 raw1
AleBarte [3]     /touch/joint_states,     WrenchStamped on           OMNI_COMMON_AXES
                 same conventions         /touch/force_feedback
kinisi [4]       <device>/joint_states    Vector3 on                 identity (goes to
                 (off by default), raw    <device>/force_command     HD_CURRENT_FORCE)
                 angles + velocity
saw [5]          /<arm>/measured_js, raw  WrenchStamped on           identity (goes to
                 angles, velocity,        /<arm>/servo_cf            HD_CURRENT_FORCE)
                 effort in mN m
================ ======================== ========================== ===================

[1] ROS 1 ``bharatm11/Geomagic_Touch_ROS_Drivers`` and its ROS 2 ports
``stevens-armlab/Geomagic_Touch_ROS2``, ``goldengeko/Geomagic_Touch_ROS2``.
[2] ``omni_common/src/omni_state.cpp``: position ``(x, -z, y)`` of the
device frame, ``HD_CURRENT_FORCE = (Fx, Fz, -Fy)``.
[3] ``AleBarte/Geomagic_Touch_ROS2_Drivers`` (node name ``touch``).
[4] ``kinisi-robotics/phantom_touch_ros2``: publishes
``HD_CURRENT_JOINT_ANGLES`` as they are; force passed to ``hdSetDoublev``.
[5] ``jhu-saw/sawSensablePhantom`` (CRTK): ``HD_CURRENT_JOINT_ANGLES`` and
``HD_LAST_JOINT_TORQUE`` as they are.

``omni_msgs/OmniFeedback`` is not available here.  A user of the omni_common
family publishes the adapter's ``geometry_msgs/Vector3`` (``output.message:
vector3``) and relays it into the ``force`` field of an ``OmniFeedback``
(``position`` is only used by that driver's commented-out lock mode), e.g. a
ten-line node in a workspace that has ``omni_msgs``.  **That path is untested
here.**  Note that the ROS 1 omni_common driver subtracts ``0.001 * velocity``
(mm/s) from the force it receives (a small damping of its own).

Cartesian force mapping: the controller's torques (already clipped to the
joint limits) are expanded to the three base joints (zero for joints the
controller does not drive), mapped to ``F = J(q)^-T tau`` at the gimbal
centre in the omni base frame with
:func:`tdectl_ros.core.omni.force_from_joint_torque` (damped near
singularities, magnitude bounded by ``output.max_force``, ``limited`` flag),
and rotated into the driver frame, ``F_driver = A F``, with ``A`` the signed
permutation matrix ``output.axes`` (row-major, 9 values).  The force does
not move the gimbal joints; with the shoulder not controlled, its torque is
zero and the force is what a locked shoulder would see: on hardware the
shoulder is not locked by this, the user (or a fixture) must hold it.
"""

from abc import ABC, abstractmethod
import array
from dataclasses import dataclass
import functools
import math
import struct
from typing import Any, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .convert import ConversionError, JointMap
from .. import wire
from ..core.config import Config, OutputConfig
from ..core.modes import ForceMessage, OutputKind
from ..core.omni import (base_joint_index, force_from_joint_torque, joint_torque_from_force,
                         raw_to_joint_angles)

__all__ = [
    'CartesianForceAdapter', 'Float64ArrayAdapter', 'ForceCommand', 'ForceMapping',
    'JointStateEffortAdapter', 'OMNI_COMMON_NAMES', 'OutputAdapter', 'axes_matrix',
    'base_angles_from_joint_state', 'cartesian_force_command', 'clip_to_limits', 'expand_to_base',
    'fake_omni_common_joint_state', 'float64_multiarray_cdr', 'from_driver_frame',
    'joint_torque_from_driver_force', 'make_output_adapter', 'to_driver_frame', 'to_vector3',
    'to_wrench_stamped',
]

#: The six joint names of the omni_common family, in its publishing order.
OMNI_COMMON_NAMES = ('waist', 'shoulder', 'elbow', 'yaw', 'pitch', 'roll')


def axes_matrix(values: Any) -> np.ndarray:
    """
    Return the 3x3 signed permutation matrix of ``values`` (9 numbers, row-major).

    Raises
    ------
    ConversionError
        If there are not 9 values or the matrix is not a signed permutation
        (one +-1 per row and per column, zeros elsewhere).

    """
    try:
        arr = np.asarray([float(v) for v in values], dtype=float)
    except (TypeError, ValueError) as err:
        raise ConversionError(f'output.axes: expected 9 numbers, got {values!r}') from err
    if arr.shape != (9,):
        raise ConversionError(f'output.axes: expected 9 values (a row-major 3x3 matrix), '
                              f'got {arr.size}')
    a = arr.reshape(3, 3)
    ok = (np.all(np.isin(a, (-1.0, 0.0, 1.0)))
          and np.all(np.count_nonzero(a, axis=0) == 1)
          and np.all(np.count_nonzero(a, axis=1) == 1))
    if not ok:
        raise ConversionError(f'output.axes: expected a signed permutation matrix (one +-1 '
                              f'per row and column), got {a.tolist()}')
    return a


def to_driver_frame(axes: np.ndarray, vec: Any) -> np.ndarray:
    """Return ``A @ vec``: a vector of the omni base frame in the driver's frame."""
    return np.einsum('ij,...j->...i', axes, np.asarray(vec, dtype=float))


def from_driver_frame(axes: np.ndarray, vec: Any) -> np.ndarray:
    """Return ``A^T @ vec``: the inverse of :func:`to_driver_frame` (A is orthogonal)."""
    return np.einsum('ji,...j->...i', axes, np.asarray(vec, dtype=float))


@dataclass(frozen=True)
class ForceMapping:
    """
    The Cartesian-force part of ``output.*``, ready for the math.

    Attributes
    ----------
    axes : numpy.ndarray, (3, 3)
        Signed permutation from the omni base frame to the driver frame.
    max_force : float
        Bound on the force magnitude, N.
    force_scale : float
        Wire units per N.
    base_joints : tuple of str
        Message names of the waist, shoulder and elbow (for ``J(q)``).
    raw_angles : bool
        The message carries raw OpenHaptics angles (kinisi, saw).
    message : ForceMessage
        ``wrench_stamped`` or ``vector3``.
    frame_id : str
        Header frame of ``WrenchStamped``.

    """

    axes: np.ndarray
    max_force: float = 3.3
    force_scale: float = 1.0
    base_joints: Tuple[str, ...] = ('waist', 'shoulder', 'elbow')
    raw_angles: bool = False
    message: ForceMessage = ForceMessage.WRENCH_STAMPED
    frame_id: str = ''

    @classmethod
    def from_output(cls, out: OutputConfig) -> 'ForceMapping':
        """Build from the validated ``output`` section of a :class:`Config`."""
        return cls(axes=axes_matrix(out.axes), max_force=out.max_force,
                   force_scale=out.force_scale, base_joints=tuple(out.base_joints),
                   raw_angles=out.raw_angles, message=ForceMessage(out.message),
                   frame_id=out.frame_id)


def expand_to_base(joints: Sequence[str], tau: Any) -> np.ndarray:
    """
    Return the 3 base-joint torques for controlled ``joints``, zero elsewhere, N m.

    ``joints`` are the controller's joint names (``waist``, ``shoulder``,
    ``elbow``, optionally prefixed); ``tau`` has one value per name.
    """
    t = np.asarray(tau, dtype=float)
    if t.shape != (len(joints),):
        raise ConversionError(f'tau: expected shape ({len(joints)},) for joints '
                              f'{list(joints)}, got {t.shape}')
    out = np.zeros(3)
    for name, value in zip(joints, t):
        try:
            out[base_joint_index(name)] = value
        except ValueError as err:
            raise ConversionError(f'joints: {err}') from None
    return out


def base_angles_from_joint_state(msg_names: Sequence[str], positions: Sequence[float],
                                 mapping: ForceMapping, jmap: Optional[JointMap] = None
                                 ) -> np.ndarray:
    """
    Return omni_common ``(waist, shoulder, elbow)`` angles from a JointState's fields, rad.

    The three ``mapping.base_joints`` are selected by name; raw OpenHaptics
    angles (``mapping.raw_angles``) are converted with
    :func:`~tdectl_ros.core.omni.raw_to_joint_angles`.  ``jmap`` (a 3-joint
    map of the base joints, optional) applies signs/offsets first.

    Raises
    ------
    ConversionError
        If a base joint is missing or a position is not finite.

    """
    bmap = JointMap(names=mapping.base_joints) if jmap is None else jmap
    if len(positions) != len(msg_names):
        raise ConversionError(f'JointState.position: expected {len(msg_names)} values '
                              f'(one per name), got {len(positions)}')
    index = bmap.index_in(msg_names)
    q = bmap.positions_to_controller(np.asarray(positions, dtype=float)[index].tolist())
    if not np.all(np.isfinite(q)):
        raise ConversionError(f'JointState.position: non-finite base angle {q.tolist()}')
    return raw_to_joint_angles(q) if mapping.raw_angles else q


class ForceCommand(NamedTuple):
    """
    A Cartesian force command and what the mapping did.

    Attributes
    ----------
    force : numpy.ndarray, (3,)
        Force in the driver frame and wire units (N x ``force_scale``).
    force_base : numpy.ndarray, (3,)
        The same force in the omni base frame, N.
    tau_applied : numpy.ndarray, (3,)
        Base-joint torque the force produces, ``J^T F``, N m.
    limited : bool
        True if the force was damped or clipped near a singularity / at
        ``max_force`` (then ``tau_applied`` differs from the request).
    sigma_min : float
        Smallest singular value of ``J``, m/rad.

    """

    force: np.ndarray
    force_base: np.ndarray
    tau_applied: np.ndarray
    limited: bool
    sigma_min: float


def cartesian_force_command(q_base: Any, tau: Any, joints: Sequence[str],
                            mapping: ForceMapping, *, l1: Optional[float] = None,
                            l2: Optional[float] = None) -> ForceCommand:
    """
    Map clipped controller torques to the driver's Cartesian force.

    Parameters
    ----------
    q_base : array_like, (3,)
        Measured omni_common base angles (waist, shoulder, elbow), rad.
    tau : array_like, (n,)
        Controller torques after clipping, N m, one per name in ``joints``.
    joints : sequence of str
        Controlled joint names (each a base joint, optionally prefixed).
    mapping : ForceMapping
        Axes, max force and scale.
    l1, l2 : float, optional
        Link lengths, m (default 133.35 mm).

    Returns
    -------
    ForceCommand
        Force in the driver frame, and the diagnostics.

    """
    q = np.asarray(q_base, dtype=float)
    if q.shape != (3,) or not np.all(np.isfinite(q)):
        raise ConversionError(f'q_base: expected 3 finite angles (rad), got {q.tolist()}')
    tau3 = expand_to_base(joints, tau)
    if not np.all(np.isfinite(tau3)):
        raise ConversionError(f'tau: expected finite torques, got {tau3.tolist()}')
    kwargs = {k: v for k, v in (('l1', l1), ('l2', l2)) if v is not None}
    res = force_from_joint_torque(q, tau3, max_force=mapping.max_force, **kwargs)
    f_drv = to_driver_frame(mapping.axes, res.force) * mapping.force_scale
    return ForceCommand(f_drv, res.force, res.tau_applied, bool(res.limited),
                        float(res.sigma_min))


def to_vector3(force: Any) -> Any:
    """Build a ``geometry_msgs/Vector3`` from a 3-vector."""
    from geometry_msgs.msg import Vector3

    f = [float(v) for v in np.asarray(force, dtype=float)]
    return Vector3(x=f[0], y=f[1], z=f[2])


def to_wrench_stamped(force: Any, stamp: Any, frame_id: str = '') -> Any:
    """Build a ``geometry_msgs/WrenchStamped`` with ``force`` and zero torque."""
    from geometry_msgs.msg import WrenchStamped

    msg = WrenchStamped()
    msg.header.stamp = stamp.to_msg() if hasattr(stamp, 'to_msg') else stamp
    msg.header.frame_id = frame_id
    msg.wrench.force = to_vector3(force)
    return msg


def _stamp_msg(stamp_ns: int) -> Any:
    from builtin_interfaces.msg import Time

    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def clip_to_limits(u: Any, lower: Sequence[float], upper: Sequence[float],
                   safe: Any) -> List[float]:
    """
    Return the torque the node puts on the wire for ``u``: clipped to the limits, as floats.

    Each entry is ``min(max(u_i, lower_i), upper_i)``; a non-finite entry is
    ``safe_i``, and a ``u`` of the wrong length is ``safe`` whole (``safe``:
    inside the limits, ``TorqueLimits.safe_torque``).  The node's last clip
    before the output adapter, in Python floats: for the few joints of an arm
    several times cheaper than the same in numpy (``TorqueLimits.clip``, which
    ``test/ros/test_adapters.py`` checks it against).
    """
    values = u.tolist() if isinstance(u, np.ndarray) else list(u)
    if len(values) != len(lower):
        return [float(x) for x in safe]
    return [float(s) if not math.isfinite(x) else (lo if x < lo else hi if x > hi else float(x))
            for x, lo, hi, s in zip(values, lower, upper, safe)]


@functools.lru_cache(maxsize=256)
def _cdr_struct(size: int, n: int) -> struct.Struct:
    """Return the ``Struct`` of a one-dim ``Float64MultiArray`` (label ``size`` with NUL, n)."""
    pad = -(8 + size) % 4                    # ``size`` after the label: aligned to 4
    pad8 = -(8 + size + pad + 16) % 8        # the doubles: aligned to 8
    return struct.Struct(f'<4sII{size - 1}s{1 + pad}xIIII{pad8}x{n}d')


def float64_multiarray_cdr(label: bytes, data: Sequence[float]) -> bytes:
    """
    Serialize a ``std_msgs/Float64MultiArray`` with one dimension ``(label, n, n)`` and ``data``.

    The bytes rmw's serializer writes for the same message (plain CDR, little
    endian, alignment counted after the 4-byte encapsulation header: the
    dimension count, the label as a length-prefixed NUL-terminated string
    padded to 4, ``size``, ``stride``, ``data_offset = 0``, the data's length
    padded to 8, the doubles), with the padding zeroed; ``Publisher.publish``
    sends them without converting a Python message
    (``test/ros/test_adapters.py`` checks them against ``rclpy.serialization``
    both ways).
    """
    n = len(data)
    size = len(label) + 1
    return _cdr_struct(size, n).pack(b'\x00\x01\x00\x00', 1, size, label, n, n, 0, n, *data)


class OutputAdapter(ABC):
    """
    The command message of one output kind.

    :meth:`message` returns the message for clipped torques ``u`` (N m); the
    node publishes it.  ``answer_ns`` is the stamp of the joint state the
    command answers (0 for none), ``seq`` the command's sequence number,
    ``stamp_ns`` the node's clock now; ``q_base`` are the Omni base angles of
    the sample (cartesian force only).  The second item of the result is the
    :class:`ForceCommand` of a force adapter, else None.
    """

    kind: OutputKind
    #: Whether the message carries ``stamp_ns`` (the node reads its clock only then).
    stamped = True

    def __init__(self, joints: Sequence[str], jmap: Optional[JointMap] = None):
        self.joints = tuple(joints)
        self.jmap = JointMap(names=self.joints) if jmap is None else jmap
        self._gains = tuple(self.jmap._arrays[2].tolist())     # the effort gains, as floats

    @property
    def needs_base_angles(self) -> bool:
        """Whether :meth:`message` needs the Omni base angles of the sample."""
        return False

    @abstractmethod
    def msg_type(self) -> Any:
        """Return the message class to create the publisher with."""

    @abstractmethod
    def message(self, u: Any, *, answer_ns: int = 0, seq: int = 0, stamp_ns: int = 0,
                q_base: Any = None) -> Tuple[Any, Optional[ForceCommand]]:
        """Build the command message for clipped torques ``u``."""

    def payload(self, u: Any, *, answer_ns: int = 0, seq: int = 0, stamp_ns: int = 0,
                q_base: Any = None) -> Tuple[Any, Optional[ForceCommand]]:
        """
        Return what the node publishes for ``u``: :meth:`message`'s, or it serialized.

        ``Publisher.publish`` takes a message or its serialized bytes; an adapter
        that writes the bytes directly (:class:`Float64ArrayAdapter`) spares the
        control thread the message's fill and rclpy's conversion of it.
        """
        return self.message(u, answer_ns=answer_ns, seq=seq, stamp_ns=stamp_ns, q_base=q_base)

    def zero_message(self, *, answer_ns: int = 0, seq: int = 0, stamp_ns: int = 0) -> Any:
        """Build the safe command (zero torque, or zero force for a force adapter)."""
        return self.message(np.zeros(len(self.joints)), answer_ns=answer_ns, seq=seq,
                            stamp_ns=stamp_ns)[0]

    def _checked_wire(self, u: Any) -> List[float]:
        """Return the wire efforts of ``u`` (``jmap``'s effort gain), all finite, one per joint."""
        values = u.tolist() if isinstance(u, np.ndarray) else list(u)
        gains = self._gains
        try:
            wire_u = ([float(x) * g for x, g in zip(values, gains)]
                      if len(values) == len(gains) else [])
        except (TypeError, ValueError):
            wire_u = []
        if not wire_u or not all(map(math.isfinite, wire_u)):
            raise ConversionError(f'u: expected {len(self.joints)} finite efforts, got {values}')
        return wire_u

    def _wire_efforts(self, u: Any) -> 'array.array[float]':
        """Return the wire efforts of ``u`` (``jmap``'s effort gain) for a message field."""
        return array.array('d', self._checked_wire(u))


class Float64ArrayAdapter(OutputAdapter):
    """
    ``std_msgs/Float64MultiArray`` efforts, one per joint (ros2_control's effort controllers).

    ``layout.dim[0]`` carries :func:`tdectl_ros.wire.command_label` (the answered
    stamp and the sequence number); the data stay the flat vector an effort
    controller takes.  One message object is reused; the node publishes
    :meth:`payload`, the same message serialized directly.
    """

    kind = OutputKind.FLOAT64_ARRAY
    stamped = False

    def __init__(self, joints: Sequence[str], jmap: Optional[JointMap] = None):
        super().__init__(joints, jmap)
        from std_msgs.msg import Float64MultiArray, MultiArrayDimension

        n = len(self.joints)
        self._msg = Float64MultiArray()
        self._dim = MultiArrayDimension(label='', size=n, stride=n)
        self._msg.layout.dim = [self._dim]

    def msg_type(self) -> Any:
        """Return ``Float64MultiArray``."""
        from std_msgs.msg import Float64MultiArray
        return Float64MultiArray

    def message(self, u: Any, *, answer_ns: int = 0, seq: int = 0, stamp_ns: int = 0,
                q_base: Any = None) -> Tuple[Any, Optional[ForceCommand]]:
        """Fill the reused message with the wire efforts of ``u``."""
        self._dim.label = wire.command_label(answer_ns, seq)
        self._msg.data = self._wire_efforts(u)
        return self._msg, None

    def payload(self, u: Any, *, answer_ns: int = 0, seq: int = 0, stamp_ns: int = 0,
                q_base: Any = None) -> Tuple[Any, Optional[ForceCommand]]:
        """Return :meth:`message` serialized (:func:`float64_multiarray_cdr`), written directly."""
        return float64_multiarray_cdr(wire.command_label(answer_ns, seq).encode('ascii'),
                                      self._checked_wire(u)), None


class JointStateEffortAdapter(OutputAdapter):
    """``sensor_msgs/JointState`` with the joint names and the efforts only."""

    kind = OutputKind.JOINT_STATE_EFFORT

    def __init__(self, joints: Sequence[str], jmap: Optional[JointMap] = None):
        super().__init__(joints, jmap)
        from sensor_msgs.msg import JointState

        self._msg = JointState()
        self._msg.name = list(self.joints)

    def msg_type(self) -> Any:
        """Return ``JointState``."""
        from sensor_msgs.msg import JointState
        return JointState

    def message(self, u: Any, *, answer_ns: int = 0, seq: int = 0, stamp_ns: int = 0,
                q_base: Any = None) -> Tuple[Any, Optional[ForceCommand]]:
        """Fill the reused message; ``header.stamp`` is the answered stamp (or now)."""
        efforts = self._wire_efforts(u)
        sec, nanosec = divmod(int(answer_ns or stamp_ns), 1_000_000_000)
        self._msg.header.stamp.sec, self._msg.header.stamp.nanosec = sec, nanosec
        self._msg.effort = efforts
        return self._msg, None


class CartesianForceAdapter(OutputAdapter):
    """
    The Omni drivers' Cartesian force: ``WrenchStamped`` or ``Vector3`` (``output.message``).

    ``F = J(q)^-T tau`` at the base angles of the sample, damped near
    singularities and bounded by ``output.max_force``; the safe command is the
    zero force.  A ``WrenchStamped`` header carries the answered stamp (the
    simulator's fake driver pairs lock-step commands by it).
    """

    kind = OutputKind.CARTESIAN_FORCE

    def __init__(self, joints: Sequence[str], mapping: ForceMapping,
                 jmap: Optional[JointMap] = None):
        super().__init__(joints, jmap)
        self.mapping = mapping
        expand_to_base(self.joints, np.zeros(len(self.joints)))  # validates the names

    @property
    def needs_base_angles(self) -> bool:
        """Return True: the force depends on the pose."""
        return True

    def msg_type(self) -> Any:
        """Return ``Vector3`` or ``WrenchStamped``."""
        if self.mapping.message is ForceMessage.VECTOR3:
            from geometry_msgs.msg import Vector3
            return Vector3
        from geometry_msgs.msg import WrenchStamped
        return WrenchStamped

    def _wrap(self, force: np.ndarray, stamp_ns: int) -> Any:
        if self.mapping.message is ForceMessage.VECTOR3:
            return to_vector3(force)
        return to_wrench_stamped(force, _stamp_msg(stamp_ns), self.mapping.frame_id)

    def message(self, u: Any, *, answer_ns: int = 0, seq: int = 0, stamp_ns: int = 0,
                q_base: Any = None) -> Tuple[Any, Optional[ForceCommand]]:
        """Map ``u`` to the force at ``q_base``."""
        if q_base is None:
            raise ConversionError('q_base: the cartesian_force adapter needs the measured '
                                  'base angles')
        cmd = cartesian_force_command(q_base, u, self.joints, self.mapping)
        return self._wrap(cmd.force, answer_ns or stamp_ns), cmd

    def zero_message(self, *, answer_ns: int = 0, seq: int = 0, stamp_ns: int = 0) -> Any:
        """Return the zero force (needs no pose)."""
        return self._wrap(np.zeros(3), answer_ns or stamp_ns)


def make_output_adapter(cfg: Config, jmap: Optional[JointMap] = None) -> OutputAdapter:
    """Return the adapter of ``cfg.output.adapter`` for the controlled joints."""
    kind = OutputKind(cfg.output.adapter)
    if kind is OutputKind.FLOAT64_ARRAY:
        return Float64ArrayAdapter(cfg.joints, jmap)
    if kind is OutputKind.JOINT_STATE_EFFORT:
        return JointStateEffortAdapter(cfg.joints, jmap)
    return CartesianForceAdapter(cfg.joints, ForceMapping.from_output(cfg.output), jmap)


def fake_omni_common_joint_state(q_base: Any, gimbal: Sequence[float] = (0.0, 0.0, 0.0)
                                 ) -> Tuple[Tuple[str, ...], list]:
    """
    Return ``(names, positions)`` as the omni_common driver publishes them (position only).

    ``q_base`` are the simulated omni_common base angles (waist, shoulder,
    elbow), rad; ``gimbal`` the yaw, pitch, roll values to report.
    """
    q = np.asarray(q_base, dtype=float)
    if q.shape != (3,):
        raise ConversionError(f'q_base: expected shape (3,), got {q.shape}')
    return OMNI_COMMON_NAMES, [float(v) for v in q] + [float(v) for v in gimbal]


def joint_torque_from_driver_force(q_base: Any, force_driver: Any, mapping: ForceMapping,
                                   active: Sequence[int] = (0, 1, 2)) -> np.ndarray:
    """
    Return the joint torque a driver-frame force produces, ``J^T A^T F / scale``, N m.

    What a fake driver in the simulator applies on receiving the force
    message; ``active`` selects the simulated joints (indices into waist,
    shoulder, elbow).
    """
    f = from_driver_frame(mapping.axes, force_driver) / mapping.force_scale
    tau = joint_torque_from_force(np.asarray(q_base, dtype=float), f)
    return tau[..., list(active)]
