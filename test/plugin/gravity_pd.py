"""
Law ``gravity_pd``: a control law shipped by another package, in one file.

Joint PD plus the model's gravity torque::

    tau = Kp (yd - q) + Kd (yd_dot - x2) + G(q),    u = clip(tau)

with ``x2`` the difference of the last two samples.  It registers through the
entry-point group ``tdectl_ros.laws`` (the tests write the distribution's metadata);
nothing in tdectl_ros names it.  It uses only the public law interface
(:mod:`tdectl_ros.core.laws.spec`) and the shared kernels
(:mod:`tdectl_ros.core.kernels`), and reads the table's ``gains.kp`` and ``gains.kd``.
"""

from dataclasses import dataclass

import numpy as np

from tdectl_ros.core.kernels import (ERR_INTERVAL, KERNEL_SIGNALS, model_gravity, nan_row, OK,
                                     put_torque, put_tracking, R_QD_EST, ROW, snap)
from tdectl_ros.core.laws.spec import (always, BASE_PARAMS, BASE_STATE, gain_arrays, H_L, Kernel,
                                       LawSpec, pack_base, RampFields, RateGain, S_T)

#: The backend may compile this module's step.
KERNEL_MODULE = True

PARAMS = BASE_PARAMS.extend(joint=('kp', 'kd'))
STATE = BASE_STATE.extend(joint=('q1',))
HDR, PW, SHDR, SW = PARAMS.hdr, PARAMS.pw, STATE.hdr, STATE.pw
J_KP, J_KD, S_Q1 = PARAMS.j('kp'), PARAMS.j('kd'), STATE.j('q1')
SIGNALS = ('qd_est', 'yd', 'yd_dot', 'error')
#: The output rows this law has no value for.
NAN_ROWS = tuple(ROW[s] for s in KERNEL_SIGNALS if s not in SIGNALS)


@dataclass(frozen=True)
class GravityPDParams(RampFields['GravityPDParams']):
    """``kp`` N m/rad and ``kd`` N m s/rad per joint."""

    kp: np.ndarray
    kd: np.ndarray

    RAMPED = ('kp', 'kd')

    def __post_init__(self):
        gain_arrays(self, ('kp', 'kd'), strict=False)


def params(cfg):
    """Return the gains from the table's ``gains.kp`` and ``gains.kd``."""
    return GravityPDParams(np.asarray(cfg.gains.kp), np.asarray(cfg.gains.kd))


def pack(p, ctx):
    """Return the parameter vector and the model's kernel vector (``None``: no kernel)."""
    MP = ctx.model_vector('law gravity_pd')
    if MP is None:
        return None
    P = pack_base(PARAMS, ctx)
    PARAMS.put(P, ctx.n, 'kp', p.kp)
    PARAMS.put(P, ctx.n, 'kd', p.kd)
    return P, MP


def initial_state(p, ctx, t, q, qd, u_prev):
    """Return the state of a reset: the previous sample at ``t - L``, consistent with ``qd``."""
    S = STATE.blank(ctx.pre, ctx.n)
    S[..., S_T] = t - ctx.period
    STATE.put(S, ctx.n, 'q1', q - ctx.period * qd)
    return S


def step(P, MP, S, t, q, qd, has_qd, yd, ydd, yddd, r0, um, has_um, n, OUT, o0, SAT, s0, W):
    """``tau = Kp (yd - q) + Kd (yd_dot - x2) + G(q)``."""
    h = snap(t - S[S_T], P[H_L])
    if not h > 0.0:
        return ERR_INTERVAL
    model_gravity(MP, q, n, W, 0, W, n)
    for i in range(n):
        b = HDR + PW * i
        s = SHDR + SW * i
        x2 = (q[i] - S[s + S_Q1]) / h
        e = q[i] - yd[r0 + i]
        tau = -P[b + J_KP] * e - P[b + J_KD] * (x2 - ydd[r0 + i]) + W[i]
        put_torque(OUT, o0, n, i, tau, P, b, SAT, s0)
        put_tracking(OUT, o0, n, i, yd[r0 + i], ydd[r0 + i], e)
        OUT[o0 + R_QD_EST * n + i] = x2
        S[s + S_Q1] = q[i]
    for row in NAN_ROWS:
        nan_row(OUT, o0, n, row)
    S[S_T] = t
    return OK


LAWS = (
    LawSpec('gravity_pd', 'joint PD + model gravity (a law from another package)', 'gPD',
            params, Kernel(step=step, params=PARAMS, state=STATE, pack=pack,
                           initial_state=initial_state, signals=SIGNALS),
            needs_model=always,
            rate_gains=(RateGain('kd', per_mbar=True), RateGain('kp', order=2, per_mbar=True)),
            tunable=('kp', 'kd')),
)
