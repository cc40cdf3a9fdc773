"""
Conversion between ROS joint messages and the controller's joint arrays.

No control math lives here: only selection by joint name, sign, offset and
unit scaling, and validation of what arrives on the wire.

Conventions (per controlled joint ``i``; controller units are rad, rad/s, N m)::

    q_ctrl[i]    = signs[i] * position_scale[i] * q_msg[i] + offsets[i]
    qd_ctrl[i]   = signs[i] * position_scale[i] * qd_msg[i]
    tau_ctrl[i]  = signs[i] * effort_msg[i] / effort_scale[i]
    effort_msg[i] = signs[i] * effort_scale[i] * tau_ctrl[i]      (commands)

so ``position_scale`` is controller units (rad) per wire unit, and
``effort_scale`` is wire units per N m: a driver that reports and takes joint
torque in mN m (OpenHaptics, sawSensablePhantom) uses ``effort_scale=1000.0``.
A sign of -1 flips the joint axis, so it flips position, velocity and torque
together (power stays consistent); the offset applies to positions only.

The functions taking plain sequences work on what rclpy hands over
(``array.array('d')`` or lists) and need no ROS installation; the command
messages are built by the output adapters (:mod:`tdectl_ros.ros.adapters`).
"""

from dataclasses import dataclass
from dataclasses import field
import math
from typing import Any
from typing import Optional
from typing import Sequence
from typing import Tuple

import numpy as np
import numpy.typing as npt

__all__ = [
    'ConversionError',
    'JointMap',
    'JointSample',
    'from_joint_state_msg',
    'joint_state_to_arrays',
]

FloatArray = npt.NDArray[np.float64]


class ConversionError(ValueError):
    """A message or joint mapping does not match what the controller expects."""


def _per_joint(field_name: str, values: Optional[Sequence[float]], n: int,
               default: float) -> Tuple[float, ...]:
    """Return ``values`` as a float tuple of length ``n`` (``default`` when None)."""
    if values is None:
        return (default,) * n
    if isinstance(values, (str, bytes)):
        raise ConversionError(
            f'JointMap.{field_name}: expected a sequence of {n} numbers, got {values!r}')
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError) as err:
        raise ConversionError(
            f'JointMap.{field_name}: expected a sequence of {n} numbers, got {values!r}'
        ) from err
    if len(out) != n:
        raise ConversionError(
            f'JointMap.{field_name}: expected {n} values (one per joint in names), '
            f'got {len(out)}')
    return out


@dataclass(frozen=True)
class JointMap:
    """
    Which message joints the controller uses, in which order, and their units.

    Parameters
    ----------
    names : tuple of str
        Controlled joints, in controller order; unique and non-empty.
    signs : tuple of float, optional
        +1.0 or -1.0 per joint (default all +1.0).
    offsets : tuple of float, optional
        Position offset in rad added after scaling (default all 0.0).
    position_scale : tuple of float, optional
        Controller units per wire unit for positions and velocities, > 0
        (default all 1.0; ``math.pi / 180.0`` for a driver in degrees).
    effort_scale : tuple of float, optional
        Wire units per N m for efforts, > 0 (default all 1.0; 1000.0 for a
        driver in mN m).

    Raises
    ------
    ConversionError
        If a field has the wrong length or an invalid value; the message
        names the field and the expected value.

    """

    names: Tuple[str, ...]
    signs: Optional[Tuple[float, ...]] = None
    offsets: Optional[Tuple[float, ...]] = None
    position_scale: Optional[Tuple[float, ...]] = None
    effort_scale: Optional[Tuple[float, ...]] = None
    # Derived arrays and the name-lookup cache: not part of identity.
    _arrays: Any = field(init=False, repr=False, compare=False, default=None)
    _index_cache: Any = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self) -> None:
        """Validate the fields and normalise them to float tuples."""
        names = self.names
        if isinstance(names, str) or not isinstance(names, (tuple, list)):
            raise ConversionError(
                f'JointMap.names: expected a tuple of joint names, got {names!r}')
        names = tuple(names)
        if not names:
            raise ConversionError('JointMap.names: expected at least one joint name, got ()')
        for i, name in enumerate(names):
            if not isinstance(name, str) or not name:
                raise ConversionError(
                    f'JointMap.names[{i}]: expected a non-empty string, got {name!r}')
        duplicates = sorted({name for name in names if names.count(name) > 1})
        if duplicates:
            raise ConversionError(
                f'JointMap.names: expected unique joint names, repeated: {duplicates}')
        n = len(names)
        signs = _per_joint('signs', self.signs, n, 1.0)
        offsets = _per_joint('offsets', self.offsets, n, 0.0)
        position_scale = _per_joint('position_scale', self.position_scale, n, 1.0)
        effort_scale = _per_joint('effort_scale', self.effort_scale, n, 1.0)
        for i, s in enumerate(signs):
            if s not in (1.0, -1.0):
                raise ConversionError(f'JointMap.signs[{i}]: expected +1.0 or -1.0, got {s!r}')
        for i, o in enumerate(offsets):
            if not math.isfinite(o):
                raise ConversionError(
                    f'JointMap.offsets[{i}]: expected a finite value in rad, got {o!r}')
        for label, scales in (('position_scale', position_scale),
                              ('effort_scale', effort_scale)):
            for i, v in enumerate(scales):
                if not (math.isfinite(v) and v > 0.0):
                    raise ConversionError(
                        f'JointMap.{label}[{i}]: expected a finite value > 0, got {v!r}')
        set_ = object.__setattr__
        set_(self, 'names', names)
        set_(self, 'signs', signs)
        set_(self, 'offsets', offsets)
        set_(self, 'position_scale', position_scale)
        set_(self, 'effort_scale', effort_scale)
        sign = np.array(signs, dtype=np.float64)
        set_(self, '_arrays', (
            sign * np.array(position_scale, dtype=np.float64),   # position gain
            np.array(offsets, dtype=np.float64),
            sign * np.array(effort_scale, dtype=np.float64),     # effort gain, wire per N m
        ))

    @property
    def n(self) -> int:
        """Return the number of controlled joints."""
        return len(self.names)

    def positions_to_controller(self, q_msg: npt.ArrayLike) -> FloatArray:
        """Map wire positions (controller order) to controller positions in rad."""
        gain, offset, _ = self._arrays
        return gain * self._vector('q_msg', q_msg) + offset

    def positions_to_message(self, q: npt.ArrayLike) -> FloatArray:
        """Map controller positions in rad back to wire positions (inverse map)."""
        gain, offset, _ = self._arrays
        return (self._vector('q', q) - offset) / gain

    def velocities_to_controller(self, qd_msg: npt.ArrayLike) -> FloatArray:
        """Map wire velocities (controller order) to controller velocities in rad/s."""
        gain, _, _ = self._arrays
        return gain * self._vector('qd_msg', qd_msg)

    def efforts_to_controller(self, effort_msg: npt.ArrayLike) -> FloatArray:
        """Map wire efforts (controller order) to joint torques in N m."""
        _, _, gain = self._arrays
        return self._vector('effort_msg', effort_msg) / gain

    def efforts_to_message(self, tau: npt.ArrayLike) -> FloatArray:
        """Map controller joint torques in N m to wire efforts."""
        _, _, gain = self._arrays
        return gain * self._vector('tau', tau)

    def _vector(self, label: str, values: npt.ArrayLike) -> FloatArray:
        arr = np.asarray(values, dtype=np.float64)
        if arr.shape != (self.n,):
            raise ConversionError(
                f'{label}: expected shape ({self.n},) for joints {list(self.names)}, '
                f'got {arr.shape}')
        return arr

    def index_in(self, msg_names: Sequence[str]) -> npt.NDArray[np.intp]:
        """
        Return the message index of each controlled joint, in controller order.

        The result for the last distinct name list is cached, so a stream of
        messages with the same names costs one tuple comparison each.

        Raises
        ------
        ConversionError
            If a controlled joint is missing or appears more than once.

        """
        key = tuple(msg_names)
        cached = self._index_cache
        if cached is not None and cached[0] == key:
            return cached[1]
        first = {}
        repeated = set()
        for i, name in enumerate(key):
            if name in first:
                repeated.add(name)
            else:
                first[name] = i
        missing = [name for name in self.names if name not in first]
        if missing:
            raise ConversionError(
                f'JointState: configured joint(s) {missing} missing from the message; '
                f'the message has names {list(key)}')
        ambiguous = [name for name in self.names if name in repeated]
        if ambiguous:
            raise ConversionError(
                f'JointState: configured joint(s) {ambiguous} appear more than once in '
                f'the message names {list(key)}')
        index = np.array([first[name] for name in self.names], dtype=np.intp)
        index.setflags(write=False)
        # One tuple assignment: a concurrent reader sees the old or the new entry.
        object.__setattr__(self, '_index_cache', (key, index))
        return index


@dataclass(frozen=True, eq=False)
class JointSample:
    """
    One joint measurement in controller order and units.

    Attributes
    ----------
    q : numpy.ndarray, shape (n,)
        Positions in rad.
    qd : numpy.ndarray, shape (n,), or None
        Velocities in rad/s; None when the message has none or any selected
        entry is not finite (estimate it instead).
    effort : numpy.ndarray, shape (n,), or None
        Measured or echoed torques in N m; None like ``qd``.

    """

    q: FloatArray
    qd: Optional[FloatArray]
    effort: Optional[FloatArray]


def _optional_field(label: str, values: Sequence[float], m: int,
                    index: npt.NDArray[np.intp]) -> Optional[FloatArray]:
    """Select ``values[index]``; None if empty or any selected value is not finite."""
    length = len(values)
    if length == 0:
        return None
    if length != m:
        raise ConversionError(
            f'JointState.{label}: expected 0 or {m} values (one per name), got {length}')
    selected = np.asarray(values, dtype=np.float64)[index]
    if not np.all(np.isfinite(selected)):
        return None
    return selected


def joint_state_to_arrays(msg_names: Sequence[str], positions: Sequence[float],
                          velocities: Sequence[float], efforts: Sequence[float],
                          jmap: JointMap) -> JointSample:
    """
    Select and convert the controlled joints of a JointState's fields.

    Parameters
    ----------
    msg_names, positions, velocities, efforts : sequence
        The ``name``, ``position``, ``velocity`` and ``effort`` fields of a
        ``sensor_msgs/JointState`` (lists or ``array.array``). Joints not in
        ``jmap`` are ignored.
    jmap : JointMap
        The controlled joints and their unit conversion.

    Returns
    -------
    JointSample
        ``q``, ``qd`` and ``effort`` in controller order and units.

    Raises
    ------
    ConversionError
        If a configured joint is missing (or repeated), ``position`` does not
        have one value per name, ``velocity`` or ``effort`` has neither 0 nor
        one value per name, or a selected position is not finite.

    """
    m = len(msg_names)
    if len(positions) != m:
        raise ConversionError(
            f'JointState.position: expected {m} values (one per name), got {len(positions)}')
    index = jmap.index_in(msg_names)
    q_msg = np.asarray(positions, dtype=np.float64)[index]
    finite = np.isfinite(q_msg)
    if not np.all(finite):
        bad = {jmap.names[i]: float(q_msg[i]) for i in np.flatnonzero(~finite)}
        raise ConversionError(f'JointState.position: non-finite value for joint(s) {bad}')
    pos_gain, offset, eff_gain = jmap._arrays
    qd_msg = _optional_field('velocity', velocities, m, index)
    effort_msg = _optional_field('effort', efforts, m, index)
    return JointSample(
        q=pos_gain * q_msg + offset,
        qd=None if qd_msg is None else pos_gain * qd_msg,
        effort=None if effort_msg is None else effort_msg / eff_gain,
    )


def from_joint_state_msg(msg: Any, jmap: JointMap) -> JointSample:
    """Convert a ``sensor_msgs.msg.JointState`` with :func:`joint_state_to_arrays`."""
    return joint_state_to_arrays(msg.name, msg.position, msg.velocity, msg.effort, jmap)
