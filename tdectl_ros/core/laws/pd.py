"""
Joint PD control, optionally with the model's gravity torque (law ``pd``).

::

    tau = Kp (yd - q) + Kd (yd_dot - x2) [+ G(q)]
    u   = clip(tau)

``x2`` by Eq. (8) from the last sample (or the measured velocity).  Units:
``kp`` N m/rad, ``kd`` N m s/rad.  ``options.gravity_compensation`` needs the
robot model (``plant.*``).  The gains ramp at run time; a change of the
velocity source or of the gravity compensation switches at once.
"""

from dataclasses import dataclass
from typing import Any, Optional, Tuple

import numpy as np

from . import _tde
from .spec import (BASE_PARAMS, BASE_STATE, choice, gain_arrays, H_L, Kernel, KernelContext,
                   LawSpec, pack_base, RampFields, RateGain)
from ..kernels import (ERR_INTERVAL, model_gravity, nan_rows, OK, put_torque, put_tracking,
                       R_QD_EST, rows_without, snap, Vec)
from ..modes import VelocitySource

__all__ = ['PDParams', 'KERNEL', 'LAWS']

#: The backend may compile the functions of this module.
KERNEL_MODULE = True

PARAMS = BASE_PARAMS.extend(header=('vel', 'grav'), joint=('kp', 'kd'))
STATE = BASE_STATE.extend(joint=('q1',))
HDR, PW = PARAMS.hdr, PARAMS.pw
SHDR, SW = STATE.hdr, STATE.pw
H_VEL, H_GRAV = PARAMS.h_of('vel', 'grav')
J_KP, J_KD = PARAMS.j_of('kp', 'kd')
S_T = STATE.h('t')
S_Q1 = STATE.j('q1')
#: The diagnostic signals the step writes; the other rows are NaN.
SIGNALS = ('qd_est', 'yd', 'yd_dot', 'error')
NAN_ROWS = rows_without(SIGNALS)


@dataclass(frozen=True)
class PDParams(RampFields['PDParams']):
    """PD gains ``kp`` N m/rad, ``kd`` N m s/rad; optional model gravity compensation."""

    kp: np.ndarray
    kd: np.ndarray
    gravity_compensation: bool = False
    velocity_source: VelocitySource = VelocitySource.DIFFERENCE

    RAMPED = ('kp', 'kd')
    DISCRETE = ('gravity_compensation', 'velocity_source')

    def __post_init__(self) -> None:
        gain_arrays(self, ('kp', 'kd'), strict=False)
        choice(self, 'velocity_source', VelocitySource)
        object.__setattr__(self, 'gravity_compensation', bool(self.gravity_compensation))


def params_from_config(cfg: Any) -> PDParams:
    """Return the law's parameters from a configuration."""
    g, o = cfg.gains, cfg.options
    return PDParams(kp=np.asarray(g.kp), kd=np.asarray(g.kd),
                    gravity_compensation=o.gravity_compensation,
                    velocity_source=o.velocity_source)


def pack(p: PDParams, ctx: KernelContext) -> Optional[Tuple[np.ndarray, Optional[np.ndarray]]]:
    """Return the parameter vector and, with gravity compensation, the model's."""
    MP = None
    if p.gravity_compensation:
        MP = ctx.model_vector('options.gravity_compensation')
        if MP is None:
            return None
    P = pack_base(PARAMS, ctx)
    PARAMS.put(P, ctx.n, 'vel', float(p.velocity_source is VelocitySource.MEASURED))
    PARAMS.put(P, ctx.n, 'grav', float(p.gravity_compensation))
    PARAMS.put(P, ctx.n, 'kp', p.kp)
    PARAMS.put(P, ctx.n, 'kd', p.kd)
    return P, MP


def initial_state(p: PDParams, ctx: KernelContext, t: float, q: np.ndarray, qd: np.ndarray,
                  u_prev: np.ndarray) -> np.ndarray:
    """Return the state of a reset: the previous sample at ``t - L``, consistent with ``qd``."""
    S = STATE.blank(ctx.pre, ctx.n)
    S[..., S_T] = t - ctx.period
    STATE.put(S, ctx.n, 'q1', q - ctx.period * qd)
    return S


def step(P: Vec, MP: Vec, S: Vec, t: float, q: Vec, qd: Vec, has_qd: int, yd: Vec, ydd: Vec,
         yddd: Vec, r0: int, um: Vec, has_um: int, n: int, OUT: Vec, o0: int, SAT: Vec, s0: int,
         W: Vec) -> int:
    """``tau = Kp (yd - q) + Kd (yd_dot - x2) [+ G(q)]``."""
    h = snap(t - S[S_T], P[H_L])
    if not h > 0.0:
        return ERR_INTERVAL
    meas_v = P[H_VEL] != 0.0 and has_qd != 0
    grav = P[H_GRAV] != 0.0
    if grav:
        model_gravity(MP, q, n, W, 0, W, n)
    for i in range(n):
        b = HDR + PW * i
        s = SHDR + SW * i
        x2 = qd[i] if meas_v else (q[i] - S[s + S_Q1]) / h
        y_dot = ydd[r0 + i]
        e = q[i] - yd[r0 + i]
        tau = -P[b + J_KP] * e - P[b + J_KD] * (x2 - y_dot)
        if grav:
            tau = tau + W[i]
        put_torque(OUT, o0, n, i, tau, P, b, SAT, s0)
        put_tracking(OUT, o0, n, i, yd[r0 + i], y_dot, e)
        OUT[o0 + R_QD_EST * n + i] = x2
        S[s + S_Q1] = q[i]
    nan_rows(OUT, o0, n, NAN_ROWS)
    S[S_T] = t
    return OK


def _needs_model(cfg: Any) -> bool:
    return bool(cfg.options.gravity_compensation)


KERNEL = Kernel(step=step, params=PARAMS, state=STATE, pack=pack, initial_state=initial_state,
                signals=SIGNALS)

LAWS: Tuple[LawSpec, ...] = (
    LawSpec('pd', 'joint PD (+ model gravity compensation)', 'PD', params_from_config, KERNEL,
            needs_model=_needs_model,
            rate_gains=(RateGain('kd', per_mbar=True), RateGain('kp', order=2, per_mbar=True)),
            tunable=('kp', 'kd'),
            options=frozenset(('velocity_source', 'gravity_compensation')),
            measured_velocity=_tde.reads_measured_velocity),
)
