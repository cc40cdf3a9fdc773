"""
The runs behind ``docs/anticipation.md``, and the numbers kept of them.

:func:`run_study` runs, for a :class:`Settings`:

* every case of :data:`~tdectl_ros.analysis.anticipation.CASES` it names
  with law ``anticipating`` and each reactive law of ``Settings.reactive`` at
  the same gains, and the case's physical-limit bound
  (:mod:`tdectl_ros.bound`, the code of ``tdectl bound``) at the same ``L``
  and duration;
* the ablation of the law's parts on the paper case
  (:data:`~tdectl_ros.analysis.anticipation.ABLATIONS`);
* the Monte-Carlo study (:func:`~tdectl_ros.analysis.anticipation.monte_carlo`
  on the batch simulator) with the bound of every draw, solved by one
  :class:`~tdectl_ros.bound.BoundSolver` built once for the structure all
  cases and draws share.

Every RMSE, of a law or of a bound, is computed by
:func:`tdectl_ros.bound.summary.window_rmse` over the windows
:data:`~tdectl_ros.bound.summary.WINDOWS` (``whole``, ``from_2s``,
``from_4s``), except the Monte-Carlo laws', which
:func:`~tdectl_ros.analysis.anticipation.monte_carlo` computes on the same
samples.  The records hold numbers only (arrays, floats, flags and names), so
:func:`tdectl_ros.docgen.nanize` can blank them for the document's test.
"""

from dataclasses import dataclass, field, fields
import math
import os
from pathlib import Path
import platform
import time
from typing import Any, Callable, Dict, List, Mapping, Optional, Tuple

import numpy as np

from ..analysis.anticipation import (ABLATIONS, Case, case_runs, CASES, chattering,
                                     clipped_ideal_torque, CONFIG, demand_outside, DrawSpec,
                                     monte_carlo, MonteCarloResult, summarize_case)
from ..bound.summary import window_rmse, WINDOWS
from ..core import load_config
from ..core.build import build_disturbance, build_model
from ..core.config import Config
from ..core.laws import get_law
from ..core.planning.planner import MODE_ACTIVE
from ..core.simulate import Plant, SimResult
from ..machine import cpu_model

__all__ = ['Settings', 'LawRecord', 'BoundRecord', 'CaseRecord', 'CaseSeries',
           'MonteCarloRecord', 'RunInfo', 'Study', 'run_study', 'shooting_positions',
           'WINDOW_NAMES', 'LAW']

#: The law this document is about.
LAW = 'anticipating'

#: The RMSE windows, in the order of the tables.
WINDOW_NAMES: Tuple[str, ...] = tuple(w.name for w in WINDOWS)


def _case_names(pool) -> Tuple[str, ...]:
    return tuple(c.name for c in pool)


@dataclass(frozen=True)
class Settings:
    """
    What the study runs, and the targets its verdict checks.

    Attributes
    ----------
    quick : bool
        The short check run of :meth:`quick_settings`.
    duration : float
        Simulated time of every case, ablation and draw, and the bound's
        horizon, s.
    grid : float
        The bound's torque grid, s.
    cases, ablations : tuple of str
        Names of the cases and ablations to run (the paper case first).
    reactive : tuple of str
        The reactive laws compared with ``anticipating`` (``proposed`` last).
    figure_cases : tuple of str
        The cases drawn against their bound.
    draws, seed : int
        Monte-Carlo draws and their seed; ``draw_spec`` their distribution.
    jit : bool
        Compile the bound's derivatives (``SolverOptions.jit``).
    material_bound : float
        A draw whose joint-1 bound over ``t >= 2 s`` is below this (rad) has
        a feasible reference: no ratio to its bound is taken.
    bound_gap_max : float
        Largest verification gap (rad) for which the bound's numbers are those
        of the open-loop replay (:attr:`BoundResult.rmse`); above it, those of
        the optimiser's own trajectory (:func:`shooting_positions`).
    worse_tolerance : float
        "Worse than ``proposed``" means a ratio above ``1 + worse_tolerance``.
    target_after2, target_late : float
        Paper case, joint 1: RMSE targets over ``t >= 2 s`` and
        ``4 <= t < T`` as multiples of the bound.
    median_after2, worst_after2, median_late : float
        Every case, joint 1: targets of the median and the largest RMSE over
        ``t >= 2 s`` and of the median over ``4 <= t < T``, as multiples of
        each case's bound.
    hard_cases : tuple of str
        The cases where the previous version of the law stayed reactive for
        much of the run; on each, joint 1 over ``t >= 2 s`` must be
        ``hard_gain`` below ``proposed`` or within ``hard_bound`` times the
        bound.
    previous_mc_median : float
        The Monte-Carlo study's median joint-1 RMSE over ``t >= 2 s`` as a
        multiple of each draw's bound, over the draws where the limits cost
        tracking, of the previous version of the law on the same draws (seed
        0, 200 draws; ``docs/anticipation.md`` of commit 25da74a); the
        study's must be lower.
    helper_factor : float
        A case where the law is worse than ``proposed`` counts as one where the
        bound moves joint 2 to help joint 1 when the bound's joint-2 RMSE over
        ``t >= 2 s`` is at least this many times ``proposed``'s.
    joint2_max : float
        Paper case, joint 2: RMSE target, rad.
    chatter_max : float
        Paper case: chattering index target as a multiple of the clipped
        inverse-dynamics torque's.
    active_min : float
        A case counts as anticipated when the law is in mode active on
        joint 1 for at least this share of the time.
    excited_factor : float
        A draw violating Lemma 1 counts as excited by the plan when the law's
        joint-1 chattering index exceeds ``proposed``'s by this factor.

    """

    quick: bool = False
    duration: float = 10.0
    grid: float = 0.01
    cases: Tuple[str, ...] = _case_names(CASES)
    ablations: Tuple[str, ...] = _case_names(ABLATIONS)
    reactive: Tuple[str, ...] = ('tde_backstepping', 'tdc', 'proposed')
    figure_cases: Tuple[str, ...] = ('paper', 'w1.2', 'step')
    draws: int = 200
    seed: int = 0
    draw_spec: DrawSpec = field(default_factory=DrawSpec)
    jit: bool = False
    material_bound: float = 1e-3
    bound_gap_max: float = 1e-4
    worse_tolerance: float = 0.05
    target_after2: float = 1.6
    target_late: float = 1.3
    median_after2: float = 2.5
    worst_after2: float = 5.0
    median_late: float = 1.5
    hard_cases: Tuple[str, ...] = ('w1.2', 'w0.8', 'w1.1', 'dist_sec6', 'dist1.5',
                                   'incommensurate', 'step')
    hard_gain: float = 0.25
    hard_bound: float = 1.3
    previous_mc_median: float = 4.33
    helper_factor: float = 3.0
    joint2_max: float = 0.003
    chatter_max: float = 2.0
    active_min: float = 0.5
    excited_factor: float = 2.0

    def __post_init__(self):
        known = set(_case_names(CASES))
        for name in self.cases + self.figure_cases:
            if name not in known:
                raise ValueError(f'case: expected one of {sorted(known)}, got {name!r}')
        if not self.cases or self.cases[0] != 'paper':
            raise ValueError(f'cases: expected the paper case first, got {list(self.cases)}')
        if not set(self.figure_cases) <= set(self.cases):
            raise ValueError(f'figure_cases: expected cases of the study {list(self.cases)}, '
                             f'got {list(self.figure_cases)}')
        unknown = set(self.ablations) - set(_case_names(ABLATIONS))
        if unknown:
            raise ValueError(f'ablations: expected names of ABLATIONS, got {sorted(unknown)}')
        abl = {c.name: c for c in ABLATIONS}
        missing = {abl[a].bound_case or 'paper' for a in self.ablations} - set(self.cases)
        if missing:
            raise ValueError(f'ablations: their bound cases {sorted(missing)} must be cases of '
                             'the study')
        if not self.reactive or self.reactive[-1] != 'proposed':
            raise ValueError(f'reactive: expected proposed last, got {list(self.reactive)}')
        for law in self.reactive:
            get_law(law)
        if int(self.draws) < 1:
            raise ValueError(f'draws: expected at least 1, got {self.draws!r}')

    @classmethod
    def quick_settings(cls, draws: Optional[int] = None) -> 'Settings':
        """Return a short check run: 2.5 s, the paper case and a step, 3 draws."""
        return cls(quick=True, duration=2.5, cases=('paper', 'step'),
                   ablations=('full', 'no_first_period'), figure_cases=('paper', 'step'),
                   draws=3 if draws is None else int(draws))


@dataclass(frozen=True)
class LawRecord:
    """One law on one case: RMSE per window (``(n,)`` each), torque statistics."""

    law: str
    rmse: Mapping[str, np.ndarray]
    chattering: np.ndarray
    saturated: np.ndarray           # share of samples whose command was clipped
    within_limits: bool             # every applied torque within the limits


@dataclass(frozen=True)
class BoundRecord:
    """
    The physical-limit bound of one case (:class:`~tdectl_ros.bound.BoundResult` reduced).

    ``rmse`` per window is that of the open-loop replay of the optimal
    torques (``source`` ``'verified'``, what ``tdectl bound`` prints) unless
    the replay drifts from the optimiser's trajectory by more than
    :attr:`Settings.bound_gap_max` (``verification_gap``, rad); then it is that
    of the optimiser's trajectory (``source`` ``'shooting'``,
    :func:`shooting_positions`), whose whole-run RMSE must equal the
    optimiser's own (``optimiser_rmse``).
    """

    rmse: Mapping[str, np.ndarray]
    converged: bool
    status: str
    iterations: int
    solve_time: float
    on_limit: np.ndarray            # share of samples on a limit, (n,)
    verification_gap: float
    source: str
    optimiser_rmse: np.ndarray


@dataclass(frozen=True)
class CaseRecord:
    """
    One case (or one ablation of the paper case): its bound and every law.

    ``laws`` holds the reactive laws and ``anticipating``; the remaining
    fields describe the anticipating run (``active_share``: share of samples
    in mode active, per joint; plan times in ms; ``late_plans``: plans that
    missed their install step; ``first_plan``, ``first_active``: when a plan
    first moves the reference, and when a model is first credible on joint
    1; ``first_saturation``: when ``proposed``'s command is first clipped on
    joint 1) and the case (``lemma1_radius`` along the reference,
    ``demand_outside``: share of time the inverse-dynamics torque along the
    reference is outside the limits, ``ideal_chattering``: the chattering
    index of that torque clipped).
    """

    case: Case
    bound: BoundRecord
    laws: Mapping[str, LawRecord]
    ideal_chattering: np.ndarray
    active_share: np.ndarray
    plan_ms_mean: float
    plan_ms_max: float
    plans: int
    late_plans: int
    lemma1_radius: float
    demand_outside: np.ndarray
    seconds: float
    first_plan: float = math.nan          # first time a plan moves the reference, s
    first_saturation: float = math.nan    # first time proposed's command on joint 1 is clipped
    first_active: float = math.nan        # first time a model is credible on joint 1, s


@dataclass(frozen=True)
class CaseSeries:
    """Time series of a figure case: the anticipating law, ``proposed`` and the bound."""

    name: str
    t: np.ndarray
    yd: np.ndarray
    q: np.ndarray
    u: np.ndarray
    plan: np.ndarray                # r = yd + plan offset, rad
    tau_plan: np.ndarray            # torque the plan expects (NaN outside a plan), N m
    q_proposed: np.ndarray
    u_proposed: np.ndarray
    q_bound: np.ndarray
    u_bound: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True)
class MonteCarloRecord:
    """
    The Monte-Carlo draws: their parameters, both laws and the bound, per draw.

    Arrays are ``(D, n)`` unless said otherwise; ``law``, ``base`` (``proposed``)
    and ``bound`` map a window name to the per-draw RMSE.
    """

    duration: float
    seed: int
    masses: np.ndarray
    lengths: np.ndarray
    disturbance_scale: np.ndarray   # (D,)
    amplitude: np.ndarray           # sin (= cos) amplitude, rad
    omega: np.ndarray               # (D,) rad/s
    effort_min: np.ndarray
    effort_max: np.ndarray
    law: Mapping[str, np.ndarray]
    base: Mapping[str, np.ndarray]
    bound: Mapping[str, np.ndarray]
    bound_converged: np.ndarray     # (D,) bool
    bound_statuses: Tuple[str, ...]  # IPOPT's return status per draw
    bound_gap: np.ndarray           # (D,) verification gap, rad
    bound_shooting: np.ndarray      # (D,) bool: numbers of the optimiser's trajectory
    bound_optimiser_whole: np.ndarray   # the optimiser's own whole-run RMSE
    law_chattering: np.ndarray
    base_chattering: np.ndarray
    law_saturated: np.ndarray
    base_saturated: np.ndarray
    lemma1_radius: np.ndarray       # (D,)
    periodic: np.ndarray            # (D,) bool: the disturbance's periods divide the reference's
    demand_outside: np.ndarray
    sim_seconds: float
    bound_seconds: float

    @property
    def n_draws(self) -> int:
        """Return the number of draws."""
        return int(self.omega.shape[0])


@dataclass(frozen=True)
class RunInfo:
    """How the study was run: the command, where the time went and the machine."""

    command: str = 'tdectl anticipation'
    wall_time: float = math.nan
    figures: bool = True
    load: float = math.nan                  # 1-minute load average at the start
    cases_seconds: float = math.nan         # simulations of the cases and the ablation
    bound_build_seconds: float = math.nan
    case_bound_seconds: float = math.nan
    constr_viol_tol: float = math.nan       # IPOPT's largest state defect between intervals
    cpu: str = field(default_factory=cpu_model)
    cpu_count: int = field(default_factory=lambda: os.cpu_count() or 0)
    python: str = field(default_factory=platform.python_version)
    numpy: str = np.__version__
    casadi: str = ''
    system: str = field(default_factory=lambda: f'{platform.system()} {platform.release()}')


@dataclass(frozen=True)
class Study:
    """Everything the document reports."""

    settings: Settings
    base: Mapping[str, Any]         # anticipation.*, gains, L and limits of the paper case
    cases: Tuple[CaseRecord, ...]
    ablation: Tuple[CaseRecord, ...]
    series: Tuple[CaseSeries, ...]
    monte_carlo: MonteCarloRecord
    info: RunInfo = field(default_factory=RunInfo)

    def case(self, name: str) -> CaseRecord:
        """Return the record of case ``name``."""
        for c in self.cases:
            if c.case.name == name:
                return c
        raise KeyError(f'case: expected one of {[c.case.name for c in self.cases]}, '
                       f'got {name!r}')


# --------------------------------------------------------------------------- running


def _law_record(cfg: Config, res: SimResult) -> LawRecord:
    rmse = {k: v[0] for k, v in window_rmse(res.t, res.q, res.yd).items()}
    lim = cfg.torque_limits
    within = bool(np.all((res.u >= lim.lower_array) & (res.u <= lim.upper_array)))
    return LawRecord(res.law, rmse, chattering(res.t, res.u), np.mean(res.saturated, axis=0),
                     within)


def shooting_positions(cfg: Config, result) -> np.ndarray:
    """
    Return the positions ``(K, n)`` of the optimiser's own trajectory of a bound.

    Each grid interval is integrated from its shooting node
    (:attr:`BoundResult.x_nodes`) under its torque, by the core
    :class:`~tdectl_ros.core.simulate.Plant` as ``simulate`` steps it: the
    trajectory the optimiser's objective measures, with state defects between
    intervals at most IPOPT's ``constr_viol_tol``.  Unlike the open-loop replay
    from ``q0`` (:attr:`BoundResult.q`), it does not let those defects grow
    along a trajectory that is open-loop unstable.
    """
    L = result.control_period
    n = cfg.n_joints
    per = int(round(result.grid / L))
    plant = Plant(build_model(cfg), cfg.torque_limits, build_disturbance(cfg), L,
                  cfg.simulation.substeps)
    out = np.empty_like(result.q)
    for j in range(result.u_grid.shape[0]):
        q, qd = result.x_nodes[j, :n].copy(), result.x_nodes[j, n:].copy()
        for m in range(per):
            k = j * per + m
            out[k] = q
            q, qd = plant.step(k * L, q, qd, result.u[k])
    return out


def _bound_record(cfg: Config, result, gap_max: float) -> Tuple[BoundRecord, np.ndarray]:
    """Return the record of a bound and the positions its numbers are computed from."""
    gap = float(result.verification_gap)
    if gap <= gap_max:
        q, source = result.q, 'verified'
        rmse = {k: np.asarray(v, dtype=float) for k, v in result.rmse.items()}
    else:
        q, source = shooting_positions(cfg, result), 'shooting'
        rmse = {k: v[0] for k, v in window_rmse(result.t, q, result.yd).items()}
    return BoundRecord(rmse, bool(result.converged), result.status.return_status,
                       int(result.status.iterations), float(result.status.solve_time),
                       np.asarray(result.on_limit_fraction, dtype=float), gap, source,
                       np.asarray(result.optimiser_rmse, dtype=float)), q


def _series(name: str, runs, bound, q_bound: np.ndarray) -> CaseSeries:
    res, ref = runs.result, runs.reactive['proposed']
    d = res.diagnostics
    lim = runs.config.torque_limits
    return CaseSeries(name, res.t, res.yd, res.q, res.u, res.yd + d['plan_offset'],
                      d['tau_plan'], ref.q, ref.u, q_bound, bound.u, lim.lower_array.copy(),
                      lim.upper_array.copy())


def _first(t: np.ndarray, mask: np.ndarray) -> float:
    return float(t[int(np.argmax(mask))]) if mask.any() else math.nan


def _case_record(runs, bound: BoundRecord, seconds: float) -> CaseRecord:
    summary = summarize_case(runs)
    laws = {law: _law_record(runs.config, res) for law, res in runs.reactive.items()}
    laws[LAW] = _law_record(runs.config, runs.result)
    t = runs.result.t
    ideal = chattering(t, clipped_ideal_torque(runs.config, t))
    d = runs.result.diagnostics
    first_plan = _first(t, np.any(d['plan_offset'] != 0.0, axis=1))
    first_active = _first(t, d['anticipation_mode'][:, 0] == MODE_ACTIVE)
    first_sat = _first(t, runs.reactive['proposed'].saturated[:, 0])
    return CaseRecord(runs.case, bound, laws, ideal, summary.active_share,
                      summary.plan_ms_mean, summary.plan_ms_max, summary.plans, summary.late,
                      summary.lemma1_radius, demand_outside(runs.config, t), seconds,
                      first_plan, first_sat, first_active)


def _mc_record(mc: MonteCarloResult, bounds: List[BoundRecord], seconds: float
               ) -> MonteCarloRecord:
    cfgs = mc.configs
    names = {'from_2s': 'after2', 'from_4s': 'late', 'whole': 'all'}
    law = {w: getattr(mc, f'law_{names[w]}') for w in WINDOW_NAMES}
    base = {w: getattr(mc, f'base_{names[w]}') for w in WINDOW_NAMES}
    bound = {w: np.array([b.rmse[w] for b in bounds]) for w in WINDOW_NAMES}
    return MonteCarloRecord(
        mc.duration, mc.seed, np.array([c.plant.masses for c in cfgs]),
        np.array([c.plant.lengths for c in cfgs]),
        np.array([c.disturbance.scale for c in cfgs]),
        np.array([c.reference.sin_amplitude for c in cfgs]),
        np.array([c.reference.omega[0] for c in cfgs]),
        np.array([c.limits.effort_min for c in cfgs]),
        np.array([c.limits.effort_max for c in cfgs]), law, base, bound,
        np.array([b.converged for b in bounds]), tuple(b.status for b in bounds),
        np.array([b.verification_gap for b in bounds]),
        np.array([b.source == 'shooting' for b in bounds]),
        np.array([b.optimiser_rmse for b in bounds]), mc.law_chattering, mc.base_chattering,
        mc.law_saturated, mc.base_saturated, mc.lemma1_radius, mc.periodic,
        mc.demand_outside, mc.seconds, seconds)


def _base_values(cfg: Config) -> Dict[str, Any]:
    """Return ``anticipation.*`` and the tracker's gains of ``cfg`` (name -> value)."""
    out: Dict[str, Any] = {}
    for f in fields(cfg.anticipation):
        out[f'anticipation.{f.name}'] = getattr(cfg.anticipation, f.name)
    for name in ('mbar', 'k1', 'k2', 'p1', 'p2', 'j'):
        out[f'gains.{name}'] = tuple(getattr(cfg.gains, name))
    out['gains.kp'] = tuple(cfg.gains.kp)
    out['gains.kd'] = tuple(cfg.gains.kd)
    out['control_period'] = float(cfg.control_period)
    out['limits.effort_min'] = tuple(cfg.limits.effort_min)
    out['limits.effort_max'] = tuple(cfg.limits.effort_max)
    return out


def run_study(settings: Settings, *, log: Callable[[str], None] = lambda msg: None,
              base: Optional[Config] = None, bound_dir: Optional[Path] = None) -> Study:
    """
    Run everything :class:`Settings` asks for; return the :class:`Study`.

    ``base`` replaces ``config/anticipating.yaml`` (the paper case).  With
    ``bound_dir`` the bound summary of every case is written there as
    ``<case>.yaml`` (``tdectl simulate --bound`` reads it).  Needs
    CasADi (the bound): :class:`~tdectl_ros.bound.CasadiMissingError` is
    raised before anything runs when it is missing.
    """
    from ..bound._casadi import require_casadi
    from ..bound import BoundSolver, SolverOptions
    ca = require_casadi()
    s = settings
    cfg0 = load_config(CONFIG) if base is None else base
    T = float(s.duration)
    by_name = {c.name: c for c in CASES}
    abl_by_name = {c.name: c for c in ABLATIONS}

    log(f'building the bound solver (L = {cfg0.control_period * 1e3:g} ms, grid '
        f'{s.grid * 1e3:g} ms, T = {T:g} s{", jit" if s.jit else ""})')
    t_build = time.perf_counter()
    solver = BoundSolver.for_config(cfg0, grid=s.grid, duration=T,
                                    options=SolverOptions(jit=s.jit))
    build_seconds = time.perf_counter() - t_build

    cases: List[CaseRecord] = []
    series: List[CaseSeries] = []
    sim_seconds = bound_seconds = 0.0
    paper_bound = None
    for name in s.cases:
        case = by_name[name]
        t0 = time.perf_counter()
        runs = case_runs(case, base=cfg0, duration=T, laws=s.reactive)
        t1 = time.perf_counter()
        result = solver.solve(runs.config, config_path=f'{CONFIG.name}, case {name}')
        t2 = time.perf_counter()
        if bound_dir is not None:
            result.write_summary(Path(bound_dir) / f'{name}.yaml')
        sim_seconds += t1 - t0
        bound_seconds += t2 - t1
        bound, q_bound = _bound_record(runs.config, result, s.bound_gap_max)
        if name == 'paper':
            paper_bound = bound
        rec = _case_record(runs, bound, t2 - t0)
        cases.append(rec)
        if name in s.figure_cases:
            series.append(_series(name, runs, result, q_bound))
        b = bound.rmse['from_2s']
        a = rec.laws[LAW].rmse['from_2s']
        log(f'case {name}: bound t >= 2 s {b[0]:.4f}, {b[1]:.4f} rad '
            f'({bound.status}); anticipating {a[0]:.4f}, {a[1]:.4f} rad '
            f'({t1 - t0:.1f} s runs, {t2 - t1:.1f} s bound)')

    ablation: List[CaseRecord] = []
    bounds_by_case = {c.case.name: c.bound for c in cases}
    for name in s.ablations:
        t0 = time.perf_counter()
        abl = abl_by_name[name]
        runs = case_runs(abl, base=cfg0, duration=T, laws=('proposed',))
        assert paper_bound is not None     # Settings: the paper case is always first
        ablation.append(_case_record(runs, bounds_by_case[abl.bound_case or 'paper'],
                                     time.perf_counter() - t0))
        sim_seconds += time.perf_counter() - t0
        log(f'ablation {name}: {time.perf_counter() - t0:.1f} s')

    log(f'Monte Carlo: {s.draws} draws of {T:g} s on the batch simulator')
    mc = monte_carlo(s.draws, s.seed, duration=T, base=cfg0, spec=s.draw_spec)
    log(f'Monte Carlo: both laws in {mc.seconds:.0f} s; now the bound of every draw')
    t0 = time.perf_counter()
    bounds = []
    for i, c in enumerate(mc.configs):
        bounds.append(_bound_record(c, solver.solve(c), s.bound_gap_max)[0])
        if (i + 1) % 10 == 0 or i + 1 == len(mc.configs):
            log(f'  bound {i + 1}/{len(mc.configs)} ({time.perf_counter() - t0:.0f} s)')
    mc_rec = _mc_record(mc, bounds, time.perf_counter() - t0)
    info = RunInfo(cases_seconds=sim_seconds, bound_build_seconds=build_seconds,
                   case_bound_seconds=bound_seconds, casadi=str(ca.__version__),
                   constr_viol_tol=float(solver.options.constr_viol_tol))
    return Study(s, _base_values(cfg0), tuple(cases), tuple(ablation), tuple(series), mc_rec,
                 info)
