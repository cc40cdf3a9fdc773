"""
The proposed law of Liu, Wang and Yang, and the two backstepping baselines built from it.

Laws ``proposed``, ``tde_backstepping`` (ref. [23] reconstruction: no
observer, no auxiliary system, no adaptive term) and ``aux_backstepping``
(ref. [37] stand-in B1: the auxiliary system without its norm term, nothing
else): one kernel with parts switched off.

One discrete step at ``t = kL`` (corrected equations; PAPER-NOTES and
``docs/reproduction.md``)::

    Dhat  = z + J x2                                          Eq. (13)
    e1    = q - yd - lambda1                                  Eq. (21)
    alpha = -K1 e1 + yd_dot - p1 lambda1                      Eq. (25)
    e2    = x2 - alpha - lambda2                              Eq. (21)
    adot  = yd_ddot - K1 (x2 - yd_dot) + (K1 - p1)(-p1 lambda1 + lambda2)
    tau   = u_{k-1} - Mbar (acc + Dhat) + Mbar (-K2 e2 - e1 + adot) - p2 lambda2 + comp
    u     = clip(tau),  dtau = u - tau

with ``x2``, ``acc``, ``u_{k-1}`` from the time-delay estimation
(:mod:`._tde`) and the saturation-compensation term ``comp``:

* ``paper``:   ``+ mu tansig(sigma e2) |Mbar^-1|^2 lambda2 theta`` (Eq. 44 as printed);
* ``derived``: ``- Mbar tansig(sigma e2) |lambda2| theta mu |Mbar^-1|^2`` (the sign and
  absolute value the Lyapunov steps (31)-(34) require);
* ``none``.

``tansig(x) = 2 / (1 + exp(-2x)) - 1 = tanh(x)`` (Eq. 43).  The states then
advance over one period with the inputs held:

* observer (13): ``zdot = -J (z + w)``, ``w = Mbar^-1 (u - u_{k-1}) + acc + J x2``;
  exact: ``z <- -w + exp(-J L) (z + w)``;
* auxiliary system (18): ``lambda1dot = -p1 lambda1 + lambda2``,
  ``lambda2dot = -a lambda2 + Mbar^-1 dtau`` with
  ``a = Mbar^-1 p2 + |Mbar^-1|^2 |dtau|^2`` (stiff: a = 743 .. 5200 1/s for the
  paper's gains); both are linear over a step and solved exactly;
* adaptive bound (37), per joint, explicit Euler (slow, rate mu beta):
  ``theta <- theta + L mu (mu |e2| |Mbar^-1|^2 lambda2' - beta theta)``, with
  ``lambda2' = lambda2`` (``paper``) or ``|lambda2|`` (``derived``).

``integration: euler`` replaces the exact steps of ``z``, ``lambda1`` and
``lambda2`` by explicit Euler, which diverges at L = 1 ms (kept to show it).
``|Mbar^-1|`` is the spectral norm, ``1 / min(Mbar_ii)`` for diagonal Mbar.
Units: ``mbar`` kg m^2; ``k1``, ``k2``, ``p1``, ``j`` 1/s; ``p2`` N m s/rad;
``beta``, ``mu`` dimensionless; ``sigma`` s/rad.

Runtime changes: the gains and the filter cutoff ramp (:class:`RampFields`);
a change of a discrete option switches at once with a bumpless restart; a new
``J`` shifts the observer state so that ``D_hat`` carries over (:func:`retune`).
"""

from dataclasses import dataclass, field, replace
import math
from typing import Any, Tuple

import numpy as np

from . import _tde
from ._tde import tde_advance, tde_front, TDE_PARAMS, TDE_STATE
from .spec import (choice, gain_arrays, H_L, J_HI, J_LO, J_SAFE, Kernel, KernelContext, LawSpec,
                   RampFields, RateGain)
from ..errors import ConfigError
from ..kernels import (clip1, ERR_INTERVAL, OK, R_ACC_EST, R_D_HAT, R_E1, R_E2, R_ERROR,
                       R_LAMBDA1, R_LAMBDA2, R_QD_EST, R_TAU, R_THETA_HAT, R_U, R_YD, R_YD_DOT,
                       Vec)
from ..modes import AuxSystem, Compensation, Integration, UPrevSource, VelocitySource

__all__ = ['BacksteppingParams', 'KERNEL', 'LAWS', 'PARAMS', 'STATE', 'params_from_config']

#: The backend may compile the functions of this module.
KERNEL_MODULE = True

#: Parameter vector: the TDE slots, the switches, the gains and their derived constants.
PARAMS = TDE_PARAMS.extend(
    header=('minv2', 'obs', 'aux', 'adapt', 'comp', 'exact'),
    joint=('mbar', 'k1', 'k2', 'p1', 'p2', 'j', 'sigma', 'inv_mbar', 'exp_j', 'exp_p1',
           'gain_p1', 'p2_mbar', 'theta_gain', 'theta_leak', 'comp_gain', 'exp_a0'))
#: State: the TDE delay line, then the observer, auxiliary and adaptive states.
STATE = TDE_STATE.extend(joint=('z', 'lam1', 'lam2', 'theta'))

HDR, PW = PARAMS.hdr, PARAMS.pw
SHDR, SW = STATE.hdr, STATE.pw
(H_MINV2, H_OBS, H_AUX, H_ADAPT, H_COMP, H_EXACT) = \
    PARAMS.h_of('minv2', 'obs', 'aux', 'adapt', 'comp', 'exact')
# (exp_a0 = exp(-p2 Mbar^-1 L): exp(-a L) while dtau = 0)
(J_MBAR, J_K1, J_K2, J_P1, J_P2, J_J, J_SIGMA, J_INV_MBAR, J_EXP_J, J_EXP_P1, J_GAIN_P1,
 J_P2_MBAR, J_THETA_GAIN, J_THETA_LEAK, J_COMP_GAIN, J_EXP_A0) = \
    PARAMS.j_of('mbar', 'k1', 'k2', 'p1', 'p2', 'j', 'sigma', 'inv_mbar', 'exp_j', 'exp_p1',
                'gain_p1', 'p2_mbar', 'theta_gain', 'theta_leak', 'comp_gain', 'exp_a0')
S_Z, S_LAM1, S_LAM2, S_THETA = STATE.j_of('z', 'lam1', 'lam2', 'theta')

#: Codes of the discrete options in their header slots.
AUX_CODE = {AuxSystem.OFF: 0.0, AuxSystem.NO_NORM_TERM: 1.0, AuxSystem.FULL: 2.0}
COMP_CODE = {Compensation.NONE: 0.0, Compensation.PAPER: 1.0, Compensation.DERIVED: 2.0}


# ------------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class BacksteppingParams(RampFields['BacksteppingParams']):
    """Parameters of the TDE backstepping family (diagonal gains as per-joint arrays)."""

    mbar: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    j: np.ndarray
    beta: np.ndarray = field(default_factory=lambda: np.asarray(0.01))
    mu: np.ndarray = field(default_factory=lambda: np.asarray(0.8))
    sigma: np.ndarray = field(default_factory=lambda: np.asarray(20.0))
    theta0: np.ndarray = field(default_factory=lambda: np.asarray(0.01))
    compensation: Compensation = Compensation.DERIVED
    observer: bool = True
    aux_system: AuxSystem = AuxSystem.FULL
    adaptive: bool = True
    velocity_source: VelocitySource = VelocitySource.DIFFERENCE
    accel_filter_hz: np.ndarray = field(default_factory=lambda: np.zeros(()))
    integration: Integration = Integration.EXACT
    u_prev_source: UPrevSource = UPrevSource.APPLIED
    effort_fallback_hz: np.ndarray = field(default_factory=lambda: np.asarray(50.0))

    RAMPED = ('mbar', 'k1', 'k2', 'p1', 'p2', 'j', 'beta', 'mu', 'sigma', 'accel_filter_hz',
              'effort_fallback_hz')
    DISCRETE = ('compensation', 'observer', 'aux_system', 'adaptive', 'velocity_source',
                'integration', 'u_prev_source')
    FIXED = ('theta0',)

    def __post_init__(self) -> None:
        gain_arrays(self, ('mbar', 'k1', 'k2', 'p1', 'p2', 'sigma'))
        gain_arrays(self, ('j', 'beta'), strict=False)
        gain_arrays(self, ('accel_filter_hz', 'effort_fallback_hz'), strict=False,
                    section='options')
        gain_arrays(self, ('mu', 'theta0'), strict=None)
        if np.any(self.mu <= 0) or np.any(self.mu >= 1):
            raise ConfigError(f'gains.mu: expected 0 < mu < 1 (Eq. 29), got {self.mu.tolist()}')
        choice(self, 'compensation', Compensation)
        choice(self, 'aux_system', AuxSystem)
        choice(self, 'integration', Integration)
        choice(self, 'velocity_source', VelocitySource)
        choice(self, 'u_prev_source', UPrevSource)
        for name in ('observer', 'adaptive'):
            object.__setattr__(self, name, bool(getattr(self, name)))

    @property
    def minv_norm2(self) -> np.ndarray:
        """``|Mbar^-1|^2`` (spectral norm squared), per batch member, keepdims."""
        return np.asarray((1.0 / np.min(self.mbar, axis=-1, keepdims=True)) ** 2)


def params_from_config(cfg: Any) -> BacksteppingParams:
    """Return the proposed law's parameters from a configuration."""
    g, o = cfg.gains, cfg.options
    return BacksteppingParams(
        mbar=np.asarray(g.mbar), k1=np.asarray(g.k1), k2=np.asarray(g.k2),
        p1=np.asarray(g.p1), p2=np.asarray(g.p2), j=np.asarray(g.j),
        beta=np.asarray(g.beta), mu=np.asarray(g.mu), sigma=np.asarray(g.sigma),
        theta0=np.asarray(g.theta0), compensation=o.compensation, observer=o.observer,
        aux_system=o.aux_system, adaptive=o.adaptive, velocity_source=o.velocity_source,
        accel_filter_hz=np.asarray(o.accel_filter_hz), integration=o.integration,
        u_prev_source=o.u_prev, effort_fallback_hz=np.asarray(o.effort_fallback_hz))


def _tde_backstepping(cfg: Any) -> BacksteppingParams:
    """Ref. [23] reconstruction: no observer, no auxiliary system, no adaptive term."""
    return replace(params_from_config(cfg), observer=False, aux_system=AuxSystem.OFF,
                   adaptive=False, compensation=Compensation.NONE)


def _aux_backstepping(cfg: Any) -> BacksteppingParams:
    """Ref. [37] stand-in B1: the auxiliary system without its norm term, nothing else."""
    return replace(params_from_config(cfg), observer=False,
                   aux_system=AuxSystem.NO_NORM_TERM, adaptive=False,
                   compensation=Compensation.NONE)


# ------------------------------------------------------------------------------- kernel data
def pack(p: BacksteppingParams, ctx: KernelContext) -> Tuple[np.ndarray, None]:
    """Return the parameter vector: the gains and the constants derived from them and ``L``."""
    L, n = ctx.period, ctx.n
    P = _tde.pack_tde(PARAMS, ctx, p.velocity_source, p.u_prev_source, p.accel_filter_hz,
                      p.effort_fallback_hz)
    inv_mbar = 1.0 / p.mbar
    minv2 = p.minv_norm2
    exp_p1 = np.exp(-p.p1 * L)
    p2_mbar = p.p2 * inv_mbar
    comp_gain = p.mu * minv2 * (p.mbar if p.compensation is Compensation.DERIVED else 1.0)
    values = {'minv2': minv2, 'obs': float(p.observer), 'aux': AUX_CODE[p.aux_system],
              'adapt': float(p.adaptive), 'comp': COMP_CODE[p.compensation],
              'exact': float(p.integration is Integration.EXACT),
              'mbar': p.mbar, 'k1': p.k1, 'k2': p.k2, 'p1': p.p1, 'p2': p.p2, 'j': p.j,
              'sigma': p.sigma, 'inv_mbar': inv_mbar, 'exp_j': np.exp(-p.j * L),
              'exp_p1': exp_p1, 'gain_p1': (1.0 - exp_p1) / p.p1, 'p2_mbar': p2_mbar,
              'theta_gain': L * p.mu * p.mu * minv2, 'theta_leak': 1.0 - L * p.mu * p.beta,
              'comp_gain': comp_gain, 'exp_a0': np.exp(-p2_mbar * L)}
    for name, value in values.items():
        PARAMS.put(P, n, name, value)
    return P, None


def initial_state(p: BacksteppingParams, ctx: KernelContext, t: float, q: np.ndarray,
                  qd: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
    """Return the state of a reset: the delay line, ``D_hat(0) = 0``, zero auxiliary states."""
    S = _tde.tde_initial_state(STATE, ctx, t, q, qd, u_prev)
    j = np.broadcast_to(p.j, q.shape)
    STATE.put(S, ctx.n, 'z', -j * qd)                     # so that Dhat = z + J x2 = 0
    STATE.put(S, ctx.n, 'theta', np.broadcast_to(p.theta0, q.shape))
    return S


def retune(old: BacksteppingParams, new: BacksteppingParams, ctx: KernelContext,
           S: np.ndarray) -> None:
    """
    Keep ``D_hat`` continuous across a change of ``J``: shift the observer state.

    ``D_hat = z + J x2`` would step by ``(J_new - J_old) x2`` with ``z`` kept;
    ``z`` is shifted by ``(J_old - J_new) x2`` instead, with ``x2`` the last
    velocity estimate of the delay line, so the estimate carries over and only
    its bandwidth changes.
    """
    if not (old.observer and new.observer):
        return
    dj = np.asarray(old.j, dtype=float) - np.asarray(new.j, dtype=float)
    if not np.any(dj):
        return
    n = ctx.n
    x2 = (STATE.get(S, n, 'q1') - STATE.get(S, n, 'q2')) / \
        (STATE.get(S, n, 't') - STATE.get(S, n, 't2'))[..., None]
    STATE.put(S, n, 'z', STATE.get(S, n, 'z') + dj * x2)


# ------------------------------------------------------------------------------- the step
def step(P: Vec, MP: Vec, S: Vec, t: float, q: Vec, qd: Vec, has_qd: int, yd: Vec, ydd: Vec,
         yddd: Vec, r0: int, um: Vec, has_um: int, n: int, OUT: Vec, o0: int, SAT: Vec, s0: int,
         W: Vec) -> int:
    """One period of the TDE backstepping family (the equations of the module docstring)."""
    h1 = tde_front(P, S, t, q, qd, has_qd, um, has_um, n, OUT, o0, W, HDR, PW, SHDR, SW)
    if not h1 > 0.0:
        return ERR_INTERVAL
    period = P[H_L]
    observer = P[H_OBS] != 0.0
    comp = P[H_COMP]
    aux = P[H_AUX]
    adaptive = P[H_ADAPT] != 0.0
    exact = P[H_EXACT] != 0.0
    dsum = 0.0
    for i in range(n):
        b = HDR + PW * i
        s = SHDR + SW * i
        x2 = OUT[o0 + R_QD_EST * n + i]
        acc = OUT[o0 + R_ACC_EST * n + i]
        lam1 = S[s + S_LAM1]
        lam2 = S[s + S_LAM2]
        theta = S[s + S_THETA]
        p1 = P[b + J_P1]
        k1 = P[b + J_K1]
        y_dot = ydd[r0 + i]
        d_hat = S[s + S_Z] + P[b + J_J] * x2 if observer else 0.0
        e = q[i] - yd[r0 + i]
        e1 = e - lam1
        lam1dot = lam2 - p1 * lam1
        alpha = y_dot - k1 * e1 - p1 * lam1
        e2 = x2 - alpha - lam2
        alpha_dot = yddd[r0 + i] - k1 * (x2 - y_dot) + (k1 - p1) * lam1dot
        tau = W[i] + P[b + J_MBAR] * (alpha_dot - P[b + J_K2] * e2 - e1 - acc - d_hat) \
            - P[b + J_P2] * lam2
        if comp == 1.0:
            tau = tau + P[b + J_COMP_GAIN] * math.tanh(P[b + J_SIGMA] * e2) * lam2 * theta
        elif comp == 2.0:
            tau = tau - P[b + J_COMP_GAIN] * math.tanh(P[b + J_SIGMA] * e2) * abs(lam2) * theta
        # kernels.put_torque and put_tracking written out: three laws run this step, and on
        # the python backend a call per joint costs ~3 % of it (numba inlines either way)
        lo = P[b + J_LO]
        hi = P[b + J_HI]
        u = clip1(tau, lo, hi, P[b + J_SAFE])
        OUT[o0 + R_TAU * n + i] = tau
        OUT[o0 + R_U * n + i] = u
        SAT[s0 + i] = tau > hi or tau < lo
        OUT[o0 + R_YD * n + i] = yd[r0 + i]
        OUT[o0 + R_YD_DOT * n + i] = y_dot
        OUT[o0 + R_ERROR * n + i] = e
        dtau = u - tau
        dsum = dsum + dtau * dtau
        OUT[o0 + R_E1 * n + i] = e1
        OUT[o0 + R_E2 * n + i] = e2
        OUT[o0 + R_D_HAT * n + i] = d_hat if observer else math.nan
        OUT[o0 + R_LAMBDA1 * n + i] = lam1
        OUT[o0 + R_LAMBDA2 * n + i] = lam2
        OUT[o0 + R_THETA_HAT * n + i] = theta if adaptive else math.nan
    minv2 = P[H_MINV2]
    for i in range(n):
        b = HDR + PW * i
        s = SHDR + SW * i
        x2 = OUT[o0 + R_QD_EST * n + i]
        acc = OUT[o0 + R_ACC_EST * n + i]
        tau = OUT[o0 + R_TAU * n + i]
        u = OUT[o0 + R_U * n + i]
        e2 = OUT[o0 + R_E2 * n + i]
        lam1 = S[s + S_LAM1]
        lam2 = S[s + S_LAM2]
        inv_mbar = P[b + J_INV_MBAR]
        if observer:
            jg = P[b + J_J]
            z = S[s + S_Z]
            w = (u - W[i]) * inv_mbar + acc + jg * x2
            if exact:
                S[s + S_Z] = -w + P[b + J_EXP_J] * (z + w)
            else:
                S[s + S_Z] = z - period * jg * (z + w)
        if aux != 0.0:
            rate = P[b + J_P2_MBAR]
            if aux == 2.0:
                rate = rate + minv2 * dsum
            forcing = (u - tau) * inv_mbar
            if exact:
                S[s + S_LAM1] = P[b + J_EXP_P1] * lam1 + P[b + J_GAIN_P1] * lam2
                # the same number numpy's exp gives whenever the deviation term is zero
                e_a = P[b + J_EXP_A0] if rate == P[b + J_P2_MBAR] else math.exp(-rate * period)
                S[s + S_LAM2] = e_a * lam2 + (1.0 - e_a) / rate * forcing
            else:
                S[s + S_LAM1] = lam1 + period * (lam2 - P[b + J_P1] * lam1)
                S[s + S_LAM2] = lam2 + period * (forcing - rate * lam2)
        if adaptive:
            lam_term = lam2 if comp == 1.0 else abs(lam2)
            S[s + S_THETA] = P[b + J_THETA_LEAK] * S[s + S_THETA] \
                + P[b + J_THETA_GAIN] * abs(e2) * lam_term
    tde_advance(P, S, t, q, n, OUT, o0, SHDR, SW)
    return OK


#: The kernel of the three laws of this module.
KERNEL = Kernel(step=step, params=PARAMS, state=STATE, pack=pack, initial_state=initial_state,
                signals=('qd_est', 'yd', 'yd_dot', 'error', 'D_hat', 'theta_hat', 'lambda1',
                         'lambda2', 'e1', 'e2', 'acc_est'),
                retune=retune)

_RATES = (RateGain('k1'), RateGain('k2'), RateGain('p1'), RateGain('j'))
_OPTIONS = frozenset(('compensation', 'observer', 'aux_system', 'adaptive', 'velocity_source',
                      'accel_filter_hz', 'integration', 'u_prev', 'effort_fallback_hz'))

#: The laws of this module (the registry lists them).
LAWS: Tuple[LawSpec, ...] = (
    LawSpec('proposed', 'TDE + observer + auxiliary system + adaptive bound + backstepping '
            '(Liu, Wang, Yang)', 'proposed', params_from_config, KERNEL, rate_gains=_RATES,
            tunable=('mbar', 'k1', 'k2', 'j'), uses_mbar=True, options=_OPTIONS,
            measured_velocity=_tde.reads_measured_velocity,
            reported_effort=_tde.reads_reported_effort),
    LawSpec('tde_backstepping', 'TDE + backstepping (ref. [23] reconstruction)', '[23]',
            _tde_backstepping, KERNEL, rate_gains=_RATES, tunable=('mbar', 'k1', 'k2'),
            uses_mbar=True, options=_OPTIONS,
            measured_velocity=_tde.reads_measured_velocity,
            reported_effort=_tde.reads_reported_effort),
    LawSpec('aux_backstepping', 'TDE + backstepping + auxiliary system without its norm '
            'term (ref. [37] stand-in B1)', '[37]-B1', _aux_backstepping, KERNEL,
            rate_gains=_RATES, tunable=('mbar', 'k1', 'k2'), uses_mbar=True, options=_OPTIONS,
            measured_velocity=_tde.reads_measured_velocity,
            reported_effort=_tde.reads_reported_effort),
)
