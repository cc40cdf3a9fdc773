"""
The feasible-reference planner of the anticipating law (pure functions).

A plan is a *deviation* ``e(t) = r(t) - yd(t)`` of the planned reference
``r`` from the desired one, per joint, piecewise quadratic on cells starting
at the plan's start time ``t_s``: ``grid`` long up to ``coarse_after``, then
``coarse_grid`` long up to ``horizon`` (the far part needs less resolution).
In cell ``j`` (length ``Delta_j``) the deviation acceleration is the constant
``w_j``; ``e`` and ``e_dot`` are continuous, linear in ``w`` at the cell
boundaries (``PlannerConstants.Ge``, ``Gv``)::

    e_k     = e_0 + T_k e_dot_0 + sum_{i<k} (Delta_i (T_k - T_i+1) + Delta_i^2 / 2) w_i
    e_dot_k = e_dot_0 + sum_{i<k} Delta_i w_i

Following ``r`` instead of ``yd`` needs, to first order, the torque
``D_i(t) + M_ii (w_i(t) - w_bar_i(t))`` where ``D_i`` is the learned demand
(:mod:`.demand`) along the *path* ``yd + e_bar`` of the plan in force
(``e_bar``, its deviation, zero without one; ``linearise_at_plan: false``:
along ``yd``) and ``M_ii`` the learned effective inertia there.  Each new plan
is one step of a fixed-point iteration: a deviation that changes gravity or
coupling is seen by the next plan.  The demand of each cell comes from the
most certain of the models (today's Fourier model in the reference period,
the state-and-time model), where one is trusted.  The plan keeps that torque
inside the limits minus a margin, relaxed by a band of ``deadband`` times the
prediction's uncertainty (a smaller predicted violation is left to the
tracker), and minimises::

    J = sum_k Delta_k-1 e_k^2 + rho_a sum_j Delta_j w_j^2 + rho_j sum_j (w_j - w_j-1)^2 / g_j
        + kappa_T (e_N^2 + T_T^2 e_dot_N^2)

(``g_j`` the distance between cell centres; ``w_-1`` is the current plan's
``w`` at ``t_s``, so a new plan joins the old one smoothly).  The only
constraints are bounds on each ``w_j``, so every joint's plan is one strictly
convex bound-constrained QP (:mod:`.boxqp`).  Where no model is trusted the
bound is that of a return: at most ``return_torque`` of the torque range
beyond what the path needs; a joint without a credible model gets only that
bound, and returns to ``yd`` (exactly zero once there).  Joints are planned
one after the other (from the first): the plan of joint ``i`` sees the
changes of the joints planned before it, and may not push a joint whose model
is trusted past that joint's limits through the coupling of the inertia
(``coupling``); each plan trades only its own joint's error.

A reference that jumps (a step: :meth:`Reference.jumps`) jumps inside a
trusted part of the plan by ``dy`` (and its velocity by ``dv``); there ``e``
is the deviation from the reference with its jumps removed, ``e - J(t)`` that
from the reference itself, ``J`` what the jumps add since ``t_s``
(:func:`jump_offsets`), so ``r`` stays continuous and the plan moves the arm
across the step within the limits.

Everything here is a pure function of a :class:`PlanRequest` (an immutable,
picklable snapshot the law takes at a defined step: the logged cells, the
references, the settings and the previous plan, whose fitted models are
reused until ``refit_period`` of new data has been logged; in real time the
newest plan when the one in force is older, ``PlanRequest.learned``), so a plan
computed inline and one computed by a worker thread or process from the same
request are identical.
"""

from dataclasses import dataclass, field
import math
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .boxqp import solve_box_qp
from .demand import (DemandModel, fit_demand, fit_state_demand, leverage, predict_demand,
                     predict_state, state_inertia_matrix, state_inertias, state_rows,
                     StateDemand)
from ..errors import ConfigError
from ..reference import Reference

__all__ = ['PlannerSettings', 'PlannerConstants', 'PlanRequest', 'Plan', 'compute_plan',
           'MODE_REACTIVE', 'MODE_LEARNING', 'MODE_ACTIVE', 'MODE_FALLBACK', 'MODE_NAMES',
           'MODEL_NONE', 'MODEL_FOURIER', 'MODEL_STATE', 'trust_distance', 'evaluate_plan',
           'jump_offsets', 'return_plan']

#: The law does not plan: the tracker alone (the law before its first plan).
MODE_REACTIVE = 0
#: No credible demand model yet: reactive, collecting data.
MODE_LEARNING = 1
#: A credible demand model shapes the plan (anticipation active).
MODE_ACTIVE = 2
#: The model stopped being credible (its validation error grew, e.g. a
#: lumped term the models do not carry) or its plan needed too large a
#: deviation: reactive again.
MODE_FALLBACK = 3
MODE_NAMES = {MODE_REACTIVE: 'reactive', MODE_LEARNING: 'learning', MODE_ACTIVE: 'active',
              MODE_FALLBACK: 'fallback'}

#: No model shapes the joint's plan.
MODEL_NONE = 0
#: Today's model: accelerations and a Fourier series in the reference period.
MODEL_FOURIER = 1
#: The state-and-time model (:class:`~.demand.StateDemand`).
MODEL_STATE = 2


@dataclass(frozen=True)
class PlannerSettings:
    """
    Settings of the planner (the ``anticipation.*`` parameters).

    Times in s; ``margin`` and ``max_model_error`` are fractions of each
    joint's torque range ``effort_max - effort_min``.
    """

    grid: float = 0.01
    horizon: float = 1.2
    replan_period: float = 0.05
    install_delay: float = 0.02
    first_plan: float = 0.5
    min_data: float = 1.1
    memory_periods: float = 2.0
    max_memory: float = 20.0
    max_harmonics: int = 8
    lead: float = 0.3
    max_model_error: float = 0.03
    deadband: float = 2.0
    margin: float = 0.005
    max_deviation: float = 1.0
    accel_weight: float = 1e-8
    jerk_weight: float = 1e-9
    terminal_weight: float = 0.3
    terminal_time: float = 0.3
    inertia_weight: float = 1e-3
    extrapolate: bool = True
    learn_inertia: bool = True
    fourier_model: bool = True
    state_model: bool = True
    state_memory: float = 8.0
    state_harmonics: int = 4
    max_frequencies: int = 3
    max_frequency: float = 20.0
    ridge: float = 1e-6
    band_growth: bool = True
    linearise_at_plan: bool = True
    coarse_after: float = 0.4
    coarse_grid: float = 0.02
    refit_period: float = 0.1
    coupling: bool = True
    return_torque: float = 0.25
    identify_period: float = 0.5
    sub_samples: int = 5

    def __post_init__(self) -> None:
        positive = ('grid', 'horizon', 'replan_period', 'install_delay', 'lead',
                    'max_memory', 'memory_periods', 'max_deviation', 'state_memory',
                    'max_frequency', 'refit_period', 'identify_period', 'coarse_grid')
        for name in positive:
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ConfigError(f'anticipation.{name}: expected a finite value > 0, got {v}')
        non_negative = ('first_plan', 'min_data', 'max_model_error', 'deadband', 'margin',
                        'accel_weight', 'jerk_weight', 'terminal_weight',
                        'terminal_time', 'inertia_weight', 'ridge', 'coarse_after')
        for name in non_negative:
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ConfigError(f'anticipation.{name}: expected a finite value >= 0, got {v}')
        if not 0.0 <= self.margin < 0.5:
            raise ConfigError(f'anticipation.margin: expected 0 <= margin < 0.5 (a fraction of '
                              f'the torque range), got {self.margin}')
        if self.max_harmonics < 0 or self.sub_samples < 1:
            raise ConfigError(f'anticipation.max_harmonics/sub_samples: expected >= 0 and >= 1, '
                              f'got {self.max_harmonics} and {self.sub_samples}')
        if self.state_harmonics < 0 or self.max_frequencies < 0:
            raise ConfigError(f'anticipation.state_harmonics/max_frequencies: expected >= 0, '
                              f'got {self.state_harmonics} and {self.max_frequencies}')
        if self.coarse_grid < self.grid:
            raise ConfigError(f'anticipation.coarse_grid: expected at least grid ({self.grid} s), '
                              f'got {self.coarse_grid} s')
        if self.horizon < 2.0 * self.grid:
            raise ConfigError(f'anticipation.horizon: expected at least two cells of '
                              f'{self.grid} s, got {self.horizon} s')
        if self.accel_weight == 0.0 and self.jerk_weight == 0.0 and self.terminal_weight == 0.0:
            raise ConfigError('anticipation.accel_weight/jerk_weight/terminal_weight: expected '
                              'at least one > 0 (the plan QP must be strictly convex)')

    @property
    def cell_lengths(self) -> np.ndarray:
        """
        Return the lengths of a plan's cells, s.

        ``grid`` up to ``coarse_after`` after the start, ``coarse_grid``
        beyond (the far part of the plan needs less resolution), up to
        ``horizon``.
        """
        fine = int(round(min(self.coarse_after, self.horizon) / self.grid))
        rest = self.horizon - fine * self.grid
        coarse = max(int(round(rest / self.coarse_grid)), 0)
        return np.concatenate([np.full(fine, self.grid), np.full(coarse, self.coarse_grid)])

    @property
    def cells(self) -> int:
        """Return the number of cells of a plan."""
        return int(self.cell_lengths.size)


class PlannerConstants:
    """
    Matrices of the plan QP that depend only on the settings (built once per law).

    Instances are treated as immutable after construction (their arrays are
    read-only), so one instance is shared by every request.
    """

    def __init__(self, settings: PlannerSettings):
        s = settings
        dl = s.cell_lengths                    # (N,) cell lengths
        N = dl.size
        edges = np.concatenate([[0.0], np.cumsum(dl)])
        steps = edges[1:]                      # boundary k + 1 after the start
        j = np.arange(N)[:, None]
        i = np.arange(N)[None, :]
        # boundary k + 1: w_i (i <= k) adds dl_i (T_k+1 - T_i+1) + dl_i^2 / 2
        self.Ge = np.where(i <= j, dl[None, :] * (steps[:, None] - steps[None, :])
                           + 0.5 * dl[None, :] ** 2, 0.0)
        self.Gv = np.where(i <= j, dl[None, :], 0.0)
        Dm = np.eye(N) - np.eye(N, k=-1)
        gap = np.concatenate([[dl[0]], 0.5 * (dl[1:] + dl[:-1])])      # between cell centres
        T2 = s.terminal_time ** 2
        W = np.diag(dl)
        H = self.Ge.T @ W @ self.Ge + s.accel_weight * W \
            + s.jerk_weight * Dm.T @ np.diag(1.0 / gap) @ Dm \
            + s.terminal_weight * (np.outer(self.Ge[-1], self.Ge[-1])
                                   + T2 * np.outer(self.Gv[-1], self.Gv[-1]))
        # f = e0 f_e + e_dot0 f_v + w_prev f_w
        self.f_e = self.Ge.T @ dl + s.terminal_weight * self.Ge[-1]
        self.f_v = self.Ge.T @ (dl * steps) + s.terminal_weight * (
            self.Ge[-1] * steps[-1] + T2 * self.Gv[-1])
        self.f_w = np.zeros(N)
        self.f_w[0] = -s.jerk_weight / gap[0]
        self.H = 0.5 * (H + H.T)
        self.steps = steps
        self.edges = edges
        self.lengths = dl
        self.n_cells = N
        self.n_fine = int(np.sum(dl == s.grid))
        self.mid = edges[:-1] + 0.5 * dl       # cell centres after the start
        sub = s.sub_samples
        self.fine = np.concatenate([(edges[:-1, None] + dl[:, None] * (np.arange(sub) / sub)
                                     ).ravel(), [edges[-1]]])
        # the unconstrained minimiser is linear in (e0, e_dot0, w_prev): its three columns,
        # for the return plan of a law that lost its planner (a few multiply-adds)
        self.free_e, self.free_v, self.free_w = (np.linalg.solve(self.H, -f)
                                                 for f in (self.f_e, self.f_v, self.f_w))
        for arr in (self.Ge, self.Gv, self.H, self.f_e, self.f_v, self.f_w, self.steps,
                    self.edges, self.lengths, self.mid, self.fine, self.free_e, self.free_v,
                    self.free_w):
            arr.flags.writeable = False


@dataclass(frozen=True)
class PlanRequest:
    """
    Immutable snapshot from which one plan is computed.

    Arrays have a leading member axis ``B`` (1 for a single robot).  The law
    builds it at step ``step`` and installs the plan at ``install_step``,
    whose nominal time is ``t_start``.
    """

    request_id: int
    step: int
    install_step: int
    t_start: float
    e0: np.ndarray               # (B, n) current plan's deviation at t_start, rad
    ed0: np.ndarray              # (B, n) its velocity, rad/s
    w0: np.ndarray               # (B, n) its acceleration, rad/s^2
    cell_t: np.ndarray           # (C,) cell times, s
    cell_u: np.ndarray           # (C, B, n) mean applied torque, N m
    cell_acc: np.ndarray         # (C, B, n) mean measured acceleration, rad/s^2
    cell_q: np.ndarray           # (C, B, n) mean measured position, rad
    cell_qd: np.ndarray          # (C, B, n) mean measured velocity, rad/s
    references: Tuple[Reference, ...]
    periods: Tuple[Optional[float], ...]
    mbar: np.ndarray             # (B, n) TDE inertia, kg m^2
    lower: np.ndarray            # (n,) torque limits, N m
    upper: np.ndarray
    settings: PlannerSettings
    constants: Optional[PlannerConstants] = field(compare=False, repr=False)
    previous: Optional['Plan'] = field(default=None, compare=False, repr=False)
    #: The newest plan computed for this law when it is not ``previous`` (a plan that
    #: arrived after its install step): the newest learning state, its fitted models,
    #: inertia prior and ``ever_active`` are taken from it.  ``None``: ``previous``'s.
    learned: Optional['Plan'] = field(default=None, compare=False, repr=False)


def _learning(req: 'PlanRequest') -> Optional['Plan']:
    """Return the plan whose learning state (models, prior, ever_active) a request continues."""
    return req.learned if req.learned is not None else req.previous


@dataclass(frozen=True)
class Plan:
    """
    A computed plan (arrays with a leading member axis ``B``).

    ``e``, ``ed`` hold the deviation and its velocity at the ``N + 1`` cell
    boundaries, ``w`` the deviation acceleration of the ``N`` cells; the plan
    is zero before ``t_start`` and after its last cell.  Where the reference
    jumps (``jumps[b][i]``: ``(time, dy, dv)``), ``e`` is the deviation from
    the reference without its jumps, and the deviation from the reference is
    ``e - J(t)`` (:func:`jump_offsets`, :func:`evaluate_plan`).
    """

    request_id: int
    t_start: float
    grid: float                  # length of the first cells, s
    edges: np.ndarray            # (N + 1,) cell boundaries after t_start, s
    e: np.ndarray                # (B, n, N + 1), rad
    ed: np.ndarray               # (B, n, N + 1), rad/s
    w: np.ndarray                # (B, n, N), rad/s^2
    tau: np.ndarray              # (B, n, N) torque the plan expects (NaN: no model), N m
    demand: np.ndarray           # (B, n, N) predicted demand without the new w, N m
    mode: np.ndarray             # (B, n) MODE_* codes
    model_error: np.ndarray      # (B, n) validation RMS of the model in use, N m (NaN: none)
    inertia: np.ndarray          # (B, n) M_hat_ii in use (mean over the plan), kg m^2
    kind: np.ndarray             # (B, n) MODEL_* of the model in use
    rejected: np.ndarray         # (B, n) a plan needing more than max_deviation was dropped
    active: Tuple[Tuple[object, ...], ...]   # per member, per joint: the model in use
    jumps: Tuple[Tuple[Tuple[Tuple[float, float, float], ...], ...], ...]  # per member, joint
    models: Tuple['MemberModels', ...]      # per member: the fitted models, for reuse
    prior: np.ndarray            # (B, n, n) inertia prior for the next fit
    ever_active: np.ndarray      # (B, n) a credible model has been used since reset
    iterations: int              # QP linear solves
    compute_seconds: float       # wall time of compute_plan (informational only)

    def is_zero(self) -> bool:
        """Return True when the plan is exactly zero (the law then tracks ``yd``)."""
        return not (np.any(self.e) or np.any(self.ed) or np.any(self.w)
                    or any(any(j) for j in self.jumps))


def trust_distance(t: np.ndarray, t_first: float, t_last: float, period: float) -> np.ndarray:
    """
    Return the distance (s) from each time ``t`` to the nearest logged phase.

    The data cover ``[t_first, t_last]``; a time ``t`` is ``k P`` away from a
    time with the same phase.  Zero once a whole period is covered.
    """
    t = np.asarray(t, dtype=float)
    span = t_last - t_first
    if span >= period:
        return np.zeros_like(t)
    phase = np.mod(t - t_first, period)
    return np.where(phase <= span, 0.0, np.minimum(phase - span, period - phase))


def evaluate_plan(plan: Plan, t: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return ``(e, ed, w)`` of ``plan`` at times ``t`` (``(K,)``): ``(B, n, K)`` each.

    ``e`` and ``ed`` are the deviation from the reference itself (its jumps
    included).
    """
    N = plan.w.shape[-1]
    rel = np.asarray(t, dtype=float) - plan.t_start
    j = np.searchsorted(plan.edges, rel + 1e-9, side='right') - 1
    inside = (rel >= -1e-9) & (j < N)
    jj = np.clip(j, 0, N - 1)
    tau = rel - plan.edges[jj]
    w = plan.w[..., jj]
    e = plan.e[..., jj] + plan.ed[..., jj] * tau + 0.5 * w * tau * tau
    ed = plan.ed[..., jj] + w * tau
    for b, member in enumerate(plan.jumps):
        for i, joint in enumerate(member):
            if joint:
                J, Jd = jump_offsets(joint, t)
                e[b, i] -= J
                ed[b, i] -= Jd
    return (np.where(inside, e, 0.0), np.where(inside, ed, 0.0), np.where(inside, w, 0.0))


def _return(req: PlanRequest, b: int, i: int, f: np.ndarray) -> Tuple[np.ndarray, int]:
    """
    Return the plan of a joint without a credible model: back to the reference.

    Its acceleration is capped so that it asks at most ``return_torque``
    times the torque range beyond what the reference needs, with the last
    inertia identified (``Mbar`` before any): a return from a large
    deviation takes the time the arm needs, and the tracker is not driven
    into saturation by the plan itself.
    """
    s = req.settings
    c = req.constants
    assert c is not None, 'a plan request needs its PlannerConstants'
    prev = req.previous
    inertia = float(prev.prior[b, i, i]) if prev is not None else float(req.mbar[b, i])
    inertia = max(inertia, float(req.mbar[b, i]))
    if s.return_torque <= 0.0:
        return np.linalg.solve(c.H, -f), 1
    cap = np.full(c.n_cells, s.return_torque * (req.upper[i] - req.lower[i]) / inertia)
    res = solve_box_qp(c.H, f, -cap, cap)
    return res.x, res.iterations


def _window(req: PlanRequest, b: int, seconds: float
            ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return the logged cells of member ``b`` of the last ``seconds``: t, q, qd, acc, u."""
    keep = req.cell_t >= req.cell_t[-1] - seconds
    return (req.cell_t[keep], req.cell_q[keep, b], req.cell_qd[keep, b], req.cell_acc[keep, b],
            req.cell_u[keep, b])


def _fit_fourier(req: PlanRequest, b: int, period: float, prior: np.ndarray
                 ) -> Optional[DemandModel]:
    """Fit today's model (accelerations and a Fourier series in ``P``), or None."""
    s = req.settings
    n = req.lower.size
    t, _, _, acc, u = _window(req, b, min(s.memory_periods * period, s.max_memory))
    if not t.size or t[-1] - t[0] < s.min_data:
        return None
    if s.learn_inertia:
        return fit_demand(t, u, acc, period, max_harmonics=s.max_harmonics, lead=s.lead,
                          inertia_prior=prior, inertia_weight=s.inertia_weight)
    fixed = np.diag(req.mbar[b])
    fit = fit_demand(t, u - acc @ fixed.T, np.zeros_like(acc), period,
                     max_harmonics=s.max_harmonics, lead=s.lead,
                     inertia_prior=np.zeros((n, n)), inertia_weight=0.0)
    coef = fit.coef.copy()
    coef[:, :n] = fixed
    return DemandModel(coef, fit.harmonics, fit.validation_rms, fit.period, fit.t_end,
                       fit.t_start)


def _fit_state(req: PlanRequest, b: int, period: Optional[float],
               frequencies: Optional[Tuple[float, ...]]) -> Optional[StateDemand]:
    """Fit the state-and-time model (:func:`~.demand.fit_state_demand`), or None."""
    s = req.settings
    t, q, qd, acc, u = _window(req, b, min(s.state_memory, s.max_memory))
    if not t.size or t[-1] - t[0] < s.min_data:
        return None
    return fit_state_demand(t, q, qd, acc, u, base='state' if s.state_model else 'acc',
                            period=period, harmonics=s.state_harmonics,
                            max_frequencies=s.max_frequencies, max_frequency=s.max_frequency,
                            lead=s.lead, ridge=s.ridge, frequencies=frequencies)


@dataclass(frozen=True)
class MemberModels:
    """
    The fitted models of one member, kept in a plan for the next requests.

    ``fourier_time``, ``state_time``: the newest logged cell each was fitted
    to (``-inf``: never); ``frequency_time``: that of the last frequency
    identification.
    """

    fourier: Optional[DemandModel] = None
    state: Optional[StateDemand] = None
    fourier_time: float = -math.inf
    state_time: float = -math.inf
    frequency_time: float = -math.inf


def _models(req: PlanRequest, b: int, prior: np.ndarray) -> MemberModels:
    """
    Return the models of member ``b`` for this request: refitted, or those it continues.

    A model is refitted once ``refit_period`` of new data has been logged
    since its fit, at most one of the two per request (the older first): a
    plan costs one fit, not two.  The disturbance frequencies are identified
    again with a refit of the state model once ``identify_period`` has passed
    since the last identification; in between that refit keeps them.
    """
    s = req.settings
    period = req.periods[b]
    learned = _learning(req)
    prev = learned.models[b] if learned is not None else MemberModels()
    if not req.cell_t.size:
        return MemberModels()
    now = float(req.cell_t[-1])
    tol = 0.5 * s.grid
    want_f = period is not None and s.fourier_model
    stale_f = want_f and now - prev.fourier_time >= s.refit_period - tol
    stale_s = now - prev.state_time >= s.refit_period - tol
    out = prev if want_f else MemberModels(None, prev.state, -math.inf, prev.state_time,
                                           prev.frequency_time)
    if stale_s and (not stale_f or prev.state_time <= prev.fourier_time):
        identify = now - prev.frequency_time >= s.identify_period - tol or prev.state is None
        freqs = None if identify else prev.state.frequencies  # type: ignore[union-attr]
        state = _fit_state(req, b, period, freqs)
        out = MemberModels(out.fourier, state, out.fourier_time, now,
                           now if identify else prev.frequency_time)
    elif stale_f:
        fourier = _fit_fourier(req, b, period, prior)  # type: ignore[arg-type]
        out = MemberModels(fourier, out.state, now, out.state_time, out.frequency_time)
    return out


class _Path:
    """The linearisation path of one member: the reference plus the plan in force."""

    def __init__(self, req: PlanRequest, b: int):
        s = req.settings
        c = req.constants
        assert c is not None, 'a plan request needs its PlannerConstants'
        self.t_fine = req.t_start + c.fine
        self.t_mid = req.t_start + c.mid
        ref = req.references[b]
        nf = self.t_fine.size
        t_all = np.concatenate([self.t_fine, self.t_mid])
        y, yd, ydd = ref.evaluate(t_all)
        prev = req.previous
        if prev is not None and s.linearise_at_plan:
            e, ed, w = (a[b].T for a in evaluate_plan(prev, t_all))
        else:
            e = ed = w = np.zeros_like(y)
        q, qd, qdd = y + e, yd + ed, ydd + w
        self.q, self.qd, self.qdd, self.w = q[:nf], qd[:nf], qdd[:nf], w[:nf]
        self.q_mid, self.qd_mid, self.qdd_mid = q[nf:], qd[nf:], qdd[nf:]
        em, edm, wm = e[nf:], ed[nf:], w[nf:]
        self.e_mid, self.ed_mid, self.w_mid = em, edm, wm      # the plan in force's, (N, n)
        t_end = req.t_start + float(c.edges[-1])
        self.jumps = tuple((float(tj), np.asarray(dy, dtype=float), np.asarray(dv, dtype=float))
                           for tj, dy, dv in ref.jumps(req.t_start, t_end))


class _Demand:
    """
    What one model predicts for one joint along a :class:`_Path`.

    ``d_mid`` is the torque along the path at the cell centres, ``spread_hi``
    and ``spread_lo`` how far above and below it the torque goes within each
    cell (sub-samples), ``inertia`` its derivative with respect to the
    joint's acceleration there, ``cross`` with respect to every joint's,
    ``uncertainty`` that of the prediction (``sigma`` times ``growth``),
    ``trusted`` the cells where it may bound the plan.
    """

    def __init__(self, d_mid: np.ndarray, spread_hi: np.ndarray, spread_lo: np.ndarray,
                 inertia: np.ndarray, trusted: np.ndarray, sigma: float,
                 growth: np.ndarray, model: Any, kind: int, cross: Any = None):
        self.d_mid = d_mid
        self.spread_hi = spread_hi
        self.spread_lo = spread_lo
        self.inertia = inertia
        self.cross = cross                 # (N, n): d torque / d acceleration of each joint
        self.trusted = trusted
        self.sigma = sigma
        self.growth = growth
        self.uncertainty = sigma * growth
        self.model = model
        self.kind = kind


def _growth(s: PlannerSettings, t_cell: np.ndarray, t_first: float, t_last: float
            ) -> np.ndarray:
    """
    Return the factor by which the validation error grows at ``t_cell``.

    A model with identified frequencies is validated ``lead / 2`` ahead on
    average, from data centred ``T / 2`` back; extrapolated ``D`` beyond
    its data an error of a frequency shifts the phase in proportion to
    ``(D + T / 2) / (lead / 2 + T / 2)``.  The factor is that ratio
    squared: with the ratio alone, plans in the first seconds (short ``T``)
    rested on extrapolations that the validation does not see (measured on
    the design cases), and the square is the simplest stronger growth.
    """
    if not s.band_growth:
        return np.ones_like(t_cell)
    half = 0.5 * (t_last - t_first)
    ratio = (np.maximum(t_cell - t_last, 0.0) + half) / (0.5 * s.lead + half)
    growth: np.ndarray = np.maximum(1.0, ratio) ** 2
    return growth


def _spreads(d_fine: np.ndarray, d_mid: np.ndarray, sub: int) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return how far the sampled torque of each cell goes above and below its centre value.

    Both without the joint's own planned acceleration (which jumps between
    cells): what varies within a cell at a constant acceleration.
    """
    N = d_mid.size
    segs = d_fine[:N * sub].reshape(N, sub)
    hi = np.maximum(segs.max(axis=1), d_fine[sub::sub])
    lo = np.minimum(segs.min(axis=1), d_fine[sub::sub])
    return np.maximum(hi - d_mid, 0.0), np.maximum(d_mid - lo, 0.0)


def _fourier_demand(req: PlanRequest, b: int, i: int, model: DemandModel, path: _Path,
                    period: float) -> Optional[_Demand]:
    s = req.settings
    if model.harmonics[i] < 0:
        return None
    if not s.extrapolate and model.t_end - model.t_start < period:
        return None
    rng = req.upper[i] - req.lower[i]
    sigma = float(model.validation_rms[i])
    m_ii = float(model.inertia[i, i])
    if not (sigma <= s.max_model_error * rng and m_ii >= 0.5 * req.mbar[b, i]):
        return None
    nf = path.t_fine.size
    d_all = predict_demand(model, np.concatenate([path.t_fine, path.t_mid]),
                           np.vstack([path.qdd, path.qdd_mid]), (i,))[:, i]
    d_fine, d_mid = d_all[:nf], d_all[nf:]
    hi, lo = _spreads(d_fine - m_ii * path.w[:, i], d_mid - m_ii * path.w_mid[:, i],
                      s.sub_samples)
    trusted = trust_distance(path.t_mid, model.t_start, model.t_end, period) <= s.lead
    # no growth: a Fourier series in the period predicts a phase it has seen
    # (trusted cells are within lead of one), an interpolation in phase
    n = req.lower.size
    cross = np.broadcast_to(model.inertia[i], (path.t_mid.size, n)).copy()
    return _Demand(d_mid, hi, lo, np.full(path.t_mid.size, m_ii), trusted, sigma,
                   np.ones(path.t_mid.size), model, MODEL_FOURIER, cross)


class _StateRows:
    """The state model's design rows and inertias along a :class:`_Path` (all joints)."""

    def __init__(self, model: StateDemand, path: _Path):
        nf = path.t_fine.size
        rows = state_rows(model, np.concatenate([path.t_fine, path.t_mid]),
                          np.vstack([path.q, path.q_mid]), np.vstack([path.qd, path.qd_mid]),
                          np.vstack([path.qdd, path.qdd_mid]))
        inertia = state_inertias(model, np.vstack([path.q, path.q_mid]))
        self.fine, self.mid = rows[:nf], rows[nf:]
        self.inertia_fine, self.inertia_mid = inertia[:nf], inertia[nf:]
        self.matrix_mid = state_inertia_matrix(model, path.q_mid)       # (N, n, n)


def _state_demand(req: PlanRequest, b: int, i: int, model: StateDemand, path: _Path,
                  rows: _StateRows, period: Optional[float]) -> Optional[_Demand]:
    s = req.settings
    if model.columns[i].size == 0:
        return None
    rng = req.upper[i] - req.lower[i]
    sigma = float(model.validation_rms[i])
    if not sigma <= s.max_model_error * rng:
        return None
    if model.harmonics_used(i) and period is not None and not s.extrapolate \
            and model.t_end - model.t_start < period:
        return None
    N = path.t_mid.size
    if s.learn_inertia:
        m_mid = rows.inertia_mid[:, i]
        m_fine = rows.inertia_fine[:, i]
    else:
        m_mid = np.full(N, req.mbar[b, i])
        m_fine = np.full(path.t_fine.size, req.mbar[b, i])
    if not np.all(m_mid >= 0.5 * req.mbar[b, i]):
        return None
    d_fine = predict_state(model, i, rows.fine)
    d_mid = predict_state(model, i, rows.mid)
    hi, lo = _spreads(d_fine - m_fine * path.w[:, i], d_mid - m_mid * path.w_mid[:, i],
                      s.sub_samples)
    # the uncertainty of the prediction: the validation error, grown with the
    # extrapolation in time (time terms) and with the novelty of the state (leverage
    # relative to the most outlying data row); a cell is trusted while it stays
    # within the credibility threshold
    sub = s.sub_samples
    lev = leverage(model, i, rows.fine)
    segs = lev[:N * sub].reshape(N, sub)
    lev_cell = np.maximum(segs.max(axis=1), lev[sub::sub])
    growth = _growth(s, path.t_mid, model.t_start, model.t_end) if model.uses_time(i) \
        else np.ones(N)
    growth = growth * np.sqrt(np.maximum(1.0, lev_cell / max(model.leverage_max[i], 1e-300)))
    trusted = sigma * growth <= s.max_model_error * rng
    if model.harmonics_used(i) and period is not None:
        trusted &= trust_distance(path.t_mid, model.t_start, model.t_end, period) <= s.lead
    return _Demand(d_mid, hi, lo, m_mid, trusted, sigma, growth, model, MODEL_STATE,
                   rows.matrix_mid[:, i, :])


def _merge(options: List[_Demand]) -> Optional[_Demand]:
    """
    Return the demand of the most certain model in each cell (None without one).

    A cell takes its torque, derivatives and uncertainty from the trusted
    model with the smallest uncertainty there; it is trusted when one is.
    The model that shapes most cells is the one reported.
    """
    if not options:
        return None
    if len(options) == 1:
        return options[0]
    u = np.stack([np.where(o.trusted, o.uncertainty, np.inf) for o in options])
    pick = np.argmin(u, axis=0)
    cells = np.arange(pick.size)

    def take(name: str) -> np.ndarray:
        picked: np.ndarray = np.stack([getattr(o, name) for o in options])[pick, cells]
        return picked

    main = options[int(np.argmax(np.bincount(pick[np.isfinite(u.min(axis=0))],
                                             minlength=len(options))))]
    out = _Demand(take('d_mid'), take('spread_hi'), take('spread_lo'), take('inertia'),
                  np.isfinite(u.min(axis=0)), 1.0, take('uncertainty'), main.model, main.kind,
                  take('cross'))
    out.sigma = main.sigma
    return out


def jump_offsets(jumps: Sequence[Tuple[float, float, float]], t: np.ndarray
                 ) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return ``J(t)`` and ``J_dot(t)`` of one joint: what its reference's jumps add since a start.

    ``jumps`` holds ``(time, dy, dv)``: at ``time`` the reference jumps by
    ``dy`` (rad) and its velocity by ``dv`` (rad/s).
    """
    t = np.asarray(t, dtype=float)
    J = np.zeros(t.shape)
    Jd = np.zeros(t.shape)
    for tj, dy, dv in jumps:
        after = t >= tj
        J += np.where(after, dy + dv * (t - tj), 0.0)
        Jd += np.where(after, dv, 0.0)
    return J, Jd


def _member_plan(req: PlanRequest, b: int, out: Dict[str, Any]) -> int:
    """Plan member ``b`` into the arrays of ``out``; return the QP iterations used."""
    s = req.settings
    c = req.constants
    assert c is not None, 'a plan request needs its PlannerConstants'
    N = c.n_cells
    n = req.lower.size
    prev = req.previous
    period = req.periods[b]
    rng = req.upper - req.lower
    e0, ed0, w0 = req.e0[b], req.ed0[b], req.w0[b]
    mbar = req.mbar[b]
    learned = _learning(req)
    ever = learned.ever_active[b].copy() if learned is not None else np.zeros(n, dtype=bool)
    prior = learned.prior[b] if learned is not None else np.diag(mbar)
    active: List[Any] = [None] * n
    mode = np.full(n, MODE_LEARNING)
    models = _models(req, b, prior)
    fourier, state = models.fourier, models.state
    path = _Path(req, b)
    rows = _StateRows(state, path) if state is not None else None
    boundaries = req.t_start + c.steps
    iterations = 0
    new_prior = prior.copy()
    jumps_used: List[Tuple[Tuple[float, float, float], ...]] = [()] * n
    demands: List[Optional[_Demand]] = []
    for i in range(n):
        options = []
        if fourier is not None and period is not None:
            options.append(_fourier_demand(req, b, i, fourier, path, period))
        if state is not None and rows is not None:
            options.append(_state_demand(req, b, i, state, path, rows, period))
        plausible = [o for o in options if o is not None and o.trusted.any()
                     and np.all((o.d_mid[o.trusted] > req.lower[i] - rng[i])
                                & (o.d_mid[o.trusted] < req.upper[i] + rng[i]))]
        demands.append(_merge(plausible))
    limits = [_torque_limits(req, d, i) if d is not None else None
              for i, d in enumerate(demands)]
    change = np.zeros((N, n))              # w - w_bar of the joints planned so far
    for i in range(n):
        chosen = demands[i]
        J = np.zeros(N + 1)
        tau = np.full(N, np.nan)
        if chosen is not None:
            tr = chosen.trusted
            lo_tau, hi_tau = limits[i]  # type: ignore[misc]
            out['demand'][b, i] = chosen.d_mid - chosen.inertia * path.w_mid[:, i]
            out['inertia'][b, i] = float(np.mean(chosen.inertia))
            out['model_error'][b, i] = chosen.sigma
            out['kind'][b, i] = chosen.kind
            mode[i] = MODE_ACTIVE
            active[i] = chosen.model
            ever[i] = True
            if chosen.kind == MODEL_FOURIER:
                new_prior[i] = chosen.model.inertia[i]
            else:
                new_prior[i, i] = float(np.mean(chosen.inertia))
            planned = tuple((tj, float(dy[i]), float(dv[i])) for tj, dy, dv in path.jumps
                            if _jump_trusted(tj, req.t_start, s, tr)
                            and (dy[i] != 0.0 or dv[i] != 0.0))
            Jd = np.zeros(N + 1)
            Jm = np.zeros(N)
            Jdm = np.zeros(N)
            if planned:
                jumps_used[i] = planned
                J, Jd = jump_offsets(planned, np.concatenate([[req.t_start], boundaries]))
                Jm, Jdm = jump_offsets(planned, path.t_mid)
            # the torque of cell j is d_j + M_j (w_j - w_bar_j) to first order along the
            # path of the plan in force: bounds on the torque are bounds on w
            base = chosen.d_mid - chosen.inertia * path.w_mid[:, i]
            if s.coupling:
                base = base + np.sum(np.delete(chosen.cross, i, axis=1)
                                     * np.delete(change, i, axis=1), axis=1)
            lo_w = (lo_tau - base) / chosen.inertia
            hi_w = (hi_tau - base) / chosen.inertia
            if s.coupling:
                lo_w, hi_w = _coupling_bounds(demands, limits, change, path, i, lo_w, hi_w)
            if s.return_torque > 0.0:
                # where the model is not trusted the plan may ask only the extra torque
                # of a return (it does not know what the arm can do there)
                cap = s.return_torque * rng[i] / chosen.inertia
                lo_w = np.where(tr, lo_w, -cap)
                hi_w = np.where(tr, hi_w, cap)
            f = _linear_term(c, s, e0[i], ed0[i], w0[i], J[1:], Jd[-1])
            x0 = _warm_start(prev, b, i, req.t_start + c.mid)
            res = solve_box_qp(c.H, f, lo_w, hi_w, x0)
            iterations += res.iterations
            w = res.x
            tau = base + chosen.inertia * w
            e_path = e0[i] + c.steps * ed0[i] + c.Ge @ w - J[1:]
            if np.max(np.abs(e_path)) > s.max_deviation + np.max(np.abs(J)):
                out['rejected'][b, i] = True
                mode[i] = MODE_FALLBACK
                active[i] = None
                out['demand'][b, i] = np.nan
                out['kind'][b, i] = MODEL_NONE
                J = np.zeros(N + 1)
                jumps_used[i] = ()
                tau = np.full(N, np.nan)
                w, its = _return(req, b, i, _linear_term(c, s, e0[i], ed0[i], w0[i], J[1:],
                                                         0.0))
                iterations += its
        else:
            if ever[i]:
                mode[i] = MODE_FALLBACK
            if e0[i] == 0.0 and ed0[i] == 0.0 and w0[i] == 0.0:
                w = np.zeros(N)
            else:
                w, its = _return(req, b, i, _linear_term(c, s, e0[i], ed0[i], w0[i], J[1:],
                                                         0.0))
                iterations += its
        change[:, i] = w - path.w_mid[:, i]
        out['w'][b, i] = w
        out['e'][b, i, 0] = e0[i]
        out['e'][b, i, 1:] = e0[i] + c.steps * ed0[i] + c.Ge @ w
        out['ed'][b, i, 0] = ed0[i]
        out['ed'][b, i, 1:] = ed0[i] + c.Gv @ w
        out['tau'][b, i] = tau
    out['mode'][b] = mode
    out['active'].append(tuple(active))
    out['jumps'].append(tuple(jumps_used))
    out['prior'][b] = new_prior
    out['ever_active'][b] = ever
    out['models'].append(models)
    return iterations


def _torque_limits(req: PlanRequest, d: _Demand, i: int) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return the bounds of joint ``i``'s torque at the cell centres for a plan.

    The limits minus the margin and the cell's spread, relaxed by the band
    (a predicted violation within it is left to the tracker); unbounded
    where the model is not trusted.
    """
    s = req.settings
    margin = s.margin * (req.upper[i] - req.lower[i])
    band = s.deadband * d.uncertainty
    tr = d.trusted
    hi = np.where(tr, req.upper[i] - margin - d.spread_hi + band, np.inf)
    lo = np.where(tr, req.lower[i] + margin + d.spread_lo - band, -np.inf)
    crossed = lo > hi
    if crossed.any():
        mid = 0.5 * (lo[crossed] + hi[crossed])
        lo[crossed] = mid
        hi[crossed] = mid
    return lo, hi


def _coupling_bounds(demands: Sequence[Optional[_Demand]],
                     limits: Sequence[Optional[Tuple[np.ndarray, np.ndarray]]],
                     change: np.ndarray, path: _Path, i: int, lo_w: np.ndarray,
                     hi_w: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """
    Narrow joint ``i``'s bounds so that its plan does not push another joint past its limits.

    Joint ``k``'s torque changes by ``M_ki (w_i - w_bar_i)`` when joint ``i``
    changes its acceleration (coupling); where ``k``'s model is trusted that
    change may use what is left of ``k``'s torque range after its own plan
    and the joints planned before, and never make a violation worse.
    """
    w_bar = path.w_mid[:, i]
    for k, d in enumerate(demands):
        if k == i or d is None:
            continue
        bounds = limits[k]
        assert bounds is not None       # a joint with a demand has limits
        lo_k, hi_k = bounds
        base = d.d_mid + np.sum(np.delete(d.cross, [i, k], axis=1)
                                * np.delete(change, [i, k], axis=1), axis=1)
        if not np.any(change[:, k]):
            base = base + d.cross[:, k] * change[:, k]
        m = d.cross[:, i]
        room_hi = np.maximum(hi_k - base, 0.0)
        room_lo = np.minimum(lo_k - base, 0.0)
        use = d.trusted & (np.abs(m) > 1e-9)
        with np.errstate(divide='ignore', invalid='ignore'):
            a = np.where(m > 0.0, room_lo / m, room_hi / m)
            z = np.where(m > 0.0, room_hi / m, room_lo / m)
        lo_w = np.where(use, np.maximum(lo_w, w_bar + a), lo_w)
        hi_w = np.where(use, np.minimum(hi_w, w_bar + z), hi_w)
    crossed = lo_w > hi_w
    if crossed.any():
        lo_w, hi_w = lo_w.copy(), hi_w.copy()
        mid = 0.5 * (lo_w[crossed] + hi_w[crossed])      # both finite where they cross
        lo_w[crossed] = mid
        hi_w[crossed] = mid
    return lo_w, hi_w


def _jump_trusted(tj: float, t_start: float, s: PlannerSettings, trusted: np.ndarray) -> bool:
    """Return True when the cells from a jump to ``lead`` after it are all trusted."""
    edges = t_start + np.cumsum(np.concatenate([[0.0], s.cell_lengths]))
    j0 = int(np.searchsorted(edges, tj + 1e-9, side='right')) - 1
    j1 = int(np.searchsorted(edges, tj + s.lead - 1e-9, side='left'))
    cells = trusted[max(j0, 0):min(j1, trusted.size)]
    return bool(cells.size) and bool(np.all(cells))


def _linear_term(c: PlannerConstants, s: PlannerSettings, e0: float, ed0: float, w0: float,
                 J: np.ndarray, Jd_end: float) -> np.ndarray:
    """
    Return the linear term of the plan QP.

    The deviation at the cell boundaries is ``e0 + t ed0 + Ge w - J`` with
    ``J`` what the reference's jumps since the start add (zero without
    jumps); ``Jd_end`` is their velocity at the end.
    """
    f: np.ndarray = e0 * c.f_e + ed0 * c.f_v + w0 * c.f_w
    if J.any() or Jd_end != 0.0:
        f = f - c.Ge.T @ (c.lengths * J) - s.terminal_weight * (
            c.Ge[-1] * J[-1] + s.terminal_time ** 2 * c.Gv[-1] * Jd_end)
    return f


def _warm_start(prev: Optional[Plan], b: int, i: int, t_mid: np.ndarray
                ) -> Optional[np.ndarray]:
    if prev is None:
        return None
    _, _, w = evaluate_plan(prev, t_mid)
    start: np.ndarray = w[b, i]
    return start


def compute_plan(req: PlanRequest) -> Plan:
    """
    Compute the plan of a request (a pure function of the request's contents).

    For each member and joint: fit the demand models to the logged cells
    (today's Fourier model for a periodic reference, and the state-and-time
    model), keep the credible one with the smallest validation error
    (validation error, inertia, plausibility), bound the deviation
    acceleration where that model is trusted, solve the QP, and drop a plan
    whose deviation would exceed ``max_deviation`` in favour of a return to
    the reference.
    """
    start = time.perf_counter()
    B, n = req.e0.shape
    if req.constants is None:
        raise ValueError('compute_plan: the request has no PlannerConstants')
    N = req.constants.n_cells
    nan3 = np.full((B, n, N), np.nan)
    out = {'e': np.zeros((B, n, N + 1)), 'ed': np.zeros((B, n, N + 1)),
           'w': np.zeros((B, n, N)), 'tau': nan3.copy(), 'demand': nan3.copy(),
           'mode': np.zeros((B, n), dtype=int), 'model_error': np.full((B, n), np.nan),
           'inertia': np.full((B, n), np.nan), 'kind': np.zeros((B, n), dtype=int),
           'rejected': np.zeros((B, n), dtype=bool), 'active': [], 'jumps': [], 'models': [],
           'prior': np.zeros((B, n, n)), 'ever_active': np.zeros((B, n), dtype=bool)}
    iterations = 0
    for b in range(B):
        iterations += _member_plan(req, b, out)
    arrays = {k: v for k, v in out.items() if isinstance(v, np.ndarray)}
    for arr in arrays.values():
        arr.flags.writeable = False
    return Plan(req.request_id, req.t_start, req.settings.grid, req.constants.edges,
                active=tuple(out['active']),
                jumps=tuple(out['jumps']), models=tuple(out['models']), iterations=iterations,
                compute_seconds=time.perf_counter() - start, **arrays)


def return_plan(previous: Plan, t_start: float, e0: np.ndarray, ed0: np.ndarray,
                w0: np.ndarray, constants: PlannerConstants) -> Plan:
    """
    Return the plan back to the reference from the state of ``previous`` at ``t_start``.

    The minimiser of the plan cost without any bound, from the deviation
    ``e0`` from the reference itself (its jumps included), its velocity
    ``ed0`` and acceleration ``w0`` (``(B, n)`` each): it joins the plan in
    force continuously and returns to ``yd``.  Mode ``fallback`` for every
    joint, no model, no jumps.  A few multiply-adds per cell (the
    unconstrained solutions are precomputed in ``constants``), so a control
    loop can compute it in its step when its planner is lost.
    """
    c = constants
    w = (e0[..., None] * c.free_e + ed0[..., None] * c.free_v + w0[..., None] * c.free_w)
    B, n = e0.shape
    N = c.n_cells
    e = np.empty((B, n, N + 1))
    ed = np.empty((B, n, N + 1))
    e[..., 0] = e0
    e[..., 1:] = e0[..., None] + ed0[..., None] * c.steps + w @ c.Ge.T
    ed[..., 0] = ed0
    ed[..., 1:] = ed0[..., None] + w @ c.Gv.T
    nan3 = np.full((B, n, N), np.nan)
    arrays = {'e': e, 'ed': ed, 'w': w, 'tau': nan3, 'demand': nan3.copy(),
              'mode': np.full((B, n), MODE_FALLBACK), 'model_error': np.full((B, n), np.nan),
              'inertia': np.full((B, n), np.nan), 'kind': np.full((B, n), MODEL_NONE),
              'rejected': np.zeros((B, n), dtype=bool), 'prior': np.array(previous.prior),
              'ever_active': np.array(previous.ever_active)}
    for arr in arrays.values():
        arr.flags.writeable = False
    return Plan(-1, float(t_start), previous.grid, c.edges,
                active=tuple((None,) * n for _ in range(B)),
                jumps=tuple(((),) * n for _ in range(B)), models=previous.models,
                iterations=0, compute_seconds=0.0, **arrays)
