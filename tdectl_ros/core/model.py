"""
Rigid-body robot models in joint space.

All functions follow the notation of the paper's Eq. (1):

    M(q) qdd + C(q, qd) qd + G(q) + F(q, qd) = u + d

with ``q`` in rad, ``qd`` in rad/s, torques in N m.  Every method accepts a
single configuration of shape ``(n,)`` or a batch of shape ``(N, n)`` and
returns arrays with the same leading shape (``(..., n)`` for vectors,
``(..., n, n)`` for matrices).  Model parameters may themselves be arrays of
shape ``(N,)`` so that a batch of perturbed plants is evaluated at once.
"""

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, cast, Optional, Tuple

import numpy as np
from numpy.typing import ArrayLike

from .errors import ConfigError
from .modes import Friction, Gravity, parse_mode

__all__ = ['RobotModel', 'TwoLinkArm', 'two_link_acceleration']


class RobotModel(ABC):
    """
    Joint-space dynamics of an ``n``-joint robot.

    Subclasses implement :meth:`mass_matrix`, :meth:`coriolis`,
    :meth:`gravity` and :meth:`friction`; forward and inverse dynamics are
    derived from them.
    """

    n_joints: int = 0
    joint_names: Tuple[str, ...] = ()

    @abstractmethod
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Inertia matrix M(q), kg m^2, shape ``(..., n, n)``."""

    @abstractmethod
    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Coriolis/centrifugal matrix C(q, qd) (C qd in N m), ``(..., n, n)``."""

    @abstractmethod
    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torque G(q), N m, shape ``(..., n)``."""

    @abstractmethod
    def friction(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Friction torque F, N m, shape ``(..., n)``."""

    def bias(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Return C(q, qd) qd + G(q) + F(q, qd), N m."""
        cqd: np.ndarray = np.einsum('...ij,...j->...i', self.coriolis(q, qd), qd)
        return cast(np.ndarray, cqd + self.gravity(q) + self.friction(q, qd))

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray,
                         d: Optional[np.ndarray] = None) -> np.ndarray:
        """
        Joint acceleration qdd = M(q)^-1 (u + d - C qd - G - F), rad/s^2.

        Solved with a linear solve, never an explicit inverse.
        """
        rhs = u - self.bias(q, qd)
        if d is not None:
            rhs = rhs + d
        return cast(np.ndarray, np.linalg.solve(self.mass_matrix(q), rhs[..., None])[..., 0])

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                         d: Optional[np.ndarray] = None) -> np.ndarray:
        """Torque u = M qdd + C qd + G + F - d that produces ``qdd``, N m."""
        u: np.ndarray = np.einsum('...ij,...j->...i', self.mass_matrix(q), qdd) + self.bias(q, qd)
        if d is not None:
            u = u - d
        return u

    def potential_energy(self, q: np.ndarray) -> np.ndarray:
        """Gravitational potential energy V(q) with G = dV/dq, J (if defined)."""
        raise NotImplementedError(f'{type(self).__name__} defines no potential energy')

    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Kinetic energy 0.5 qd^T M(q) qd, J."""
        return cast(np.ndarray,
                    0.5 * np.einsum('...i,...ij,...j->...', qd, self.mass_matrix(q), qd))

    def kernel_vector(self, batch: Optional[int] = None) -> Optional[np.ndarray]:
        """
        Return the model as a kernel vector (:mod:`.kernels`, ``MODEL_*``), or ``None``.

        ``(MODEL_LEN,)``, or ``(batch, MODEL_LEN)`` for a batch (a model may then
        carry per-member parameters).  ``None``: this model has no scalar kernel
        (a law that needs the model then cannot run; the plant runs on numpy).
        """
        return None


def two_link_acceleration(xp: Any, params: Any, corrected: bool, q1: Any, q2: Any, v1: Any,
                          v2: Any, tau1: Any, tau2: Any) -> Tuple[Any, Any]:
    """
    Return the joint accelerations of the two-link arm (Eq. 45) by Cramer's rule.

    ``params`` is ``(m1, m2, r1, r2, g)``; ``corrected`` selects the corrected
    gravity (else as printed); ``tau1``, ``tau2`` are the torques net of
    friction and disturbance.  ``xp`` supplies ``sin`` and ``cos``: ``numpy``
    for :class:`TwoLinkArm`, ``casadi`` for the symbolic dynamics of
    ``tdectl bound``, so both evaluate the same expressions in the same order.
    """
    m1, m2, r1, r2, g = params
    s2, c2 = xp.sin(q2), xp.cos(q2)
    a = m2 * r2 * r2
    k = m2 * r1 * r2
    b = k * c2
    h = k * s2
    m11 = (m1 + m2) * r1 * r1 + a + 2.0 * b
    m12 = a + b
    g2 = m2 * r2 * g * xp.cos(q1 + q2)
    if corrected:
        g1 = (m1 + m2) * r1 * g * xp.cos(q1) + g2
    else:
        g1 = (m1 + m2) * r1 * r1 * g * c2 + g2
    f1 = tau1 + h * v2 * (2.0 * v1 + v2) - g1
    f2 = tau2 - h * v1 * v1 - g2
    det = m11 * a - m12 * m12
    return (a * f1 - m12 * f2) / det, (m11 * f2 - m12 * f1) / det


@dataclass(frozen=True)
class TwoLinkArm(RobotModel):
    """
    Planar two-link arm of the paper's simulation study (Eq. 45, Table I).

    Point masses ``m1``, ``m2`` (kg) at the ends of links of length ``r1``,
    ``r2`` (m), joints measured from the horizontal, gravity ``g`` (m/s^2)::

        M11 = (m1 + m2) r1^2 + m2 r2^2 + 2 m2 r1 r2 cos q2
        M12 = M21 = m2 r2^2 + m2 r1 r2 cos q2,      M22 = m2 r2^2
        C   = m2 r1 r2 sin q2 [[-qd2, -(qd1 + qd2)], [qd1, 0]]

    ``gravity='corrected'`` (default) is the gradient of the potential
    ``V = (m1 + m2) g r1 sin q1 + m2 g r2 sin(q1 + q2)``::

        G1 = (m1 + m2) r1 g cos q1 + m2 r2 g cos(q1 + q2),  G2 = m2 r2 g cos(q1 + q2)

    ``gravity='as_printed'`` keeps the paper's typo
    ``G1 = (m1 + m2) r1^2 g cos q2 + m2 r2 g cos(q1 + q2)``.
    Friction is ``c sin(q)`` as printed (``friction='position'``),
    ``c sin(qd)`` (``'velocity'``) or zero, with ``c = friction_coeff`` N m.
    The same arm is the textbook example of Spong, Hutchinson and
    Vidyasagar, *Robot Modeling and Control*, with point masses; M_dot - 2C
    is skew-symmetric.
    """

    m1: float = 2.0
    m2: float = 0.85
    r1: float = 0.38
    r2: float = 0.31
    g: float = 9.8
    gravity_mode: Gravity = Gravity.CORRECTED
    friction_mode: Friction = Friction.POSITION
    friction_coeff: float = 0.02
    joint_names: Tuple[str, ...] = ('joint1', 'joint2')

    n_joints = 2

    def kernel_vector(self, batch: Optional[int] = None) -> Optional[np.ndarray]:
        """Return the arm as a kernel vector (``MODEL_TWO_LINK``; see :class:`RobotModel`)."""
        from . import kernels as K
        pre = () if batch is None else (batch,)
        values = [np.asarray(getattr(self, f), dtype=float)
                  for f in ('m1', 'm2', 'r1', 'r2', 'g', 'friction_coeff')]
        if batch is None and any(v.ndim for v in values):
            return None
        out = np.zeros(pre + (K.MODEL_LEN,))
        out[..., 0] = K.MODEL_TWO_LINK
        out[..., K.TL_GRAV] = 0.0 if self.gravity_mode is Gravity.CORRECTED else 1.0
        out[..., K.TL_FRIC] = K.friction_code(self.friction_mode)
        for slot, v in zip((K.TL_M1, K.TL_M2, K.TL_R1, K.TL_R2, K.TL_G, K.TL_C), values):
            out[..., slot] = np.broadcast_to(v, pre)
        return out

    def __post_init__(self) -> None:
        object.__setattr__(self, 'gravity_mode',
                           parse_mode(Gravity, self.gravity_mode, 'plant.gravity'))
        object.__setattr__(self, 'friction_mode',
                           parse_mode(Friction, self.friction_mode, 'plant.friction'))
        for name in ('m1', 'm2', 'r1', 'r2'):
            value = np.asarray(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(value)) or np.any(value <= 0):
                raise ConfigError(f'plant.{name}: expected a finite value > 0, got {value}')

    def _terms(self, q: ArrayLike) -> Tuple[np.ndarray, float, float, float, float]:
        q = np.asarray(q, dtype=float)
        m1, m2, r1, r2 = self.m1, self.m2, self.r1, self.r2
        return q, m1, m2, r1, r2

    def mass_matrix(self, q: ArrayLike) -> np.ndarray:
        """Inertia matrix of Eq. (45), kg m^2."""
        q, m1, m2, r1, r2 = self._terms(q)
        c2 = np.cos(q[..., 1])
        a = m2 * r2 * r2
        b = m2 * r1 * r2 * c2
        m11 = (m1 + m2) * r1 * r1 + a + 2.0 * b
        m12 = a + b
        m22 = a + 0.0 * c2
        return np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)

    def coriolis(self, q: ArrayLike, qd: ArrayLike) -> np.ndarray:
        """Coriolis matrix of Eq. (45); C qd in N m."""
        q, m1, m2, r1, r2 = self._terms(q)
        qd = np.asarray(qd, dtype=float)
        h = m2 * r1 * r2 * np.sin(q[..., 1])
        zero = 0.0 * h
        row1 = np.stack([-h * qd[..., 1], -h * (qd[..., 0] + qd[..., 1])], -1)
        row2 = np.stack([h * qd[..., 0], zero], -1)
        return np.stack([row1, row2], -2)

    def gravity(self, q: ArrayLike) -> np.ndarray:
        """Gravity torque, N m (``gravity_mode`` selects the reading of Eq. 45)."""
        q, m1, m2, r1, r2 = self._terms(q)
        g = self.g
        c12 = np.cos(q[..., 0] + q[..., 1])
        g2 = m2 * r2 * g * c12
        if self.gravity_mode is Gravity.CORRECTED:
            g1 = (m1 + m2) * r1 * g * np.cos(q[..., 0]) + g2
        else:
            g1 = (m1 + m2) * r1 * r1 * g * np.cos(q[..., 1]) + g2
        return np.stack([g1, g2], -1)

    def friction(self, q: ArrayLike, qd: ArrayLike) -> np.ndarray:
        """Friction torque, N m: ``c sin(q)`` as printed, or ``c sin(qd)``."""
        q = np.asarray(q, dtype=float)
        c = np.asarray(self.friction_coeff, dtype=float)
        c = c[..., None] if c.ndim else c        # a batch of plants: (N,) -> (N, 1)
        if self.friction_mode is Friction.POSITION:
            return cast(np.ndarray, c * np.sin(q))
        if self.friction_mode is Friction.VELOCITY:
            return cast(np.ndarray, c * np.sin(np.asarray(qd, dtype=float)))
        return np.zeros_like(q)

    def forward_dynamics(self, q: ArrayLike, qd: ArrayLike, u: np.ndarray,
                         d: Optional[np.ndarray] = None) -> np.ndarray:
        """
        Joint acceleration for the 2x2 case, written out (Cramer's rule).

        Same result as the generic linear solve of :class:`RobotModel` (a
        test compares them) at a fraction of the cost: this is the inner loop
        of the simulator.
        """
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        rhs = u - self.friction(q, qd)
        if d is not None:
            rhs = rhs + d
        out: np.ndarray = np.empty_like(rhs)
        out[..., 0], out[..., 1] = two_link_acceleration(
            np, (self.m1, self.m2, self.r1, self.r2, self.g),
            self.gravity_mode is Gravity.CORRECTED, q[..., 0], q[..., 1], qd[..., 0],
            qd[..., 1], rhs[..., 0], rhs[..., 1])
        return out

    def bias(self, q: ArrayLike, qd: ArrayLike) -> np.ndarray:
        """C(q, qd) qd + G(q) + F(q, qd), written out, N m."""
        q, m1, m2, r1, r2 = self._terms(q)
        qd = np.asarray(qd, dtype=float)
        h = m2 * r1 * r2 * np.sin(q[..., 1])
        c1 = -h * qd[..., 1] * (2.0 * qd[..., 0] + qd[..., 1])
        c2 = h * qd[..., 0] * qd[..., 0]
        return cast(np.ndarray, np.stack([c1, c2], -1) + self.gravity(q) + self.friction(q, qd))

    def potential_energy(self, q: ArrayLike) -> np.ndarray:
        """Potential of the corrected gravity, J (undefined for ``as_printed``)."""
        if self.gravity_mode is not Gravity.CORRECTED:
            raise NotImplementedError('the as-printed gravity of Eq. (45) has no potential')
        q, m1, m2, r1, r2 = self._terms(q)
        return cast(np.ndarray, self.g * ((m1 + m2) * r1 * np.sin(q[..., 0])
                                          + m2 * r2 * np.sin(q[..., 0] + q[..., 1])))
