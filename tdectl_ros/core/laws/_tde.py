"""
What the laws share: the limit slots every law packs, and time-delay estimation.

The slots (:class:`~.spec.Layout`): every law's parameter vector starts with
the header slot ``L`` (the control period) and, per joint, ``lo``, ``hi``
(the effort limits) and ``safe`` (the torque closest to zero inside them);
its state header starts with ``t`` (the time of the last sample).  The TDE
laws extend that with the slots of the delay line.

Time-delay estimation (Eq. 5, 8, 9 corrected; PAPER-NOTES): with ``L`` the
control period, ``h1 = t_k - t_{k-1}`` and ``h2 = t_{k-1} - t_{k-2}``:

* velocity ``x2 = (q_k - q_{k-1}) / h1`` (Eq. 8; or the measured velocity);
* delayed acceleration ``acc = 2 ((q_k - q_{k-1}) / h1 - (q_{k-1} - q_{k-2}) / h2)
  / (h1 + h2)``, which is ``(q_k - 2 q_{k-1} + q_{k-2}) / L^2`` for uniform
  samples (the paper divides by ``L``, a typo); a skipped sample then gives the
  right slope instead of twice it;
* TDE ``S_hat = u_{k-1} - Mbar acc``, ``u_{k-1}`` the applied torque (or the
  commanded one, which winds up: kept for demonstration; or the one the robot
  reports, time-aligned with the positions even when commands arrive late).

An optional first-order low-pass (cutoff ``fc`` Hz, ``y <- y + a (x - y)``,
``a = 1 - exp(-2 pi fc L)``) acts on ``acc`` and identically on ``u_{k-1}``,
so the two stay time-aligned in Eq. (5); ``fc = 0`` for a member or a joint
means no filter there.  The filter's state follows the unfiltered estimates
while it is off, so a filter switched on at run time starts from them.

A law that takes ``u_{k-1}`` from the reported effort and gets a sample
without one (none reported, NaN, or dropped as implausible) uses the applied
command instead, low-passed with ``acc`` at the fallback cutoff (slot
``ffilt``, from ``options.effort_fallback_hz``) unless the filter above is on:
in real time a command reaches the robot zero, one or two periods after it was
computed, so the last command is often not the torque behind the measured
acceleration, and the unfiltered estimate then chatters at the Nyquist
frequency (``test/core/test_delayed_loop.py`` measures both).
Intervals within 1 ns of ``L`` count as ``L`` (stamps are integer
nanoseconds on the wire).
"""

import math
from typing import Any, cast, Optional

import numpy as np

from .spec import BASE_PARAMS, H_L, KernelContext, Layout, pack_base
from ..kernels import R_ACC_EST, R_QD_EST, R_TAU, R_U, snap, Vec
from ..modes import UPrevSource, VelocitySource

__all__ = ['TDE_PARAMS', 'TDE_STATE', 'tde_front', 'tde_advance',
           'pack_base', 'pack_tde', 'tde_initial_state', 'filter_coefficient',
           'reads_reported_effort']

#: The backend may compile the functions of this module.
KERNEL_MODULE = True

#: The TDE laws' slots: the velocity and u(t - L) sources, the filter, the filter of
#: the effort fallback.
TDE_PARAMS = BASE_PARAMS.extend(header=('vel', 'uprev', 'filter_on'), joint=('filt', 'ffilt'))
#: The TDE delay line: times and positions of the two previous samples, the torque
#: applied over the last period, the filtered acceleration and torque.
TDE_STATE = Layout(header=('t', 't2'), joint=('q1', 'q2', 'uprev', 'accf', 'uf'))

H_VEL, H_UPREV, H_FILT = TDE_PARAMS.h_of('vel', 'uprev', 'filter_on')
J_FILT, J_FFILT = TDE_PARAMS.j_of('filt', 'ffilt')
S_T, S_T2 = TDE_STATE.h_of('t', 't2')
S_Q1, S_Q2, S_UPREV, S_ACCF, S_UF = TDE_STATE.j_of('q1', 'q2', 'uprev', 'accf', 'uf')

#: Codes of ``options.u_prev`` in slot ``uprev``.
UPREV_CODE = {UPrevSource.APPLIED: 0.0, UPrevSource.COMMANDED: 1.0, UPrevSource.MEASURED: 2.0}


# ------------------------------------------------------------------------------- kernels
def tde_front(P: Vec, S: Vec, t: float, q: Vec, qd: Vec, has_qd: int, um: Vec, has_um: int, n: int,
              OUT: Vec, o0: int, W: Vec, hdr: int, pw: int, shdr: int, sw: int) -> float:
    """
    TDE estimates: ``x2`` and ``acc`` to the output rows, ``u_{k-1}`` to ``W[0:n]``.

    ``hdr``, ``pw`` are the law's parameter header and block lengths, ``shdr``,
    ``sw`` its state's.  Returns the sample interval ``h1``; nothing is
    changed when it is not > 0.
    """
    period = P[H_L]
    h1 = snap(t - S[S_T], period)
    if not h1 > 0.0:
        return h1
    h2 = snap(S[S_T] - S[S_T2], period)
    meas_v = P[H_VEL] != 0.0 and has_qd != 0
    meas_u = P[H_UPREV] == 2.0 and has_um != 0
    fallback = P[H_UPREV] == 2.0 and has_um == 0
    filt_on = P[H_FILT] != 0.0
    uniform = h1 == period and h2 == period
    for i in range(n):
        s = shdr + sw * i
        qi = q[i]
        q1 = S[s + S_Q1]
        q2 = S[s + S_Q2]
        if meas_v:
            x2 = qd[i]
        else:
            x2 = (qi - q1) / h1
        if uniform:
            acc = (qi - 2.0 * q1 + q2) / (period * period)
        else:
            acc = 2.0 * ((qi - q1) / h1 - (q1 - q2) / h2) / (h1 + h2)
        up = um[i] if meas_u else S[s + S_UPREV]
        a = P[hdr + pw * i + J_FILT] if filt_on else 0.0
        if a == 0.0 and fallback:   # no reported effort: the applied command, low-passed
            a = P[hdr + pw * i + J_FFILT]
        if a != 0.0:                # fc = 0 for this member or joint: no filter
            acc = S[s + S_ACCF] + a * (acc - S[s + S_ACCF])
            up = S[s + S_UF] + a * (up - S[s + S_UF])
        # the filter's state follows the estimates even while it is off, so that a
        # filter switched on at run time starts from them (bumpless)
        S[s + S_ACCF] = acc
        S[s + S_UF] = up
        OUT[o0 + R_QD_EST * n + i] = x2
        OUT[o0 + R_ACC_EST * n + i] = acc
        W[i] = up
    return h1


def tde_advance(P: Vec, S: Vec, t: float, q: Vec, n: int, OUT: Vec, o0: int, shdr: int,
                sw: int) -> None:
    """Shift the TDE delay line after a step (``u_{k-1}``: the applied or commanded torque)."""
    commanded = P[H_UPREV] == 1.0
    for i in range(n):
        s = shdr + sw * i
        S[s + S_Q2] = S[s + S_Q1]
        S[s + S_Q1] = q[i]
        S[s + S_UPREV] = OUT[o0 + R_TAU * n + i] if commanded else OUT[o0 + R_U * n + i]
    S[S_T2] = S[S_T]
    S[S_T] = t


def reads_measured_velocity(params: Any) -> bool:
    """Return True when the law's ``velocity_source`` is ``measured`` (a law's declaration)."""
    return params.velocity_source is VelocitySource.MEASURED


def reads_reported_effort(params: Any) -> bool:
    """Return True when the law's ``u_prev_source`` is ``measured`` (a law's declaration)."""
    return params.u_prev_source is UPrevSource.MEASURED


# ------------------------------------------------------------------------------- packing
def filter_coefficient(cutoff_hz: Any, period: float) -> Optional[np.ndarray]:
    """
    Return the exact coefficient ``1 - exp(-2 pi fc L)``, or ``None`` for no filter.

    ``fc = 0`` for every member and joint means no filter; where only some
    have ``fc = 0``, their coefficient is 0 (unfiltered there).
    """
    fc = np.asarray(cutoff_hz, dtype=float)
    if not np.any(fc):
        return None
    return cast(np.ndarray, 1.0 - np.exp(-2.0 * math.pi * fc * period))


def pack_tde(layout: Layout, ctx: KernelContext, velocity_source: VelocitySource,
             u_prev_source: UPrevSource, cutoff_hz: Any, fallback_hz: Any) -> np.ndarray:
    """Return a parameter vector with the base and the TDE slots written."""
    P = pack_base(layout, ctx)
    filt = filter_coefficient(cutoff_hz, ctx.period)
    ffilt = filter_coefficient(fallback_hz, ctx.period)
    layout.put(P, ctx.n, 'ffilt', 0.0 if ffilt is None else ffilt)
    layout.put(P, ctx.n, 'vel', float(velocity_source is VelocitySource.MEASURED))
    layout.put(P, ctx.n, 'uprev', UPREV_CODE[u_prev_source])
    layout.put(P, ctx.n, 'filter_on', float(filt is not None))
    layout.put(P, ctx.n, 'filt', 0.0 if filt is None else filt)
    return P


def tde_initial_state(layout: Layout, ctx: KernelContext, t: float, q: np.ndarray,
                      qd: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
    """
    Return a state vector of ``layout`` with the delay line at ``t - L``, ``t - 2L``.

    The delay line is consistent with ``qd`` and zero acceleration, so the
    first velocity estimate is ``qd`` and the first acceleration estimate 0;
    ``u_prev`` is the torque applied before (a reset with the last command is
    bumpless).
    """
    L = ctx.period
    S = layout.blank(ctx.pre, ctx.n)
    S[..., layout.h('t')] = t - L
    S[..., layout.h('t2')] = t - 2.0 * L
    for name, value in (('q1', q - L * qd), ('q2', q - 2.0 * L * qd), ('uprev', u_prev),
                        ('accf', np.zeros_like(q)), ('uf', u_prev)):
        layout.put(S, ctx.n, name, value)
    return S
