"""
The numpy reference of the TDE backstepping family (the oracle of :mod:`..laws.backstepping`).

The equations are those of :mod:`tdectl_ros.core.laws.backstepping` (the proposed
law of Liu, Wang and Yang with the corrected signs, its auxiliary system solved
exactly over a period, the adaptive bound by explicit Euler; ``integration:
euler`` for the stiff states), written here as array code over ``(n,)`` or
``(B, n)``; ``tde_backstepping`` and ``aux_backstepping`` are the same class with
parts switched off.
"""

from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from .base import OracleController, tansig
from .tde import filter_coefficient, TDEState
from ..controller import StepResult
from ..laws.backstepping import BacksteppingParams

__all__ = ['BacksteppingParams', 'BacksteppingState', 'BacksteppingTDE']


@dataclass
class BacksteppingState:
    """Mutable state of :class:`BacksteppingTDE`."""

    tde: TDEState
    z: np.ndarray          # observer state, rad/s^2
    lambda1: np.ndarray    # auxiliary state, rad
    lambda2: np.ndarray    # auxiliary state, rad/s
    theta: np.ndarray      # adaptive saturation-deviation bound


class _Derived:
    """Constants derived once from the parameters and the period (hot-loop cache)."""

    def __init__(self, p: BacksteppingParams, L: float):
        self.inv_mbar = 1.0 / p.mbar
        self.minv2 = p.minv_norm2
        self.exp_j = np.exp(-p.j * L)
        self.exp_p1 = np.exp(-p.p1 * L)
        self.gain_p1 = (1.0 - self.exp_p1) / p.p1
        self.p2_mbar = p.p2 * self.inv_mbar
        self.filt = filter_coefficient(p.accel_filter_hz, L)
        self.ffilt = filter_coefficient(p.effort_fallback_hz, L)
        self.theta_gain = L * p.mu * p.mu * self.minv2
        self.theta_leak = 1.0 - L * p.mu * p.beta
        self.comp_gain = p.mu * self.minv2 * (p.mbar if p.compensation == 'derived' else 1.0)


class BacksteppingTDE(OracleController):
    """The proposed controller (and, with parts switched off, its baselines)."""

    def _check_params(self, params: Any) -> None:
        super()._check_params(params)
        self._d = _Derived(params, self.period)

    def set_params(self, params: Any) -> None:
        """
        Swap in new parameters, keeping the state; a new ``J`` does not make ``D_hat`` jump.

        ``D_hat = z + J x2`` would step by ``(J_new - J_old) x2`` with the
        observer state kept as it is; ``z`` is shifted by ``(J_old - J_new) x2``
        instead, with ``x2`` the last velocity estimate of the delay line, so
        the estimate carries over and only its bandwidth changes.
        """
        old = self.params
        super().set_params(params)
        state = self.state
        if state is None or not (old.observer and params.observer):
            return
        dj = np.asarray(old.j, dtype=float) - np.asarray(params.j, dtype=float)
        if not np.any(dj):
            return
        tde = state.tde
        x2 = (tde.q_1 - tde.q_2) / (tde.t - tde.t_2)     # times are scalars
        state.z = state.z + dj * x2
        self.state = state

    def _initial_state(self, t: float, q: np.ndarray, qd: np.ndarray,
                       u_prev: np.ndarray) -> BacksteppingState:
        p = self.params
        j = np.broadcast_to(p.j, q.shape)
        return BacksteppingState(
            tde=TDEState.initial(t, q, qd, u_prev, self.period),
            z=-j * qd,                       # so that Dhat(0) = z + J x2(0) = 0
            lambda1=np.zeros_like(q), lambda2=np.zeros_like(q),
            theta=np.broadcast_to(p.theta0, q.shape).astype(float).copy())

    def step_arrays(self, t: float, q: np.ndarray, qd: Optional[np.ndarray],
                    yd: np.ndarray, yd_dot: np.ndarray, yd_ddot: np.ndarray,
                    u_meas: Optional[np.ndarray] = None) -> StepResult:
        """One control period (see the module docstring for the equations)."""
        p = self.params
        c = self._d
        s = self.state
        L = self.period
        x2, acc, u_tde = s.tde.estimates(
            t, q, qd, L, p.velocity_source == 'measured', c.filt,
            u_meas if p.u_prev_source == 'measured' else None,
            c.ffilt if p.u_prev_source == 'measured' else None)
        lam1, lam2 = s.lambda1, s.lambda2
        d_hat = s.z + p.j * x2 if p.observer else np.zeros_like(x2)
        e = q - yd
        e1 = e - lam1
        lam1dot = lam2 - p.p1 * lam1
        alpha = yd_dot - p.k1 * e1 - p.p1 * lam1
        e2 = x2 - alpha - lam2
        alpha_dot = yd_ddot - p.k1 * (x2 - yd_dot) + (p.k1 - p.p1) * lam1dot
        tau = u_tde + p.mbar * (alpha_dot - p.k2 * e2 - e1 - acc - d_hat) - p.p2 * lam2
        if p.compensation == 'paper':
            tau = tau + c.comp_gain * tansig(p.sigma * e2) * lam2 * s.theta
        elif p.compensation == 'derived':
            tau = tau - c.comp_gain * tansig(p.sigma * e2) * np.abs(lam2) * s.theta
        u = self.limits.clip(tau)
        dtau = u - tau
        exact = p.integration == 'exact'
        if p.observer:
            w = (u - u_tde) * c.inv_mbar + acc + p.j * x2
            s.z = -w + c.exp_j * (s.z + w) if exact else s.z - L * p.j * (s.z + w)
        if p.aux_system != 'off':
            rate = c.p2_mbar
            if p.aux_system == 'full':
                rate = rate + c.minv2 * np.sum(dtau * dtau, axis=-1, keepdims=True)
            forcing = dtau * c.inv_mbar
            if exact:
                s.lambda1 = c.exp_p1 * lam1 + c.gain_p1 * lam2
                e_a = np.exp(-rate * L)
                s.lambda2 = e_a * lam2 + (1.0 - e_a) / rate * forcing
            else:
                s.lambda1 = lam1 + L * lam1dot
                s.lambda2 = lam2 + L * (forcing - rate * lam2)
        theta = s.theta
        if p.adaptive:
            lam_term = lam2 if p.compensation == 'paper' else np.abs(lam2)
            s.theta = c.theta_leak * theta + c.theta_gain * np.abs(e2) * lam_term
        s.tde.advance(t, q, tau if p.u_prev_source == 'commanded' else u)
        diag = {'yd': yd, 'yd_dot': yd_dot, 'error': e, 'qd_est': x2, 'acc_est': acc,
                'e1': e1, 'e2': e2, 'lambda1': lam1, 'lambda2': lam2}
        if p.observer:
            diag['D_hat'] = d_hat
        if p.adaptive:
            diag['theta_hat'] = theta
        return self._result(tau, u, diag)      # absent entries are reported as NaN
