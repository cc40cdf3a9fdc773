"""
Phantom Omni (Geomagic Touch) base arm: joint conventions, kinematics, force mapping, dynamics.

Numpy only, no ROS.  Everything takes one configuration ``(3,)`` or a batch
``(..., 3)``.

Joint-angle conventions
-----------------------
Two sets of angles appear, both in rad:

* raw angles ``theta`` = OpenHaptics ``HD_CURRENT_JOINT_ANGLES`` (base,
  thigh, shin): ``theta1`` turns the arm about the vertical axis,
  ``theta2`` is the upper-arm angle above the horizontal, ``theta3`` the
  lower-arm angle from the downward vertical (an *absolute* angle: the Omni
  drives its lower arm through a parallel linkage).
* controller angles ``q = (waist, shoulder, elbow)`` = what the omni_common
  driver family publishes on ``/phantom/joint_states``.  In
  ``bharatm11/Geomagic_Touch_ROS_Drivers`` file ``omni_common/src/omni_state.cpp``
  (lines 297-299) the callback stores ``thetas = [0, raw0, raw1, raw2 - raw1, ...]``
  and lines 182-187 publish ``waist = -thetas[1]``, ``shoulder = thetas[2]``,
  ``elbow = thetas[3]``.  Hence::

      waist = -theta1,   shoulder = theta2,   elbow = theta3 - theta2
      theta = T q,       T = [[-1, 0, 0], [0, 1, 0], [0, 1, 1]]

  The elbow is relative: ``elbow = 0`` puts the lower arm at a right angle
  to the upper arm (the ``elbow`` joint of that repository's
  ``omni_description/urdf/omni.urdf`` has a -1.5 rad built-in rotation).
  The same URDF gives the joint ranges used as the default workspace:
  waist ``[-0.98, 0.98]``, shoulder ``[0, 1.75]``, elbow ``[-0.81, 1.25]``.

By the principle of virtual work (``tau_q . dq = tau_raw . dtheta`` with
``dtheta = T dq``) joint torques map as ``tau_q = T^T tau_raw``, i.e.::

    tau_raw = T^-T tau_q = [-tau_waist, tau_shoulder - tau_elbow, tau_elbow]

Kinematics
----------
Base frame ("omni base frame"): the OpenHaptics device frame orientation
(x to the user's right, y up, z towards the user; OpenHaptics 3.4 reference
guide), origin at the intersection of the waist and shoulder axes.  With
link lengths ``l1 = l2 = 133.35 mm`` (the Omni's widely published base-arm
lengths; e.g. Jarillo-Silva, Dominguez-Ramirez, Parra-Vega and Ordaz-Oliver,
"PHANToM OMNI haptic device: kinematic and manipulability", CERMA 2009) the
gimbal centre is::

    r = l1 cos(theta2) + l2 sin(theta3)              (distance from the waist axis)
    p = ( r sin(waist),  l1 sin(theta2) - l2 cos(theta3),  r cos(waist) )

the same structure as the PHANToM Premium kinematics of Cavusoglu, Feygin
and Tendick (Presence 11(6), 2002).  The sign of the waist term follows the
omni_common URDF (waist about the vertical axis, counter-clockwise seen
from above is positive) together with the driver's frame swap (see
:data:`OMNI_COMMON_AXES`); **check it on hardware** (docs/omni.md).  The
Jacobian ``J = dp/dq`` is singular where ``r = 0`` (gimbal on the waist
axis) or ``cos(elbow) = 0`` (arm stretched or folded).

Dynamics
--------
:class:`PhantomOmni` uses the closed-form base-arm model of Cavusoglu,
Feygin and Tendick, "A critical study of the mechanical and electrical
properties of the PHANToM haptic interface and improvements for
high-performance control", Presence 11(6):555-568, 2002 (raw angles)::

    M11 = a0 + a2 cos(2 th2) + a3 cos(2 th3) + b cos(th2) sin(th3),  M12 = M13 = 0
    M22 = m22,   M33 = m33,   M23 = -(b / 2) sin(th2 - th3)
    G   = (0,  k2 cos(th2),  k3 sin(th3))

with the lumped coefficients computed from their link masses, inertias and
lengths in :class:`CavusogluParams`.  Their identification is of the
PHANToM Premium 1.5; no identified inertial set of the Omni was available
to this package, so the default set ``omni_scaled`` is an explicit stand-in:
Cavusoglu's values with the Omni's link lengths (all lengths scaled by
133.35 / 215), link inertias scaled by the square of that ratio and masses
kept (see :func:`omni_scaled_params`).  The controller is model-free: this
model serves the simulation and the Lemma 1 check, and the number to trust
on hardware is the one measured there.  ``C`` is built from the
Christoffel symbols of ``M`` (so ``M_dot - 2 C`` is skew-symmetric by
construction).  Friction is the core's ``c sin(q)`` / ``c sin(qd)`` / none.

Restricting to the paper's two controlled joints (waist and elbow, shoulder
locked at a fixed angle) takes the rows and columns of the active joints
of ``M``, ``C`` and ``G`` evaluated with the locked joint at its angle and
zero velocity.
"""

from dataclasses import dataclass, field
from typing import Any, cast, Dict, Mapping, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .errors import ConfigError, ShapeError
from .model import RobotModel
from .modes import Friction, parse_mode

__all__ = [
    'LINK_LENGTH', 'BASE_JOINTS', 'JOINT_RANGE', 'OMNI_COMMON_AXES', 'T_RAW', 'CavusogluParams',
    'PREMIUM_15_PARAMS', 'omni_scaled_params', 'PARAMETER_SETS', 'ForceResult', 'PhantomOmni',
    'raw_to_joint_angles', 'joint_to_raw_angles', 'raw_torque_from_joint_torque',
    'joint_torque_from_raw_torque', 'forward_kinematics', 'jacobian',
    'joint_torque_from_force', 'force_from_joint_torque', 'omni_model_from_config',
    'OMNI_PARAM_DEFAULTS', 'base_joint_index',
]

#: Base-arm link lengths of the Omni, m (133.35 mm each, widely published).
LINK_LENGTH = 0.13335

#: Names of the actuated base joints in the omni_common driver family.
BASE_JOINTS = ('waist', 'shoulder', 'elbow')

#: Joint ranges, rad, from omni_common ``omni_description/urdf/omni.urdf``.
JOINT_RANGE = {'waist': (-0.98, 0.98), 'shoulder': (0.0, 1.75), 'elbow': (-0.81, 1.25)}

#: Raw OpenHaptics angles from controller angles: ``theta = T_RAW @ q``.
T_RAW = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 1.0]])

#: Signed permutation from the omni base frame (OpenHaptics device axes) to the
#: ROS frame of the omni_common driver family: ``F_driver = A @ F_base``.
#: ``omni_state.cpp`` publishes position ``(x, -z, y)`` of the device frame
#: (line 241) and sends ``HD_CURRENT_FORCE = (Fx, Fz, -Fy)`` of the ROS force
#: (lines 276-278), the inverse of the same map.
OMNI_COMMON_AXES = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def _as3(name: str, value: Any) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise ShapeError(f'{name}: expected shape (3,) or (..., 3), got {arr.shape}')
    return arr


def raw_to_joint_angles(theta: Any) -> np.ndarray:
    """Return omni_common ``(waist, shoulder, elbow)`` from raw OpenHaptics angles, rad."""
    th = _as3('theta', theta)
    return np.stack([-th[..., 0], th[..., 1], th[..., 2] - th[..., 1]], -1)


def joint_to_raw_angles(q: Any) -> np.ndarray:
    """Return raw OpenHaptics angles from omni_common ``(waist, shoulder, elbow)``, rad."""
    q = _as3('q', q)
    return np.stack([-q[..., 0], q[..., 1], q[..., 1] + q[..., 2]], -1)


def raw_torque_from_joint_torque(tau: Any) -> np.ndarray:
    """
    Return the raw joint torque ``[-tau_w, tau_s - tau_e, tau_e]`` for ``HD_CURRENT_JOINT_TORQUE``.

    Same unit as ``tau`` (multiply N m by 1000 for OpenHaptics' mN m).
    """
    t = _as3('tau', tau)
    return np.stack([-t[..., 0], t[..., 1] - t[..., 2], t[..., 2]], -1)


def joint_torque_from_raw_torque(tau_raw: Any) -> np.ndarray:
    """Return controller-joint torques ``T^T tau_raw`` from raw joint torques."""
    t = _as3('tau_raw', tau_raw)
    return np.stack([-t[..., 0], t[..., 1] + t[..., 2], t[..., 2]], -1)


def forward_kinematics(q: Any, l1: float = LINK_LENGTH, l2: float = LINK_LENGTH) -> np.ndarray:
    """Return the gimbal centre ``p(q)`` in the omni base frame, m (module docstring)."""
    q = _as3('q', q)
    w, s, e = q[..., 0], q[..., 1], q[..., 2]
    r = l1 * np.cos(s) + l2 * np.sin(s + e)
    return np.stack([r * np.sin(w), l1 * np.sin(s) - l2 * np.cos(s + e), r * np.cos(w)], -1)


def jacobian(q: Any, l1: float = LINK_LENGTH, l2: float = LINK_LENGTH) -> np.ndarray:
    """Return ``J(q) = dp/dq``, m/rad, shape ``(..., 3, 3)`` (columns: waist, shoulder, elbow)."""
    q = _as3('q', q)
    w, s, e = q[..., 0], q[..., 1], q[..., 2]
    c23 = np.cos(s + e)
    s23 = np.sin(s + e)
    r = l1 * np.cos(s) + l2 * s23
    dr_ds = -l1 * np.sin(s) + l2 * c23
    dr_de = l2 * c23
    sw, cw = np.sin(w), np.cos(w)
    zero = 0.0 * w
    col_w = np.stack([r * cw, zero, -r * sw], -1)
    col_s = np.stack([dr_ds * sw, l1 * np.cos(s) + l2 * s23, dr_ds * cw], -1)
    col_e = np.stack([dr_de * sw, l2 * s23, dr_de * cw], -1)
    return np.stack([col_w, col_s, col_e], -1)


def joint_torque_from_force(q: Any, force: Any, l1: float = LINK_LENGTH,
                            l2: float = LINK_LENGTH) -> np.ndarray:
    """Return ``tau = J(q)^T F``, N m, for a force ``F`` (N) at the gimbal centre."""
    f = _as3('force', force)
    return cast(np.ndarray, np.einsum('...ji,...j->...i', jacobian(q, l1, l2), f))


class ForceResult(NamedTuple):
    """
    A Cartesian force for a joint torque, with what was done near singularities.

    Attributes
    ----------
    force : numpy.ndarray, (..., 3)
        Force at the gimbal centre in the omni base frame, N.
    tau_applied : numpy.ndarray, (..., 3)
        Joint torque that ``force`` produces, ``J^T force``, N m (differs from
        the request where ``limited``).
    limited : numpy.ndarray of bool, (...)
        True where the inverse was damped or the magnitude clipped.
    sigma_min : numpy.ndarray, (...)
        Smallest singular value of ``J``, m/rad (distance to a singularity).

    """

    force: np.ndarray
    tau_applied: np.ndarray
    limited: np.ndarray
    sigma_min: np.ndarray


def force_from_joint_torque(q: Any, tau: Any, *, max_force: float = 3.3,
                            sigma_threshold: float = 0.02, damping: float = 0.02,
                            l1: float = LINK_LENGTH, l2: float = LINK_LENGTH) -> ForceResult:
    """
    Map a joint torque to the Cartesian force ``F = J(q)^-T tau``, bounded near singularities.

    The force solves the damped least-squares problem
    ``min |J^T F - tau|^2 + lambda^2 |F|^2``, i.e. ``F = (J J^T + lambda^2 I)^-1 J tau``,
    with ``lambda = 0`` (the exact inverse) while the smallest singular value
    of ``J`` is at least ``sigma_threshold`` and
    ``lambda^2 = (1 - (sigma_min / sigma_threshold)^2) damping^2`` below it
    (the variable damping of Nakamura and Hanafusa, J. Dyn. Sys. Meas. Control
    108(3), 1986).  The result is then scaled down, direction kept, to at most
    ``max_force`` N (default 3.3 N: the Omni's specified maximum exertable
    force).

    Parameters
    ----------
    q : array_like, (..., 3)
        Controller angles ``(waist, shoulder, elbow)``, rad.
    tau : array_like, (..., 3)
        Joint torques, N m (zero for joints the controller does not drive).
    max_force : float
        Bound on ``|F|``, N, > 0.
    sigma_threshold : float
        Singular value of ``J`` (m/rad) below which damping starts.
    damping : float
        Largest damping ``lambda`` (m/rad), reached at the singularity.
    l1, l2 : float
        Link lengths, m.

    Returns
    -------
    ForceResult
        The force, the joint torque it produces, the ``limited`` flag and
        ``sigma_min``.

    """
    if not (np.isfinite(max_force) and max_force > 0.0):
        raise ConfigError(f'max_force: expected a finite value > 0 N, got {max_force!r}')
    if not (sigma_threshold > 0.0 and damping >= 0.0):
        raise ConfigError('sigma_threshold: expected > 0 and damping >= 0, got '
                          f'{sigma_threshold!r}, {damping!r}')
    jac = jacobian(q, l1, l2)
    t = _as3('tau', tau)
    jac, t = np.broadcast_arrays(jac, t[..., None, :])
    t = t[..., 0, :]
    sig = np.linalg.svd(jac, compute_uv=False)
    smin = sig[..., -1]
    ratio = np.clip(smin / sigma_threshold, 0.0, 1.0)
    lam2 = (1.0 - ratio * ratio) * damping * damping
    damped = lam2 > 0.0
    jjt = np.einsum('...ik,...jk->...ij', jac, jac) + lam2[..., None, None] * np.eye(3)
    jt = np.einsum('...ij,...j->...i', jac, t)
    force = np.linalg.solve(jjt, jt[..., None])[..., 0]
    norm = np.linalg.norm(force, axis=-1)
    clipped = norm > max_force
    scale = np.where(clipped, max_force / np.where(norm > 0.0, norm, 1.0), 1.0)
    force = force * scale[..., None]
    tau_applied = np.einsum('...ji,...j->...i', jac, force)
    return ForceResult(force, tau_applied, np.asarray(damped | clipped), smin)


@dataclass(frozen=True)
class CavusogluParams:
    """
    Link parameters of the closed-form PHANToM base-arm model (Cavusoglu et al. 2002).

    Masses in kg, inertias in kg m^2 (about each link's own axes, as in their
    Table), lengths in m.  Links: ``a`` lower arm, ``c`` drive link of the
    lower arm, ``be`` upper arm with its drive, ``df`` lower-arm drive with
    counterweight, ``base`` the turret.
    """

    ma: float
    iaxx: float
    iayy: float
    iazz: float
    mc: float
    icxx: float
    icyy: float
    iczz: float
    mbe: float
    ibexx: float
    ibeyy: float
    ibezz: float
    mdf: float
    idfxx: float
    idfyy: float
    idfzz: float
    ibaseyy: float
    l1: float
    l2: float
    l3: float
    l5: float
    l6: float

    def lumped(self, g: float) -> Tuple[float, ...]:
        """Return ``(a0, a2, a3, b, m22, m33, k2, k3)`` of the module docstring."""
        p = self
        a0 = 0.125 * (4 * p.iayy + 4 * p.iazz + 8 * p.ibaseyy + 4 * p.ibeyy + 4 * p.ibezz
                      + 4 * p.icyy + 4 * p.iczz + 4 * p.idfyy + 4 * p.idfzz
                      + 4 * p.l1 ** 2 * p.ma + p.l2 ** 2 * p.ma + p.l1 ** 2 * p.mc
                      + 4 * p.l3 ** 2 * p.mc)
        a2 = 0.125 * (4 * p.ibeyy - 4 * p.ibezz + 4 * p.icyy - 4 * p.iczz
                      + p.l1 ** 2 * (4 * p.ma + p.mc))
        a3 = 0.125 * (4 * p.iayy - 4 * p.iazz + 4 * p.idfyy - 4 * p.idfzz
                      - p.l2 ** 2 * p.ma - 4 * p.l3 ** 2 * p.mc)
        b = p.l1 * (p.l2 * p.ma + p.l3 * p.mc)
        m22 = p.ibexx + p.icxx + p.l1 ** 2 * p.ma + 0.25 * p.l1 ** 2 * p.mc
        m33 = p.iaxx + p.idfxx + 0.25 * p.l2 ** 2 * p.ma + p.l3 ** 2 * p.mc
        k2 = 0.5 * g * (2 * p.l1 * p.ma + 2 * p.l5 * p.mbe + p.l1 * p.mc)
        k3 = 0.5 * g * (p.l2 * p.ma + 2 * p.l3 * p.mc - 2 * p.l6 * p.mdf)
        return a0, a2, a3, b, m22, m33, k2, k3


#: Identified PHANToM Premium 1.5 parameters, Cavusoglu, Feygin and Tendick
#: (Presence 11(6), 2002), SI units.
PREMIUM_15_PARAMS = CavusogluParams(
    ma=0.0202, iaxx=0.4864e-4, iayy=0.001843e-4, iazz=0.4864e-4,
    mc=0.0249, icxx=0.959e-4, icyy=0.959e-4, iczz=0.0051e-4,
    mbe=0.2359, ibexx=11.09e-4, ibeyy=10.06e-4, ibezz=0.591e-4,
    mdf=0.1906, idfxx=7.11e-4, idfyy=0.629e-4, idfzz=6.246e-4,
    ibaseyy=11.87e-4, l1=0.215, l2=0.170, l3=0.0325, l5=-0.0368, l6=0.0527)


def omni_scaled_params(base: CavusogluParams = PREMIUM_15_PARAMS) -> CavusogluParams:
    """
    Return the stand-in Omni set: ``base`` geometrically scaled to 133.35 mm links.

    ``l1 = l2 = 133.35 mm``; the other lengths scale with ``s = 133.35 / 215``;
    inertias scale with ``s^2`` (same mass, same shape); masses are kept.
    This is an assumption, not an identification (module docstring).
    """
    s = LINK_LENGTH / base.l1
    inertia = {k: getattr(base, k) * s * s for k in (
        'iaxx', 'iayy', 'iazz', 'icxx', 'icyy', 'iczz', 'ibexx', 'ibeyy', 'ibezz',
        'idfxx', 'idfyy', 'idfzz', 'ibaseyy')}
    masses = {k: getattr(base, k) for k in ('ma', 'mc', 'mbe', 'mdf')}
    return CavusogluParams(**inertia, **masses, l1=LINK_LENGTH, l2=LINK_LENGTH,
                           l3=base.l3 * s, l5=base.l5 * s, l6=base.l6 * s)


PARAMETER_SETS = {'omni_scaled': omni_scaled_params(), 'premium_1_5': PREMIUM_15_PARAMS}


def _theta(q3: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Return raw ``theta2`` and ``theta3`` from controller angles."""
    return q3[..., 1], q3[..., 1] + q3[..., 2]


def _sym3(m11: np.ndarray, m22: np.ndarray, m33: np.ndarray, m23: np.ndarray) -> np.ndarray:
    zero = 0.0 * m11
    return np.stack([np.stack([m11, zero, zero], -1),
                     np.stack([zero, m22, m23], -1),
                     np.stack([zero, m23, m33], -1)], -2)


@dataclass(frozen=True)
class PhantomOmni(RobotModel):
    """
    Phantom Omni base-arm dynamics in the controller's (omni_common) joint angles.

    ``M(q) qdd + C(q, qd) qd + G(q) + F = u + d`` for the ``active`` base
    joints (indices into ``(waist, shoulder, elbow)``); inactive joints are
    held at ``locked`` (rad, controller angles, one value per base joint;
    only the inactive entries matter).  Torques in N m.  See the module
    docstring for the equations, conventions and parameter sources.
    """

    params: CavusogluParams = field(default_factory=omni_scaled_params)
    active: Tuple[int, ...] = (0, 1, 2)
    locked: Tuple[float, ...] = (0.0, 0.5, 0.0)
    g: float = 9.81
    inertia_scale: float = 1.0
    friction_mode: Friction = Friction.VELOCITY
    friction_coeff: float = 0.0
    joint_names: Tuple[str, ...] = BASE_JOINTS
    # Lumped coefficients (a0, a2, a3, b, m22, m33, k2, k3), derived in __post_init__.
    _c: Tuple[float, ...] = field(init=False, repr=False, compare=False, default=())

    def __post_init__(self) -> None:
        act = tuple(int(i) for i in self.active)
        if not act or len(set(act)) != len(act) or any(i not in (0, 1, 2) for i in act):
            raise ConfigError(f'omni: active joints must be distinct indices of '
                              f'{BASE_JOINTS}, got {self.active!r}')
        if len(self.joint_names) != len(act):
            raise ConfigError(f'joints: expected {len(act)} names for the active Omni joints, '
                              f'got {list(self.joint_names)}')
        if len(self.locked) != 3 or not all(np.isfinite(self.locked)):
            raise ConfigError(f'omni.locked: expected 3 finite angles (rad), got {self.locked!r}')
        object.__setattr__(self, 'friction_mode',
                           parse_mode(Friction, self.friction_mode, 'plant.friction'))
        if not (np.isfinite(self.inertia_scale) and self.inertia_scale > 0.0):
            raise ConfigError(f'omni.inertia_scale: expected a finite value > 0, '
                              f'got {self.inertia_scale!r}')
        object.__setattr__(self, 'active', act)
        object.__setattr__(self, 'locked', tuple(float(v) for v in self.locked))
        object.__setattr__(self, 'n_joints', len(act))
        c = np.array(self.params.lumped(self.g)) * self.inertia_scale
        object.__setattr__(self, '_c', tuple(float(v) for v in c))

    # -- full 3-joint quantities in controller angles -------------------------------
    def kernel_vector(self, batch: Optional[int] = None) -> Optional[np.ndarray]:
        """Return the Omni as a kernel vector (``MODEL_OMNI``; see ``RobotModel``)."""
        from . import kernels as K
        out = np.zeros((() if batch is None else (batch,)) + (K.MODEL_LEN,))
        out[..., 0] = K.MODEL_OMNI
        out[..., K.OM_FRIC] = K.friction_code(self.friction_mode)
        out[..., K.OM_C] = self.friction_coeff
        out[..., K.OM_A0:K.OM_A0 + 8] = self._c
        out[..., K.OM_NACT] = len(self.active)
        out[..., K.OM_ACT:K.OM_ACT + len(self.active)] = self.active
        out[..., K.OM_LOCK:K.OM_LOCK + 3] = self.locked
        return out

    def full_q(self, q: Any) -> np.ndarray:
        """Return the 3 base-joint angles with the locked joints filled in, ``(..., 3)``."""
        q = np.asarray(q, dtype=float)
        if q.ndim == 0 or q.shape[-1] != self.n_joints:
            raise ShapeError(f'q: expected shape (..., {self.n_joints}) for joints '
                             f'{list(self.joint_names)}, got {q.shape}')
        out: np.ndarray = np.broadcast_to(np.asarray(self.locked), q.shape[:-1] + (3,)).copy()
        out[..., list(self.active)] = q
        return out

    def full_qd(self, qd: Any) -> np.ndarray:
        """Return the 3 base-joint velocities, zero for the locked joints."""
        qd = np.asarray(qd, dtype=float)
        out = np.zeros(qd.shape[:-1] + (3,))
        out[..., list(self.active)] = qd
        return out

    def raw_mass_matrix(self, q3: np.ndarray) -> np.ndarray:
        """Return ``M_theta`` in raw angles (Cavusoglu's form), kg m^2, ``(..., 3, 3)``."""
        a0, a2, a3, b, m22, m33, _, _ = self._c
        th2, th3 = _theta(q3)
        m11 = a0 + a2 * np.cos(2 * th2) + a3 * np.cos(2 * th3) + b * np.cos(th2) * np.sin(th3)
        m23 = -0.5 * b * np.sin(th2 - th3)
        return _sym3(m11, m22 + 0.0 * m11, m33 + 0.0 * m11, m23)

    def _raw_mass_derivative(self, q3: np.ndarray) -> np.ndarray:
        """Return ``dM_theta / dtheta_l`` stacked on a last axis, ``(..., 3, 3, 3)``."""
        _, a2, a3, b, _, _, _, _ = self._c
        th2, th3 = _theta(q3)
        zero = 0.0 * th2
        d2 = _sym3(-2 * a2 * np.sin(2 * th2) - b * np.sin(th2) * np.sin(th3), zero, zero,
                   -0.5 * b * np.cos(th2 - th3))
        d3 = _sym3(-2 * a3 * np.sin(2 * th3) + b * np.cos(th2) * np.cos(th3), zero, zero,
                   0.5 * b * np.cos(th2 - th3))
        return np.stack([0.0 * d2, d2, d3], -1)

    def mass_matrix_full(self, q3: Any) -> np.ndarray:
        """Return ``M_q = T^T M_theta T`` for all 3 base joints, kg m^2."""
        q3 = _as3('q', q3)
        return cast(np.ndarray, T_RAW.T @ self.raw_mass_matrix(q3) @ T_RAW)

    def mass_derivative_full(self, q3: Any) -> np.ndarray:
        """Return ``dM_q / dq_k`` on a last axis ``k``, ``(..., 3, 3, 3)``."""
        q3 = _as3('q', q3)
        d_raw = self._raw_mass_derivative(q3)            # (..., i, j, l) wrt theta_l
        d_q = np.einsum('...ijl,lk->...ijk', d_raw, T_RAW)  # chain rule: dtheta_l/dq_k
        return cast(np.ndarray, np.einsum('ai,...abk,bj->...ijk', T_RAW, d_q, T_RAW))

    def gravity_full(self, q3: Any) -> np.ndarray:
        """Return ``G_q = T^T G_theta`` for all 3 base joints, N m."""
        q3 = _as3('q', q3)
        k2, k3 = self._c[6], self._c[7]
        th2, th3 = _theta(q3)
        g_raw = np.stack([0.0 * th2, k2 * np.cos(th2), k3 * np.sin(th3)], -1)
        return cast(np.ndarray, np.einsum('ji,...j->...i', T_RAW, g_raw))

    # -- RobotModel interface (active joints) ---------------------------------------
    def _restrict(self, a: np.ndarray, axes: int) -> np.ndarray:
        idx = list(self.active)
        if axes == 1:
            return a[..., idx]
        return a[..., idx, :][..., :, idx]

    def mass_matrix(self, q: Any) -> np.ndarray:
        """Inertia matrix of the active joints, kg m^2, ``(..., n, n)``."""
        return self._restrict(self.mass_matrix_full(self.full_q(q)), 2)

    def coriolis(self, q: Any, qd: Any) -> np.ndarray:
        """
        Coriolis matrix from the Christoffel symbols of ``M``; ``C qd`` in N m.

        ``C_ij = sum_k 0.5 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) qd_k`` over
        the active joints (the locked joints have zero velocity).
        """
        idx = list(self.active)
        dm = self.mass_derivative_full(self.full_q(q))[..., idx, :, :][..., :, idx, :][..., idx]
        gamma = 0.5 * (dm + np.swapaxes(dm, -1, -2) - np.moveaxis(dm, -1, -3))
        return cast(np.ndarray,
                    np.einsum('...ijk,...k->...ij', gamma, np.asarray(qd, dtype=float)))

    def gravity(self, q: Any) -> np.ndarray:
        """Gravity torque of the active joints, N m."""
        return self._restrict(self.gravity_full(self.full_q(q)), 1)

    def friction(self, q: Any, qd: Any) -> np.ndarray:
        """Friction torque, N m: ``c sin(q)``, ``c sin(qd)`` or zero (core semantics)."""
        q = np.asarray(q, dtype=float)
        if self.friction_mode is Friction.POSITION:
            return cast(np.ndarray, self.friction_coeff * np.sin(q))
        if self.friction_mode is Friction.VELOCITY:
            return cast(np.ndarray, self.friction_coeff * np.sin(np.asarray(qd, dtype=float)))
        return cast(np.ndarray, np.zeros_like(q))

    def potential_energy(self, q: Any) -> np.ndarray:
        """Gravitational potential ``k2 sin(th2) - k3 cos(th3)``, J (``G = dV/dq``)."""
        k2, k3 = self._c[6], self._c[7]
        th2, th3 = _theta(self.full_q(q))
        return cast(np.ndarray, k2 * np.sin(th2) - k3 * np.cos(th3))

    def forward_kinematics(self, q: Any) -> np.ndarray:
        """Return the gimbal centre of the active-joint configuration ``q``, m."""
        p = self.params
        return forward_kinematics(self.full_q(q), p.l1, p.l2)


#: Defaults of the ``omni.*`` parameters :func:`omni_model_from_config` reads.
OMNI_PARAM_DEFAULTS = {
    'omni.parameter_set': 'omni_scaled',
    'omni.inertia_scale': 1.0,
    'omni.locked_angles': [0.0, 0.5, 0.0],
}


def base_joint_index(name: str) -> int:
    """Return 0, 1, 2 for a joint named (optionally prefixed) waist, shoulder, elbow."""
    for i, base in enumerate(BASE_JOINTS):
        if name == base or name.endswith('_' + base) or name.endswith('/' + base):
            return i
    raise ConfigError(f'joints: {name!r} is not an Omni base joint; expected one of '
                      f'{list(BASE_JOINTS)} (optionally with a prefix such as phantom_)')


def omni_model_from_config(cfg: Any, omni_params: Optional[Mapping[str, Any]] = None
                           ) -> PhantomOmni:
    """
    Build the :class:`PhantomOmni` of a core ``Config`` with ``plant.model: omni``.

    The active joints are the configured ``joints``, each named after its
    base joint (``waist``, ``shoulder``, ``elbow``, optionally prefixed as
    ``phantom_waist``); their order is the controller's.  Gravity and
    friction come from ``plant.g``, ``plant.friction``, ``plant.friction_coeff``.

    ``omni_params`` holds the node-level ``omni.*`` parameters (the flat
    mapping of :func:`tdectl_ros.core.load_params_file`; the core ``Config``
    does not keep them), with the defaults of :data:`OMNI_PARAM_DEFAULTS`:

    * ``omni.parameter_set``: ``omni_scaled`` or ``premium_1_5``;
    * ``omni.inertia_scale``: multiplies every inertial parameter (> 0);
    * ``omni.locked_angles``: ``[waist, shoulder, elbow]`` in rad, the angle
      at which each joint not in ``joints`` is held (default shoulder 0.5 rad;
      the paper does not give its locked angle).
    """
    extra: Dict[str, Any] = dict(OMNI_PARAM_DEFAULTS)
    if omni_params:
        extra.update({k: v for k, v in omni_params.items() if k in OMNI_PARAM_DEFAULTS})
    set_name = extra['omni.parameter_set']
    if set_name not in PARAMETER_SETS:
        raise ConfigError(f'omni.parameter_set: expected one of {list(PARAMETER_SETS)}, '
                          f'got {set_name!r}')
    names: Sequence[str] = tuple(cfg.joints)
    roles = tuple(base_joint_index(n) for n in names)
    if len(set(roles)) != len(roles):
        raise ConfigError(f'joints: each Omni base joint may appear once, got {list(names)}')
    try:
        locked = tuple(float(v) for v in extra['omni.locked_angles'])
        scale = float(extra['omni.inertia_scale'])
    except (TypeError, ValueError) as err:
        raise ConfigError('omni.locked_angles / omni.inertia_scale: expected numbers') from err
    p = cfg.plant
    return PhantomOmni(params=PARAMETER_SETS[set_name], active=roles, locked=locked,
                       g=float(p.g), inertia_scale=scale, friction_mode=p.friction,
                       friction_coeff=float(p.friction_coeff), joint_names=tuple(names))
