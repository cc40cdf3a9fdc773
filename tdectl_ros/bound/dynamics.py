"""
CasADi counterparts of the core robot models (forward dynamics only).

Each :class:`SymbolicModel` writes ``qdd = M(q)^-1 (u + d - C(q, qd) qd - G(q) - F(q, qd))``
of one :class:`tdectl_ros.core.model.RobotModel` as a CasADi expression, with
the model's numbers kept apart in a parameter vector (:meth:`parameters`).
Two models with the same :attr:`structure` (e.g. two arms with different
masses, same gravity and friction modes) give the same expression, so one
optimisation problem serves both: only the parameter vector changes.

The expressions follow ``core/model.py`` and ``core/omni.py`` term by term;
``test/bound/test_dynamics.py`` checks them against the numpy models at
random states to 1e-12.  CasADi is passed in (``ca``), never imported here.
"""

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Hashable

import numpy as np

from ..core.errors import ConfigError
from ..core.model import RobotModel, two_link_acceleration, TwoLinkArm
from ..core.omni import PhantomOmni, T_RAW

__all__ = ['OmniSymbolic', 'SymbolicModel', 'TwoLinkSymbolic', 'symbolic_model']


class SymbolicModel(ABC):
    """Forward dynamics of a robot model as a CasADi expression of ``(q, qd, u, d, p)``."""

    n_joints: int = 0

    @property
    @abstractmethod
    def structure(self) -> Hashable:
        """Identify the expression: models with equal structure share one NLP."""

    @abstractmethod
    def parameters(self) -> np.ndarray:
        """Return the numeric parameter vector ``p`` of this model, ``(n_p,)``."""

    @abstractmethod
    def forward_dynamics(self, ca: Any, q: Any, qd: Any, u: Any, d: Any, p: Any) -> Any:
        """
        Return ``qdd`` (``(n, 1)``) for CasADi column vectors ``q, qd, u, d`` and ``p``.

        The solver calls it once, with purely symbolic ``SX`` arguments (so it
        may differentiate with respect to ``q``), and inlines the result.
        """


def _scalar(name: str, value: Any) -> float:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 0:
        raise ConfigError(f'{name}: the bound needs one plant, got a batch of shape {arr.shape}')
    return float(arr)


@dataclass(frozen=True)
class TwoLinkSymbolic(SymbolicModel):
    """
    The two-link arm of Eq. (45) (:class:`~tdectl_ros.core.model.TwoLinkArm`).

    Parameters ``p = (m1, m2, r1, r2, g, friction_coeff)``; the gravity and
    friction modes are part of the structure.  Cramer's rule for the 2x2
    solve, as ``TwoLinkArm.forward_dynamics``.
    """

    model: TwoLinkArm

    n_joints = 2

    @property
    def structure(self) -> Hashable:
        """Return ``('two_link', gravity_mode, friction_mode)``."""
        return ('two_link', self.model.gravity_mode, self.model.friction_mode)

    def parameters(self) -> np.ndarray:
        """Return ``(m1, m2, r1, r2, g, friction_coeff)``."""
        m = self.model
        return np.array([_scalar(f'plant.{k}', getattr(m, k))
                         for k in ('m1', 'm2', 'r1', 'r2', 'g', 'friction_coeff')])

    def forward_dynamics(self, ca, q, qd, u, d, p):
        """Joint acceleration, rad/s^2 (Eq. 45 with the configured gravity and friction)."""
        rhs = u + d - _friction(ca, self.model.friction_mode, p[5], q, qd)
        return ca.vertcat(*two_link_acceleration(
            ca, tuple(p[i] for i in range(5)), self.model.gravity_mode == 'corrected',
            q[0], q[1], qd[0], qd[1], rhs[0], rhs[1]))


def _friction(ca, mode: str, c, q, qd):
    if mode == 'position':
        return c * ca.sin(q)
    if mode == 'velocity':
        return c * ca.sin(qd)
    return 0.0 * q


@dataclass(frozen=True)
class OmniSymbolic(SymbolicModel):
    """
    The Phantom Omni base arm (:class:`~tdectl_ros.core.omni.PhantomOmni`).

    Parameters ``p = (a0, a2, a3, b, m22, m33, k2, k3, friction_coeff,
    locked_waist, locked_shoulder, locked_elbow)`` (the lumped coefficients
    already multiplied by ``inertia_scale``); the active joints and the
    friction mode are part of the structure.  ``C qd`` comes from automatic
    differentiation of ``M``: ``(dM/dq . qd) qd - 0.5 d(qd^T M qd)/dq``, the
    same vector as the Christoffel-symbol ``C`` of the core times ``qd``.
    """

    model: PhantomOmni

    @property
    def n_joints(self) -> int:  # type: ignore[override]
        """Return the number of active joints."""
        return len(self.model.active)

    @property
    def structure(self) -> Hashable:
        """Return ``('omni', active joints, friction_mode)``."""
        return ('omni', tuple(self.model.active), self.model.friction_mode)

    def parameters(self) -> np.ndarray:
        """Return the lumped coefficients, the friction coefficient and the locked angles."""
        m = self.model
        return np.array(list(m._c) + [float(m.friction_coeff)] + list(m.locked))

    def forward_dynamics(self, ca, q, qd, u, d, p):
        """Joint acceleration of the active joints, rad/s^2."""
        a0, a2, a3, b, m22, m33, k2, k3, c = (p[i] for i in range(9))
        active = list(self.model.active)
        n = len(active)
        full = [p[9 + j] for j in range(3)]
        for i, j in enumerate(active):
            full[j] = q[i]
        th2 = full[1]
        th3 = full[1] + full[2]
        m11 = a0 + a2 * ca.cos(2.0 * th2) + a3 * ca.cos(2.0 * th3) \
            + b * ca.cos(th2) * ca.sin(th3)
        m23 = -0.5 * b * ca.sin(th2 - th3)
        zero = 0.0 * m11
        m_raw = ca.vertcat(ca.horzcat(m11, zero, zero), ca.horzcat(zero, m22 + zero, m23),
                           ca.horzcat(zero, m23, m33 + zero))
        t = ca.DM(T_RAW)
        m_full = ca.mtimes([t.T, m_raw, t])
        g_raw = ca.vertcat(zero, k2 * ca.cos(th2), k3 * ca.sin(th3))
        g_full = ca.mtimes(t.T, g_raw)
        mass = ca.vertcat(*[ca.horzcat(*[m_full[i, j] for j in active]) for i in active])
        grav = ca.vertcat(*[g_full[i] for i in active])
        mqd = ca.mtimes(mass, qd)
        coriolis = ca.mtimes(ca.jacobian(mqd, q), qd) \
            - 0.5 * ca.gradient(ca.dot(qd, mqd), q)
        rhs = u + d - coriolis - grav - _friction(ca, self.model.friction_mode, c, q, qd)
        if n == 1:
            return rhs / mass
        return ca.solve(mass, rhs)


def symbolic_model(model: RobotModel) -> SymbolicModel:
    """
    Return the :class:`SymbolicModel` of a core model.

    Raises
    ------
    ConfigError
        For a model without a CasADi counterpart (pass your own
        :class:`SymbolicModel` as ``symbolic=`` to the solver instead).

    """
    if isinstance(model, TwoLinkArm):
        return TwoLinkSymbolic(model)
    if isinstance(model, PhantomOmni):
        return OmniSymbolic(model)
    raise ConfigError(f'plant.model: the bound supports two_link and omni, got a '
                      f'{type(model).__name__}; pass a SymbolicModel as symbolic= for others')
