"""
The feasible-reference planner of the anticipating law (pure functions).

A plan is a *deviation* ``e(t) = r(t) - yd(t)`` of the planned reference
``r`` from the desired one, per joint, piecewise quadratic on a grid of
cells of length ``Delta`` starting at the plan's start time ``t_s``: in cell
``j`` the deviation acceleration is the constant ``w_j`` and ``e``, ``e_dot``
are continuous.  With ``w`` the decision variables (one per cell)::

    e_j    = e_0 + j Delta e_dot_0 + sum_{i<j} Delta^2 (j - i - 1/2) w_i   (cell boundaries)
    e_dot_j = e_dot_0 + Delta sum_{i<j} w_i

Following ``r`` instead of ``yd`` needs, to first order, the torque
``D_i(t) + M_ii w_i(t)`` where ``D_i`` is the learned demand along ``yd``
(:mod:`.demand`) and ``M_ii`` the learned effective inertia.  The plan keeps
that torque inside the limits minus a margin wherever the demand model is
trusted, and minimises::

    J = Delta sum_j e_j^2 + rho_a Delta sum_j w_j^2 + rho_j / Delta sum_j (w_j - w_{j-1})^2
        + kappa_T (e_N^2 + T_T^2 e_dot_N^2)

(``w_{-1}`` is the current plan's ``w`` at ``t_s``, so a new plan joins the
old one smoothly).  The only constraints are bounds on each ``w_j``, so
every joint's plan is one strictly convex bound-constrained QP
(:mod:`.boxqp`).  Joints are planned independently: each plan trades only
that joint's own error.

Everything here is a pure function of a :class:`PlanRequest` (an immutable
snapshot the law takes at a defined step), so a plan computed inline and
one computed by a worker thread from the same request are identical.
"""

from dataclasses import dataclass, field
import math
import time
from typing import Optional, Tuple

import numpy as np

from .boxqp import solve_box_qp
from .demand import DemandModel, fit_demand, predict_demand
from ..errors import ConfigError
from ..reference import Reference

__all__ = ['PlannerSettings', 'PlannerConstants', 'PlanRequest', 'Plan', 'compute_plan',
           'MODE_REACTIVE', 'MODE_LEARNING', 'MODE_ACTIVE', 'MODE_FALLBACK', 'MODE_NAMES',
           'trust_distance', 'evaluate_plan', 'return_plan']

#: The reference has no period: the law is the reactive tracker.
MODE_REACTIVE = 0
#: Periodic reference, no credible demand model yet: reactive, collecting data.
MODE_LEARNING = 1
#: A credible demand model shapes the plan (anticipation active).
MODE_ACTIVE = 2
#: The model stopped being credible (lumped term not periodic with the
#: reference) or its plan needed too large a deviation: reactive again.
MODE_FALLBACK = 3
MODE_NAMES = {MODE_REACTIVE: 'reactive', MODE_LEARNING: 'learning', MODE_ACTIVE: 'active',
              MODE_FALLBACK: 'fallback'}


@dataclass(frozen=True)
class PlannerSettings:
    """
    Settings of the planner (the ``anticipation.*`` parameters).

    Times in s; ``margin`` and ``max_model_error`` are fractions of each
    joint's torque range ``effort_max - effort_min``.
    """

    grid: float = 0.01
    horizon: float = 0.8
    replan_period: float = 0.05
    install_delay: float = 0.02
    first_plan: float = 0.5
    min_data: float = 0.8
    memory_periods: float = 2.0
    max_memory: float = 20.0
    max_harmonics: int = 8
    lead: float = 0.3
    max_model_error: float = 0.03
    deadband: float = 3.0
    margin: float = 0.005
    max_deviation: float = 0.25
    accel_weight: float = 1e-8
    jerk_weight: float = 1e-9
    terminal_weight: float = 0.0
    terminal_time: float = 0.3
    inertia_weight: float = 1e-3
    extrapolate: bool = True
    learn_inertia: bool = True
    sub_samples: int = 5

    def __post_init__(self):
        positive = ('grid', 'horizon', 'replan_period', 'install_delay', 'lead',
                    'max_memory', 'memory_periods', 'max_deviation')
        for name in positive:
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ConfigError(f'anticipation.{name}: expected a finite value > 0, got {v}')
        non_negative = ('first_plan', 'min_data', 'max_model_error', 'deadband', 'margin',
                        'accel_weight', 'jerk_weight', 'terminal_weight',
                        'terminal_time', 'inertia_weight')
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
        if self.horizon < 2.0 * self.grid:
            raise ConfigError(f'anticipation.horizon: expected at least two cells of '
                              f'{self.grid} s, got {self.horizon} s')
        if self.accel_weight == 0.0 and self.jerk_weight == 0.0 and self.terminal_weight == 0.0:
            raise ConfigError('anticipation.accel_weight/jerk_weight/terminal_weight: expected '
                              'at least one > 0 (the plan QP must be strictly convex)')

    @property
    def cells(self) -> int:
        """Return the number of cells of a plan."""
        return int(round(self.horizon / self.grid))


class PlannerConstants:
    """
    Matrices of the plan QP that depend only on the settings (built once per law).

    Instances are treated as immutable after construction (their arrays are
    read-only), so one instance is shared by every request.
    """

    def __init__(self, settings: PlannerSettings):
        s = settings
        N = s.cells
        dl = s.grid
        j = np.arange(1, N + 1)[:, None]
        i = np.arange(N)[None, :]
        self.Ge = np.where(i < j, dl * dl * (j - i - 0.5), 0.0)    # e_j from w
        self.Gv = np.where(i < j, dl, 0.0)                         # e_dot_j from w
        steps = np.arange(1, N + 1) * dl
        Dm = np.eye(N) - np.eye(N, k=-1)
        T2 = s.terminal_time ** 2
        H = dl * self.Ge.T @ self.Ge + s.accel_weight * dl * np.eye(N) \
            + (s.jerk_weight / dl) * Dm.T @ Dm \
            + s.terminal_weight * (np.outer(self.Ge[-1], self.Ge[-1])
                                   + T2 * np.outer(self.Gv[-1], self.Gv[-1]))
        # f = e0 f_e + e_dot0 f_v + w_prev f_w
        self.f_e = dl * self.Ge.T @ np.ones(N) + s.terminal_weight * self.Ge[-1]
        self.f_v = dl * self.Ge.T @ steps + s.terminal_weight * (
            self.Ge[-1] * steps[-1] + T2 * self.Gv[-1])
        self.f_w = np.zeros(N)
        self.f_w[0] = -s.jerk_weight / dl
        self.H = 0.5 * (H + H.T)
        self.steps = steps
        self.n_cells = N
        # the unconstrained minimiser is linear in (e0, e_dot0, w_prev): its three columns,
        # for the return plan of a law that lost its planner (a few multiply-adds)
        self.free_e, self.free_v, self.free_w = (np.linalg.solve(self.H, -f)
                                                 for f in (self.f_e, self.f_v, self.f_w))
        for arr in (self.Ge, self.Gv, self.H, self.f_e, self.f_v, self.f_w, self.steps,
                    self.free_e, self.free_v, self.free_w):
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
    references: Tuple[Reference, ...]
    periods: Tuple[Optional[float], ...]
    mbar: np.ndarray             # (B, n) TDE inertia, kg m^2
    lower: np.ndarray            # (n,) torque limits, N m
    upper: np.ndarray
    settings: PlannerSettings
    constants: Optional[PlannerConstants] = field(compare=False, repr=False)
    previous: Optional['Plan'] = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class Plan:
    """
    A computed plan (arrays with a leading member axis ``B``).

    ``e``, ``ed`` hold the deviation and its velocity at the ``N + 1`` cell
    boundaries, ``w`` the deviation acceleration of the ``N`` cells; the plan
    is zero before ``t_start`` and after its last cell.
    """

    request_id: int
    t_start: float
    grid: float
    e: np.ndarray                # (B, n, N + 1), rad
    ed: np.ndarray               # (B, n, N + 1), rad/s
    w: np.ndarray                # (B, n, N), rad/s^2
    tau: np.ndarray              # (B, n, N) torque the plan expects (NaN: no model), N m
    demand: np.ndarray           # (B, n, N) predicted demand along yd at cell centres, N m
    mode: np.ndarray             # (B, n) MODE_* codes
    model_error: np.ndarray      # (B, n) validation RMS of the model in use, N m (NaN: none)
    inertia: np.ndarray          # (B, n) M_hat_ii in use, kg m^2 (NaN: none)
    rejected: np.ndarray         # (B, n) a plan needing more than max_deviation was dropped
    active: Tuple[Tuple[Optional[DemandModel], ...], ...]   # per member, per joint
    prior: np.ndarray            # (B, n, n) inertia prior for the next fit
    ever_active: np.ndarray      # (B, n) a credible model has been used since reset
    iterations: int              # QP linear solves
    compute_seconds: float       # wall time of compute_plan (informational only)

    def is_zero(self) -> bool:
        """Return True when the plan is exactly zero (the law then tracks ``yd``)."""
        return not (np.any(self.e) or np.any(self.ed) or np.any(self.w))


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


def evaluate_plan(plan: Plan, t: np.ndarray):
    """Return ``(e, ed, w)`` of ``plan`` at times ``t`` (``(K,)``): ``(B, n, K)`` each."""
    dl = plan.grid
    N = plan.w.shape[-1]
    j = np.floor((t - plan.t_start) / dl + 1e-9).astype(int)
    inside = (j >= 0) & (j < N)
    jj = np.clip(j, 0, N - 1)
    tau = t - plan.t_start - jj * dl
    w = plan.w[..., jj]
    e = plan.e[..., jj] + plan.ed[..., jj] * tau + 0.5 * w * tau * tau
    ed = plan.ed[..., jj] + w * tau
    return (np.where(inside, e, 0.0), np.where(inside, ed, 0.0), np.where(inside, w, 0.0))


def _unconstrained(c: PlannerConstants, f: np.ndarray) -> np.ndarray:
    return np.linalg.solve(c.H, -f)


def _member_plan(req: PlanRequest, b: int, out: dict) -> int:
    """Plan member ``b`` into the arrays of ``out``; return the QP iterations used."""
    s = req.settings
    c = req.constants
    assert c is not None, 'a plan request needs its PlannerConstants'
    N = c.n_cells
    dl = s.grid
    n = req.lower.size
    prev = req.previous
    period = req.periods[b]
    rng = req.upper - req.lower
    margin = s.margin * rng
    e0, ed0, w0 = req.e0[b], req.ed0[b], req.w0[b]
    mbar = req.mbar[b]
    ever = prev.ever_active[b].copy() if prev is not None else np.zeros(n, dtype=bool)
    prior = prev.prior[b] if prev is not None else np.diag(mbar)
    active: list = [None] * n
    mode = np.full(n, MODE_REACTIVE if period is None else MODE_LEARNING)
    tcell = req.t_start + (np.arange(N) + 0.5) * dl
    fresh: Optional[DemandModel] = None
    if period is not None and req.cell_t.size:
        window = min(s.memory_periods * period, s.max_memory)
        keep = req.cell_t >= req.cell_t[-1] - window
        t_cells = req.cell_t[keep]
        u_cells = req.cell_u[keep, b]
        a_cells = req.cell_acc[keep, b]
        if t_cells.size and t_cells[-1] - t_cells[0] >= s.min_data:
            if s.learn_inertia:
                fresh = fit_demand(t_cells, u_cells, a_cells, period,
                                   max_harmonics=s.max_harmonics, lead=s.lead,
                                   inertia_prior=prior, inertia_weight=s.inertia_weight)
            else:
                fixed = np.diag(mbar)
                fresh = fit_demand(t_cells, u_cells - a_cells @ fixed.T, np.zeros_like(a_cells),
                                   period, max_harmonics=s.max_harmonics, lead=s.lead,
                                   inertia_prior=np.zeros((n, n)), inertia_weight=0.0)
                fresh = DemandModel(fresh.coef.copy(), fresh.harmonics, fresh.validation_rms,
                                    fresh.period, fresh.t_end, fresh.t_start)
                fresh.coef[:, :n] = fixed
    sub = s.sub_samples
    t_fine = req.t_start + np.arange(N * sub + 1) * (dl / sub)
    ref = req.references[b]
    _, _, ydd_fine = ref.evaluate(t_fine)
    _, _, ydd_cell = ref.evaluate(tcell)
    iterations = 0
    new_prior = prior.copy()
    for i in range(n):
        model: Optional[DemandModel] = None
        if fresh is not None and period is not None:
            if _credible(fresh, i, mbar, rng, s, period):
                model = fresh
                new_prior[i] = fresh.inertia[i]
        lo_w = np.full(N, -np.inf)
        hi_w = np.full(N, np.inf)
        if model is not None and period is not None:
            d_fine = predict_demand(model, t_fine, ydd_fine, (i,))[:, i]
            d_cell = predict_demand(model, tcell, ydd_cell, (i,))[:, i]
            segs = d_fine[:N * sub].reshape(N, sub)
            d_max = np.maximum(segs.max(axis=1), d_fine[sub::sub])
            d_min = np.minimum(segs.min(axis=1), d_fine[sub::sub])
            trusted = trust_distance(tcell, model.t_start, model.t_end, period) <= s.lead
            plausible = np.all((d_cell[trusted] > req.lower[i] - rng[i])
                               & (d_cell[trusted] < req.upper[i] + rng[i]))
            if plausible:
                m_ii = float(model.inertia[i, i])
                band = s.deadband * float(model.validation_rms[i])
                hi_w = np.where(trusted, (req.upper[i] - margin[i] - (d_max - band)) / m_ii,
                                np.inf)
                lo_w = np.where(trusted, (req.lower[i] + margin[i] - (d_min + band)) / m_ii,
                                -np.inf)
                crossed = lo_w > hi_w
                if crossed.any():
                    mid = 0.5 * (lo_w[crossed] + hi_w[crossed])
                    lo_w[crossed] = mid
                    hi_w[crossed] = mid
                out['demand'][b, i] = d_cell
                out['inertia'][b, i] = m_ii
                out['model_error'][b, i] = model.validation_rms[i]
                mode[i] = MODE_ACTIVE
                active[i] = model
                ever[i] = True
            else:
                model = None
        if model is None and ever[i]:
            mode[i] = MODE_FALLBACK
        zero_ok = np.all(lo_w <= 0.0) and np.all(hi_w >= 0.0)
        if zero_ok and e0[i] == 0.0 and ed0[i] == 0.0 and w0[i] == 0.0:
            w = np.zeros(N)
        else:
            f = e0[i] * c.f_e + ed0[i] * c.f_v + w0[i] * c.f_w
            x0 = _warm_start(prev, b, i, req.t_start, N, dl)
            res = solve_box_qp(c.H, f, lo_w, hi_w, x0)
            iterations += res.iterations
            w = res.x
            e_path = e0[i] + c.steps * ed0[i] + c.Ge @ w
            if mode[i] == MODE_ACTIVE and np.max(np.abs(e_path)) > s.max_deviation:
                out['rejected'][b, i] = True
                mode[i] = MODE_FALLBACK
                active[i] = None
                out['demand'][b, i] = np.nan
                w = _unconstrained(c, f)
                iterations += 1
        out['w'][b, i] = w
        out['e'][b, i, 0] = e0[i]
        out['e'][b, i, 1:] = e0[i] + c.steps * ed0[i] + c.Ge @ w
        out['ed'][b, i, 0] = ed0[i]
        out['ed'][b, i, 1:] = ed0[i] + c.Gv @ w
        if mode[i] == MODE_ACTIVE:
            out['tau'][b, i] = out['demand'][b, i] + out['inertia'][b, i] * w
    out['mode'][b] = mode
    out['active'].append(tuple(active))
    out['prior'][b] = new_prior
    out['ever_active'][b] = ever
    return iterations


def _credible(model: DemandModel, i: int, mbar: np.ndarray, rng: np.ndarray,
              s: PlannerSettings, period: float) -> bool:
    """Return True when joint ``i`` of ``model`` may shape a plan."""
    if model.harmonics[i] < 0:
        return False
    if not s.extrapolate and model.t_end - model.t_start < period:
        return False
    return bool(model.validation_rms[i] <= s.max_model_error * rng[i]
                and model.inertia[i, i] >= 0.5 * mbar[i])


def _warm_start(prev: Optional[Plan], b: int, i: int, t_start: float, N: int,
                dl: float) -> Optional[np.ndarray]:
    if prev is None:
        return None
    t = t_start + (np.arange(N) + 0.5) * dl
    _, _, w = evaluate_plan(prev, t)
    return w[b, i]


def compute_plan(req: PlanRequest) -> Plan:
    """
    Compute the plan of a request (a pure function of the request's contents).

    For each member and joint: fit the demand model to the logged cells,
    decide whether it is credible (validation error, inertia, plausibility), bound the
    deviation acceleration where the model is trusted (within ``lead`` of
    logged phases), solve the QP, and drop a plan whose deviation would
    exceed ``max_deviation`` in favour of a return to the reference.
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
           'inertia': np.full((B, n), np.nan),
           'rejected': np.zeros((B, n), dtype=bool), 'active': [],
           'prior': np.zeros((B, n, n)), 'ever_active': np.zeros((B, n), dtype=bool)}
    iterations = 0
    for b in range(B):
        iterations += _member_plan(req, b, out)
    arrays = {k: v for k, v in out.items() if isinstance(v, np.ndarray)}
    for arr in arrays.values():
        arr.flags.writeable = False
    return Plan(req.request_id, req.t_start, req.settings.grid, active=tuple(out['active']),
                iterations=iterations, compute_seconds=time.perf_counter() - start, **arrays)


def return_plan(previous: Plan, t_start: float, e0: np.ndarray, ed0: np.ndarray,
                w0: np.ndarray, constants: PlannerConstants) -> Plan:
    """
    Return the plan back to the reference from the state of ``previous`` at ``t_start``.

    The minimiser of the plan cost without any bound (what a joint without a
    credible model gets), from the deviation ``e0``, its velocity ``ed0`` and
    acceleration ``w0`` (``(B, n)`` each): it joins the plan in force
    continuously and returns to ``yd``.  Mode ``fallback`` for every joint,
    no model.  A few multiply-adds per cell (the unconstrained solutions are
    precomputed in ``constants``), so a control loop can compute it in its
    step when its planner is lost.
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
              'inertia': np.full((B, n), np.nan), 'rejected': np.zeros((B, n), dtype=bool),
              'prior': np.array(previous.prior), 'ever_active': np.array(previous.ever_active)}
    for arr in arrays.values():
        arr.flags.writeable = False
    return Plan(-1, float(t_start), previous.grid, active=tuple((None,) * n for _ in range(B)),
                iterations=0, compute_seconds=0.0, **arrays)
