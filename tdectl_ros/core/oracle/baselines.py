"""
The numpy references of the comparison laws (the oracles of :mod:`..laws`).

* :class:`ClassicTDC`: time-delay control of Hsia and Gao (1990) and
  Youcef-Toumi and Ito (1990):
  ``tau = u_{k-1} - Mbar acc + Mbar (yd_ddot + Kd (yd_dot - x2) + Kp (yd - q))``.
* :class:`PDController`: ``tau = Kp (yd - q) + Kd (yd_dot - x2) [+ G(q)]``.
* :class:`ModelBackstepping` (ref. [37] stand-in B2): the model-based
  counterpart of the proposed law.  With the nominal model ``M, C, G`` known
  and the auxiliary system ``lambda1dot = -p1 lambda1 + lambda2``,
  ``lambda2dot = M(q)^-1 (-p2 lambda2 + dtau)``::

      tau = M(q) (-K2 e2 - e1 + adot - rho tanh(sigma e2)) + C qd + G - p2 lambda2
      rhodot = gamma (|e2| - beta rho)     (per joint, explicit Euler)

  ``lambda2`` is advanced by backward (implicit) Euler,
  ``(M + L p2) lambda2' = M lambda2 + L dtau``, which is unconditionally
  stable (its rate reaches p2 / lambda_min(M) ~ 8000 1/s on the paper's arm).
"""

from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from .base import OracleController
from .tde import check_interval, filter_coefficient, sample_interval, TDEState
from ..controller import StepResult
from ..errors import ConfigError
from ..model import RobotModel
from ..reference import Reference
from ..saturation import TorqueLimits

__all__ = ['ClassicTDC', 'PDController', 'ModelBackstepping']


@dataclass
class TDCState:
    """State of :class:`ClassicTDC`: only the delay line."""

    tde: TDEState


class ClassicTDC(OracleController):
    """Classic time-delay control with a PD error dynamics."""

    def _check_params(self, params: Any) -> None:
        super()._check_params(params)
        self._filt = filter_coefficient(params.accel_filter_hz, self.period)
        self._ffilt = filter_coefficient(params.effort_fallback_hz, self.period)

    def _initial_state(self, t: float, q: np.ndarray, qd: np.ndarray,
                       u_prev: np.ndarray) -> TDCState:
        return TDCState(TDEState.initial(t, q, qd, u_prev, self.period))

    def step_arrays(self, t: float, q: np.ndarray, qd: Optional[np.ndarray],
                    yd: np.ndarray, yd_dot: np.ndarray, yd_ddot: np.ndarray,
                    u_meas: Optional[np.ndarray] = None) -> StepResult:
        """``tau = u_{k-1} - Mbar acc + Mbar (yd_ddot + Kd edot + Kp e)``."""
        p = self.params
        s = self.state
        x2, acc, u_tde = s.tde.estimates(
            t, q, qd, self.period, p.velocity_source == 'measured',
            self._filt,
            u_meas if p.u_prev_source == 'measured' else None,
            self._ffilt if p.u_prev_source == 'measured' else None)
        e = q - yd
        tau = u_tde - p.mbar * acc + p.mbar * (yd_ddot - p.kd * (x2 - yd_dot) - p.kp * e)
        u = self.limits.clip(tau)
        s.tde.advance(t, q, tau if p.u_prev_source == 'commanded' else u)
        return self._result(tau, u, {'yd': yd, 'yd_dot': yd_dot, 'error': e, 'qd_est': x2,
                                     'acc_est': acc})


@dataclass
class PDState:
    """State of :class:`PDController`: the previous position (for Eq. 8)."""

    t: float
    q_1: np.ndarray


class PDController(OracleController):
    """Joint PD control, optionally with the model's gravity torque added."""

    def __init__(self, params: Any, reference: Optional[Reference], limits: TorqueLimits,
                 period: float, *, model: Optional[RobotModel] = None,
                 batch: Optional[int] = None) -> None:
        if params.gravity_compensation and model is None:
            raise ConfigError('options.gravity_compensation: needs a robot model (plant.*)')
        self.model = model
        super().__init__(params, reference, limits, period, batch=batch)

    def _initial_state(self, t: float, q: np.ndarray, qd: np.ndarray,
                       u_prev: np.ndarray) -> PDState:
        return PDState(t - self.period, q - self.period * qd)

    def step_arrays(self, t: float, q: np.ndarray, qd: Optional[np.ndarray],
                    yd: np.ndarray, yd_dot: np.ndarray, yd_ddot: np.ndarray,
                    u_meas: Optional[np.ndarray] = None) -> StepResult:
        """``tau = Kp (yd - q) + Kd (yd_dot - x2) [+ G(q)]``."""
        p = self.params
        s = self.state
        h = sample_interval(t - s.t, self.period)
        check_interval(h, t)
        x2 = qd if (p.velocity_source == 'measured' and qd is not None) else (q - s.q_1) / h
        e = q - yd
        tau = -p.kp * e - p.kd * (x2 - yd_dot)
        if p.gravity_compensation and self.model is not None:
            tau = tau + self.model.gravity(q)
        u = self.limits.clip(tau)
        s.t, s.q_1 = t, q
        return self._result(tau, u, {'yd': yd, 'yd_dot': yd_dot, 'error': e, 'qd_est': x2})


@dataclass
class ModelBacksteppingState:
    """State of :class:`ModelBackstepping`."""

    t: float
    q_1: np.ndarray
    lambda1: np.ndarray
    lambda2: np.ndarray
    rho: np.ndarray


class ModelBackstepping(OracleController):
    """Model-based backstepping with an auxiliary system (ref. [37] stand-in B2)."""

    def __init__(self, params: Any, reference: Optional[Reference], limits: TorqueLimits,
                 period: float, *, model: RobotModel, batch: Optional[int] = None) -> None:
        if model is None:
            raise ConfigError('law model_backstepping: needs a robot model (plant.*)')
        self.model = model
        super().__init__(params, reference, limits, period, batch=batch)

    def _initial_state(self, t: float, q: np.ndarray, qd: np.ndarray,
                       u_prev: np.ndarray) -> ModelBacksteppingState:
        rho = np.broadcast_to(self.params.rho0, q.shape).astype(float).copy()
        z = np.zeros_like(q)
        return ModelBacksteppingState(t - self.period, q - self.period * qd, z, z.copy(), rho)

    def step_arrays(self, t: float, q: np.ndarray, qd: Optional[np.ndarray],
                    yd: np.ndarray, yd_dot: np.ndarray, yd_ddot: np.ndarray,
                    u_meas: Optional[np.ndarray] = None) -> StepResult:
        """One period of the model-based law (see the module docstring)."""
        p = self.params
        s = self.state
        L = self.period
        h = sample_interval(t - s.t, L)
        check_interval(h, t)
        x2 = qd if (p.velocity_source == 'measured' and qd is not None) else (q - s.q_1) / h
        lam1, lam2 = s.lambda1, s.lambda2
        e = q - yd
        e1 = e - lam1
        alpha = -p.k1 * e1 + yd_dot - p.p1 * lam1
        e2 = x2 - alpha - lam2
        alpha_dot = yd_ddot - p.k1 * (x2 - yd_dot) + (p.k1 - p.p1) * (-p.p1 * lam1 + lam2)
        v = -p.k2 * e2 - e1 + alpha_dot - s.rho * np.tanh(p.sigma * e2)
        mm = self.model.mass_matrix(q)
        cg = self.model.bias(q, x2) - self.model.friction(q, x2)
        tau = np.einsum('...ij,...j->...i', mm, v) + cg - p.p2 * lam2
        u = self.limits.clip(tau)
        dtau = u - tau
        e_p1 = np.exp(-p.p1 * L)
        s.lambda1 = e_p1 * lam1 + (1.0 - e_p1) / p.p1 * lam2
        lhs = mm + L * (p.p2[..., None] * np.eye(self.n_joints) if np.ndim(p.p2)
                        else p.p2 * np.eye(self.n_joints))
        rhs = np.einsum('...ij,...j->...i', mm, lam2) + L * dtau
        s.lambda2 = np.linalg.solve(lhs, rhs[..., None])[..., 0]
        rho = s.rho
        s.rho = rho + L * p.gamma * (np.abs(e2) - p.beta * rho)
        s.t, s.q_1 = t, q
        return self._result(tau, u, {'yd': yd, 'yd_dot': yd_dot, 'error': e, 'qd_est': x2,
                                     'e1': e1, 'e2': e2, 'lambda1': lam1, 'lambda2': lam2,
                                     'theta_hat': rho})
