"""
Classic time-delay control (law ``tdc``): Hsia and Gao (1990), Youcef-Toumi and Ito (1990).

::

    tau = u_{k-1} - Mbar acc + Mbar (yd_ddot + Kd (yd_dot - x2) + Kp (yd - q))
    u   = clip(tau)

with ``x2``, ``acc`` and ``u_{k-1}`` from the time-delay estimation
(:mod:`._tde`).  Units: ``mbar`` kg m^2, ``kp`` 1/s^2, ``kd`` 1/s.  The gains
ramp at run time; a change of a source switches at once, bumplessly.
"""

from dataclasses import dataclass, field
from typing import Any, Optional, Tuple

import numpy as np

from . import _tde
from ._tde import tde_advance, tde_front, TDE_PARAMS, TDE_STATE
from .spec import (choice, gain_arrays, J_HI, J_LO, J_SAFE, Kernel, KernelContext, LawSpec,
                   RampFields, RateGain)
from ..kernels import (clip1, ERR_INTERVAL, nan_rows, OK, R_ACC_EST, R_ERROR, R_QD_EST, R_TAU, R_U,
                       R_YD, R_YD_DOT, rows_without, Vec)
from ..modes import UPrevSource, VelocitySource

__all__ = ['TDCParams', 'KERNEL', 'LAWS']

#: The backend may compile the functions of this module.
KERNEL_MODULE = True

PARAMS = TDE_PARAMS.extend(joint=('mbar', 'kp', 'kd'))
STATE = TDE_STATE
HDR, PW = PARAMS.hdr, PARAMS.pw
SHDR, SW = STATE.hdr, STATE.pw
J_MBAR, J_KP, J_KD = PARAMS.j_of('mbar', 'kp', 'kd')
#: The diagnostic signals the step writes; the other rows are NaN.
SIGNALS = ('qd_est', 'yd', 'yd_dot', 'error', 'acc_est')
NAN_ROWS = rows_without(SIGNALS)


@dataclass(frozen=True)
class TDCParams(RampFields['TDCParams']):
    """Classic TDC: ``mbar`` kg m^2, ``kp`` 1/s^2, ``kd`` 1/s (per joint)."""

    mbar: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    velocity_source: VelocitySource = VelocitySource.DIFFERENCE
    accel_filter_hz: np.ndarray = field(default_factory=lambda: np.zeros(()))
    u_prev_source: UPrevSource = UPrevSource.APPLIED
    effort_fallback_hz: np.ndarray = field(default_factory=lambda: np.asarray(50.0))

    RAMPED = ('mbar', 'kp', 'kd', 'accel_filter_hz', 'effort_fallback_hz')
    DISCRETE = ('velocity_source', 'u_prev_source')

    def __post_init__(self) -> None:
        gain_arrays(self, ('mbar',))
        gain_arrays(self, ('kp', 'kd'), strict=False)
        gain_arrays(self, ('accel_filter_hz', 'effort_fallback_hz'), strict=False,
                    section='options')
        choice(self, 'velocity_source', VelocitySource)
        choice(self, 'u_prev_source', UPrevSource)


def params_from_config(cfg: Any) -> TDCParams:
    """Return the law's parameters from a configuration."""
    g, o = cfg.gains, cfg.options
    return TDCParams(mbar=np.asarray(g.mbar), kp=np.asarray(g.kp), kd=np.asarray(g.kd),
                     velocity_source=o.velocity_source,
                     accel_filter_hz=np.asarray(o.accel_filter_hz), u_prev_source=o.u_prev,
                     effort_fallback_hz=np.asarray(o.effort_fallback_hz))


def pack(p: TDCParams, ctx: KernelContext) -> Tuple[np.ndarray, None]:
    """Return the parameter vector."""
    P = _tde.pack_tde(PARAMS, ctx, p.velocity_source, p.u_prev_source, p.accel_filter_hz,
                      p.effort_fallback_hz)
    for name in ('mbar', 'kp', 'kd'):
        PARAMS.put(P, ctx.n, name, getattr(p, name))
    return P, None


def initial_state(p: TDCParams, ctx: KernelContext, t: float, q: np.ndarray, qd: np.ndarray,
                  u_prev: np.ndarray) -> np.ndarray:
    """Return the state of a reset: the delay line only."""
    return _tde.tde_initial_state(STATE, ctx, t, q, qd, u_prev)


def step(P: Vec, MP: Vec, S: Vec, t: float, q: Vec, qd: Vec, has_qd: int, yd: Vec, ydd: Vec,
         yddd: Vec, r0: int, um: Vec, has_um: int, n: int, OUT: Vec, o0: int, SAT: Vec, s0: int,
         W: Vec) -> int:
    """``tau = u_{k-1} - Mbar acc + Mbar (yd_ddot + Kd edot + Kp e)``."""
    h1 = tde_front(P, S, t, q, qd, has_qd, um, has_um, n, OUT, o0, W, HDR, PW, SHDR, SW)
    if not h1 > 0.0:
        return ERR_INTERVAL
    for i in range(n):
        b = HDR + PW * i
        x2 = OUT[o0 + R_QD_EST * n + i]
        acc = OUT[o0 + R_ACC_EST * n + i]
        mbar = P[b + J_MBAR]
        y_dot = ydd[r0 + i]
        e = q[i] - yd[r0 + i]
        tau = W[i] - mbar * acc + mbar * (yddd[r0 + i] - P[b + J_KD] * (x2 - y_dot)
                                          - P[b + J_KP] * e)
        # kernels.put_torque and put_tracking written out (the python backend pays ~3 % of
        # this step per call; numba inlines either way)
        lo = P[b + J_LO]
        hi = P[b + J_HI]
        OUT[o0 + R_TAU * n + i] = tau
        OUT[o0 + R_U * n + i] = clip1(tau, lo, hi, P[b + J_SAFE])
        SAT[s0 + i] = tau > hi or tau < lo
        OUT[o0 + R_YD * n + i] = yd[r0 + i]
        OUT[o0 + R_YD_DOT * n + i] = y_dot
        OUT[o0 + R_ERROR * n + i] = e
    nan_rows(OUT, o0, n, NAN_ROWS)
    tde_advance(P, S, t, q, n, OUT, o0, SHDR, SW)
    return OK


def has_a_position_gain(cfg: Any) -> Optional[str]:
    """Check: classic TDC needs ``kp > 0`` on at least one joint."""
    if cfg.law == LAWS[0].name and not any(cfg.gains.kp):
        return f'gains.kp: expected a value > 0 for at least one joint for law {cfg.law}'
    return None


KERNEL = Kernel(step=step, params=PARAMS, state=STATE, pack=pack, initial_state=initial_state,
                signals=SIGNALS)

LAWS: Tuple[LawSpec, ...] = (
    LawSpec('tdc', 'classic time-delay control (Hsia and Gao; Youcef-Toumi and Ito)', 'TDC',
            params_from_config, KERNEL, rules=(has_a_position_gain,),
            rate_gains=(RateGain('kd'), RateGain('kp', order=2)),
            tunable=('mbar', 'kp', 'kd'), uses_mbar=True,
            options=frozenset(('velocity_source', 'accel_filter_hz', 'u_prev',
                               'effort_fallback_hz')),
            measured_velocity=_tde.reads_measured_velocity,
            reported_effort=_tde.reads_reported_effort),
)
