"""
Model-based backstepping with an auxiliary system (law ``model_backstepping``).

Ref. [37] stand-in B2: the model-based counterpart of the proposed law.  With
the nominal model ``M, C, G`` known (``plant.*``) and the auxiliary system
``lambda1dot = -p1 lambda1 + lambda2``, ``lambda2dot = M(q)^-1 (-p2 lambda2 + dtau)``::

    tau = M(q) (-K2 e2 - e1 + adot - rho tanh(sigma e2)) + C qd + G - p2 lambda2
    rhodot = gamma (|e2| - beta rho)     (per joint, explicit Euler)

``e1``, ``e2``, ``adot`` as in the proposed law (:mod:`.backstepping`);
``x2`` by Eq. (8).  ``lambda2`` is advanced by backward (implicit) Euler,
``(M + L p2) lambda2' = M lambda2 + L dtau``, which is unconditionally stable
(its rate reaches ``p2 / lambda_min(M)`` ~ 8000 1/s on the paper's arm).
Units as the proposed law; ``gamma`` 1/s, ``rho0`` rad/s^2.  The gains ramp
at run time; a change of the velocity source switches at once.
"""

from dataclasses import dataclass, field
import math
from typing import Any, Optional, Tuple

import numpy as np

from . import _tde
from .spec import (always, BASE_PARAMS, BASE_STATE, choice, gain_arrays, H_L, Kernel,
                   KernelContext, LawSpec, pack_base, RampFields, RateGain)
from ..kernels import (ERR_INTERVAL, friction, model_bias, model_mass, OK, put_torque,
                       put_tracking, R_ACC_EST, R_D_HAT, R_E1, R_E2, R_LAMBDA1, R_LAMBDA2,
                       R_QD_EST, R_TAU, R_THETA_HAT, R_U, snap, solve_small, Vec)
from ..modes import VelocitySource

__all__ = ['ModelBacksteppingParams', 'KERNEL', 'LAWS']

#: The backend may compile the functions of this module.
KERNEL_MODULE = True

PARAMS = BASE_PARAMS.extend(header=('vel',),
                            joint=('k1', 'k2', 'p1', 'p2', 'sigma', 'gamma', 'beta', 'exp_p1'))
STATE = BASE_STATE.extend(joint=('q1', 'lam1', 'lam2', 'rho'))
HDR, PW = PARAMS.hdr, PARAMS.pw
SHDR, SW = STATE.hdr, STATE.pw
H_VEL = PARAMS.h('vel')
(J_K1, J_K2, J_P1, J_P2, J_SIGMA, J_GAMMA, J_BETA, J_EXP_P1) = \
    PARAMS.j_of('k1', 'k2', 'p1', 'p2', 'sigma', 'gamma', 'beta', 'exp_p1')
S_T = STATE.h('t')
S_Q1, S_LAM1, S_LAM2, S_RHO = STATE.j_of('q1', 'lam1', 'lam2', 'rho')


@dataclass(frozen=True)
class ModelBacksteppingParams(RampFields['ModelBacksteppingParams']):
    """Gains of the model-based law (units as the proposed law; ``gamma`` 1/s)."""

    k1: np.ndarray
    k2: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    sigma: np.ndarray = field(default_factory=lambda: np.asarray(20.0))
    gamma: np.ndarray = field(default_factory=lambda: np.asarray(1.0))
    beta: np.ndarray = field(default_factory=lambda: np.asarray(0.01))
    rho0: np.ndarray = field(default_factory=lambda: np.asarray(0.0))
    velocity_source: VelocitySource = VelocitySource.DIFFERENCE

    RAMPED = ('k1', 'k2', 'p1', 'p2', 'sigma', 'gamma', 'beta')
    DISCRETE = ('velocity_source',)
    FIXED = ('rho0',)

    def __post_init__(self) -> None:
        gain_arrays(self, ('k1', 'k2', 'p1', 'p2', 'sigma'))
        gain_arrays(self, ('gamma', 'beta', 'rho0'), strict=False)
        choice(self, 'velocity_source', VelocitySource)


def params_from_config(cfg: Any) -> ModelBacksteppingParams:
    """Return the law's parameters from a configuration."""
    g, o = cfg.gains, cfg.options
    return ModelBacksteppingParams(
        k1=np.asarray(g.k1), k2=np.asarray(g.k2), p1=np.asarray(g.p1), p2=np.asarray(g.p2),
        sigma=np.asarray(g.sigma), gamma=np.asarray(g.gamma), beta=np.asarray(g.beta),
        rho0=np.asarray(g.rho0), velocity_source=o.velocity_source)


def pack(p: ModelBacksteppingParams, ctx: KernelContext
         ) -> Optional[Tuple[np.ndarray, Optional[np.ndarray]]]:
    """Return the parameter vector and the model's."""
    MP = ctx.model_vector(f'law {LAWS[0].name}')
    if MP is None:
        return None
    P = pack_base(PARAMS, ctx)
    PARAMS.put(P, ctx.n, 'vel', float(p.velocity_source is VelocitySource.MEASURED))
    for name in ('k1', 'k2', 'p1', 'p2', 'sigma', 'gamma', 'beta'):
        PARAMS.put(P, ctx.n, name, getattr(p, name))
    PARAMS.put(P, ctx.n, 'exp_p1', np.exp(-p.p1 * ctx.period))
    return P, MP


def initial_state(p: ModelBacksteppingParams, ctx: KernelContext, t: float, q: np.ndarray,
                  qd: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
    """Return the state of a reset: the previous sample, zero auxiliary states, ``rho0``."""
    S = STATE.blank(ctx.pre, ctx.n)
    S[..., S_T] = t - ctx.period
    STATE.put(S, ctx.n, 'q1', q - ctx.period * qd)
    STATE.put(S, ctx.n, 'rho', np.broadcast_to(p.rho0, q.shape))
    return S


def step(P: Vec, MP: Vec, S: Vec, t: float, q: Vec, qd: Vec, has_qd: int, yd: Vec, ydd: Vec,
         yddd: Vec, r0: int, um: Vec, has_um: int, n: int, OUT: Vec, o0: int, SAT: Vec, s0: int,
         W: Vec) -> int:
    """One period of the model-based law (the equations of the module docstring)."""
    period = P[H_L]
    h = snap(t - S[S_T], period)
    if not h > 0.0:
        return ERR_INTERVAL
    meas_v = P[H_VEL] != 0.0 and has_qd != 0
    # scratch: x2 (n), v (n), M (n*n), cg (n), friction (n), lhs (n*n), rhs (n), free
    wx = 0
    wv = n
    wm = 2 * n
    wc = 2 * n + n * n
    wf = 3 * n + n * n
    wl = 4 * n + n * n
    wr = 4 * n + 2 * n * n
    wfree = 5 * n + 2 * n * n
    for i in range(n):
        s = SHDR + SW * i
        W[wx + i] = qd[i] if meas_v else (q[i] - S[s + S_Q1]) / h
    x2v = W[wx:wx + n]
    for i in range(n):
        b = HDR + PW * i
        s = SHDR + SW * i
        x2 = W[wx + i]
        lam1 = S[s + S_LAM1]
        lam2 = S[s + S_LAM2]
        k1 = P[b + J_K1]
        p1 = P[b + J_P1]
        y_dot = ydd[r0 + i]
        e = q[i] - yd[r0 + i]
        e1 = e - lam1
        alpha = -k1 * e1 + y_dot - p1 * lam1
        e2 = x2 - alpha - lam2
        alpha_dot = yddd[r0 + i] - k1 * (x2 - y_dot) + (k1 - p1) * (-p1 * lam1 + lam2)
        W[wv + i] = -P[b + J_K2] * e2 - e1 + alpha_dot \
            - S[s + S_RHO] * math.tanh(P[b + J_SIGMA] * e2)
        put_tracking(OUT, o0, n, i, yd[r0 + i], y_dot, e)
        OUT[o0 + R_QD_EST * n + i] = x2
        OUT[o0 + R_E1 * n + i] = e1
        OUT[o0 + R_E2 * n + i] = e2
        OUT[o0 + R_LAMBDA1 * n + i] = lam1
        OUT[o0 + R_LAMBDA2 * n + i] = lam2
        OUT[o0 + R_THETA_HAT * n + i] = S[s + S_RHO]
        OUT[o0 + R_ACC_EST * n + i] = math.nan
        OUT[o0 + R_D_HAT * n + i] = math.nan
    model_mass(MP, q, n, W, wm, W, wfree)
    model_bias(MP, q, x2v, n, W, wc, W, wfree)
    friction(MP, q, x2v, n, W, wf)
    for i in range(n):
        b = HDR + PW * i
        s = SHDR + SW * i
        mv = 0.0
        for j in range(n):
            mv = mv + W[wm + i * n + j] * W[wv + j]
        tau = mv + (W[wc + i] - W[wf + i]) - P[b + J_P2] * S[s + S_LAM2]
        put_torque(OUT, o0, n, i, tau, P, b, SAT, s0)
    for i in range(n):
        b = HDR + PW * i
        s = SHDR + SW * i
        lam2 = S[s + S_LAM2]
        mv = 0.0
        for j in range(n):
            mij = W[wm + i * n + j]
            mv = mv + mij * S[SHDR + SW * j + S_LAM2]
            W[wl + i * n + j] = mij + period * P[b + J_P2] if i == j else mij + 0.0
        dtau = OUT[o0 + R_U * n + i] - OUT[o0 + R_TAU * n + i]
        W[wr + i] = mv + period * dtau
        e_p1 = P[b + J_EXP_P1]
        S[s + S_LAM1] = e_p1 * S[s + S_LAM1] + (1.0 - e_p1) / P[b + J_P1] * lam2
    solve_small(W, wl, W, wr, n, W, wfree)
    for i in range(n):
        b = HDR + PW * i
        s = SHDR + SW * i
        S[s + S_LAM2] = W[wfree + i]
        rho = S[s + S_RHO]
        e2 = OUT[o0 + R_E2 * n + i]
        S[s + S_RHO] = rho + period * P[b + J_GAMMA] * (abs(e2) - P[b + J_BETA] * rho)
        S[s + S_Q1] = q[i]
    S[S_T] = t
    return OK


KERNEL = Kernel(step=step, params=PARAMS, state=STATE, pack=pack, initial_state=initial_state,
                signals=('qd_est', 'yd', 'yd_dot', 'error', 'theta_hat', 'lambda1', 'lambda2',
                         'e1', 'e2'))

LAWS: Tuple[LawSpec, ...] = (
    LawSpec('model_backstepping', 'model-based backstepping with the auxiliary system '
            '(ref. [37] stand-in B2)', '[37]-B2', params_from_config, KERNEL,
            needs_model=always,
            rate_gains=(RateGain('k1'), RateGain('k2'), RateGain('p1')),
            tunable=('k1', 'k2'), options=frozenset(('velocity_source',)),
            measured_velocity=_tde.reads_measured_velocity),
)
