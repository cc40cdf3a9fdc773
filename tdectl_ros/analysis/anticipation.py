"""
Evaluation of law ``anticipating`` against the reactive ``proposed`` law.

Runs a list of cases (the configuration it was designed on, and cases it was
not tuned on: other amplitudes, frequencies, limits, disturbances whose
periods the reference does not share, non-periodic references, a heavier
plant), each with both laws at the same gains, and prints one table: RMSE per
joint over ``t >= 2 s``, over ``4 <= t < T`` and over the whole run, the
ratio to ``proposed``, the chattering index, whether every applied torque
stayed within the limits, the share of time the anticipation was active and
the planner's time per plan.

``python -m tdectl_ros.analysis.anticipation [--cases NAME ...] [--duration S]``

``tdectl anticipation`` (:mod:`tdectl_ros.anticipation_doc`) builds
``docs/anticipation.md`` from these building blocks (:func:`case_runs`,
:data:`CASES`, :data:`ABLATIONS`, :func:`monte_carlo`), with the
optimal-control bound of every case and draw.
"""

import argparse
from dataclasses import dataclass
import math
from pathlib import Path
import sys
import time
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..core import load_config
from ..core.build import build_controller, build_disturbance, build_model, build_reference
from ..core.config import Config
from ..core.controller import PlannerStats
from ..core.planning.planner import MODE_ACTIVE
from ..core.simulate import SimResult, simulate, simulate_batch
from ..core.stability import check_lemma1

__all__ = ['Case', 'CASES', 'ABLATIONS', 'ROLES', 'CaseResult', 'CaseRuns', 'case_runs',
           'summarize_case', 'evaluate_case', 'ideal_torque', 'clipped_ideal_torque',
           'demand_outside', 'chattering', 'window_rmse', 'format_results', 'DrawSpec', 'draws',
           'MonteCarloResult', 'monte_carlo', 'format_monte_carlo', 'main']

PI = math.pi
CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'anticipating.yaml'


#: How a case relates to the law's design: ``tuned`` (its settings were chosen on it),
#: ``design`` (looked at while designing the law's method and choosing its settings),
#: ``untuned`` (evaluated only), ``fresh`` (added and run once after the design was frozen).
ROLES = ('tuned', 'design', 'untuned', 'fresh')


@dataclass(frozen=True)
class Case:
    """
    One evaluation case: overrides of ``config/anticipating.yaml``.

    ``bound_case`` names the case whose bound an ablation is measured against
    (its own name for a case).
    """

    name: str
    description: str
    overrides: Mapping[str, object]
    role: str = 'design'
    bound_case: str = ''


def _amp(scale: float) -> Dict[str, object]:
    return {'reference.sin_amplitude': [0.4 * scale, 0.6 * scale],
            'reference.cos_amplitude': [0.4 * scale, 0.6 * scale]}


#: The cases (see :data:`ROLES`).  Every case before the fresh ones was looked at while
#: the method was designed.
CASES: Sequence[Case] = (
    Case('paper', 'paper case 1 (config/anticipating.yaml)', {}, 'tuned'),
    Case('amp0.8', 'reference amplitude x 0.8', _amp(0.8)),
    Case('amp1.2', 'reference amplitude x 1.2', _amp(1.2)),
    Case('offset', 'reference offset (+0.3, -0.2) rad',
         {'reference.offset': [0.3, -0.2], 'simulation.q0': [0.85, 0.35]}),
    Case('w1.2', 'reference at 1.2 pi rad/s (disturbance periods not shared)',
         {'reference.omega': [1.2 * PI, 1.2 * PI]}),
    Case('w0.8', 'reference at 0.8 pi rad/s (disturbance periods not shared)',
         {'reference.omega': [0.8 * PI, 0.8 * PI]}),
    Case('w0.5', 'reference at 0.5 pi rad/s, amplitude x 1.5 (P = 4 s)',
         {'reference.omega': [0.5 * PI, 0.5 * PI], **_amp(1.5)}),
    Case('j2at2pi', 'joint 2 at 2 pi rad/s (P = 2 s)',
         {'reference.omega': [PI, 2.0 * PI], 'reference.sin_amplitude': [0.4, 0.3],
          'reference.cos_amplitude': [0.4, 0.3]}),
    Case('lim14', 'upper limits 14 N m', {'limits.effort_max': [14.0, 14.0]}),
    Case('lim17', 'limits +-17 N m',
         {'limits.effort_max': [17.0, 17.0], 'limits.effort_min': [-17.0, -17.0]}),
    Case('dist_sec6', 'disturbance of Sec. 6, 3 sin(2 t + 0.785) (period pi s, not shared)',
         {'disturbance.type': 'paper_experiment'}),
    Case('dist0', 'no disturbance', {'disturbance.type': 'none'}),
    Case('dist0.5', 'disturbance x 0.5', {'disturbance.scale': 0.5}),
    Case('dist1.5', 'disturbance x 1.5', {'disturbance.scale': 1.5}),
    Case('mass1.2', 'plant masses x 1.2 (same gains)', {'plant.masses': [2.4, 1.02]}),
    Case('incommensurate', 'joint 2 at sqrt(2) pi rad/s (no period)',
         {'reference.omega': [PI, math.sqrt(2.0) * PI]}),
    Case('step', 'step reference 0.3 -> 0.8, 0.6 -> 0.1 rad at 1 s (no period)',
         {'reference.type': 'step', 'reference.offset': [0.3, 0.6],
          'reference.step_height': [0.5, -0.5], 'reference.step_time': 1.0,
          'simulation.q0': [0.3, 0.6]}),
    Case('w1.1', 'reference at 1.1 pi rad/s (disturbance periods not shared)',
         {'reference.omega': [1.1 * PI, 1.1 * PI]}),
    Case('w0.5a', 'reference at 0.5 pi rad/s (P = 4 s, disturbance periods divide it)',
         {'reference.omega': [0.5 * PI, 0.5 * PI]}),
    Case('lim_asym', 'limits [-13, 17] and [-12, 12] N m',
         {'limits.effort_min': [-13.0, -12.0], 'limits.effort_max': [17.0, 12.0]}),
    Case('mass0.8', 'plant masses x 0.8 (same gains)', {'plant.masses': [1.6, 0.68]}),
    Case('len1.1', 'link lengths x 1.1 (same gains)', {'plant.lengths': [0.418, 0.341]}),
    Case('dist_printed', 'disturbance as printed (4 sin(3 pi) = 0)',
         {'disturbance.type': 'paper_simulation_as_printed'}),
    Case('j2const', 'joint 2 held at 0.5 rad',
         {'reference.offset': [0.0, 0.5], 'reference.sin_amplitude': [0.4, 0.0],
          'reference.cos_amplitude': [0.4, 0.0], 'simulation.q0': [0.55, 0.5]}),
    Case('amp1.1_dist0.8', 'amplitude x 1.1, disturbance x 0.8',
         {**_amp(1.1), 'disturbance.scale': 0.8}),
    # Added after the design was frozen, run once (non-periodic references and
    # disturbances with periods of their own):
    Case('incomm_sec6', 'joints at 0.9 pi and sqrt(3) pi rad/s, disturbance of Sec. 6 x 1.5',
         {'reference.omega': [0.9 * PI, math.sqrt(3.0) * PI],
          'disturbance.type': 'paper_experiment', 'disturbance.scale': 1.5}, 'fresh'),
    Case('step_sec6', 'step 0.2 -> 0.7, 0.5 -> 0.2 rad at 1.5 s, disturbance of Sec. 6 x 3',
         {'reference.type': 'step', 'reference.offset': [0.2, 0.5],
          'reference.step_height': [0.5, -0.3], 'reference.step_time': 1.5,
          'simulation.q0': [0.2, 0.5], 'disturbance.type': 'paper_experiment',
          'disturbance.scale': 3.0}, 'fresh'),
    Case('w1.3_dist1.2', 'reference at 1.3 pi rad/s, disturbance x 1.2 (periods not shared)',
         {'reference.omega': [1.3 * PI, 1.3 * PI], 'disturbance.scale': 1.2}, 'fresh'),
    Case('incomm_offset', 'joint 1 at e rad/s, joint 2 at pi rad/s, offset (0.2, -0.1) rad',
         {'reference.omega': [math.e, PI], 'reference.offset': [0.2, -0.1],
          'simulation.q0': [0.6, 0.5]}, 'fresh'),
    Case('const_dist1.3', 'constant reference (0.5, 0.3) rad held against the disturbance x 1.3',
         {'reference.type': 'constant', 'reference.offset': [0.5, 0.3],
          'simulation.q0': [0.5, 0.3], 'disturbance.scale': 1.3}, 'fresh'),
    Case('lim13_w0.9_sec6', 'limits [-14, 13] N m, reference at 0.9 pi rad/s, disturbance of '
         'Sec. 6', {'limits.effort_min': [-14.0, -14.0], 'limits.effort_max': [13.0, 13.0],
                    'reference.omega': [0.9 * PI, 0.9 * PI],
                    'disturbance.type': 'paper_experiment'}, 'fresh'),
)

_W12 = {'reference.omega': [1.2 * PI, 1.2 * PI]}

#: Ablations of the law's parts on the paper case and on w1.2 (a disturbance whose periods
#: the reference does not share), overrides of anticipation.* on top of the case's.
ABLATIONS: Sequence[Case] = (
    Case('full', 'the law as configured', {}),
    Case('state_off', 'state model off: regression on the accelerations (and time terms)',
         {'anticipation.state_model': False}),
    Case('time_off', 'time model off: no disturbance frequencies identified',
         {'anticipation.max_frequencies': 0}),
    Case('todays_model', "today's demand model only: accelerations and a Fourier series in P",
         {'anticipation.state_model': False, 'anticipation.max_frequencies': 0}),
    Case('no_fourier', 'the state-and-time model alone (no Fourier model in P)',
         {'anticipation.fourier_model': False}),
    Case('no_coupling', 'no coupling bounds between the joints', {'anticipation.coupling': False}),
    Case('no_first_period', 'no plan before a whole period is logged',
         {'anticipation.extrapolate': False}),
    Case('inertia_mbar', 'inertia not learned: the planner uses Mbar',
         {'anticipation.learn_inertia': False}),
    Case('no_deadband', 'plan acts on every predicted violation', {'anticipation.deadband': 0.0}),
    Case('no_return_cap', 'returns without a model not capped',
         {'anticipation.return_torque': 0.0}),
    Case('w1.2/full', 'w1.2: the law as configured', _W12, bound_case='w1.2'),
    Case('w1.2/state_off', 'w1.2: state model off',
         {**_W12, 'anticipation.state_model': False}, bound_case='w1.2'),
    Case('w1.2/time_off', 'w1.2: time model off',
         {**_W12, 'anticipation.max_frequencies': 0}, bound_case='w1.2'),
    Case('w1.2/todays_model', "w1.2: today's demand model only",
         {**_W12, 'anticipation.state_model': False, 'anticipation.max_frequencies': 0},
         bound_case='w1.2'),
)


@dataclass(frozen=True)
class CaseResult:
    """Numbers of one case (per-joint arrays ``(n,)``)."""

    case: Case
    rmse_after2: np.ndarray
    rmse_late: np.ndarray
    rmse_all: np.ndarray
    base_after2: np.ndarray
    base_late: np.ndarray
    base_all: np.ndarray
    chattering: np.ndarray
    base_chattering: np.ndarray
    ideal_chattering: np.ndarray
    within_limits: bool
    active_share: np.ndarray
    plan_ms_mean: float
    plan_ms_max: float
    plans: int
    late: int
    seconds: float
    lemma1_radius: float

    @property
    def worst_ratio(self) -> float:
        """Return the largest RMSE ratio to ``proposed`` (any joint, ``t >= 2 s`` or all)."""
        r = np.concatenate([self.rmse_after2 / self.base_after2, self.rmse_all / self.base_all])
        return float(np.max(r))


def window_rmse(result: SimResult, t0: float, t1: float = math.inf) -> np.ndarray:
    """Return the RMSE per joint over ``t0 <= t < t1`` (rad; NaN for an empty window)."""
    m = (result.t >= t0 - 1e-9) & (result.t < t1 - 1e-9)
    if not m.any():
        return np.full(result.q.shape[1:], np.nan)
    return np.sqrt(np.mean(result.error[m] ** 2, axis=0))


def ideal_torque(cfg: Config, t: np.ndarray) -> np.ndarray:
    """
    Return ``M(yd) yd_ddot + C yd_dot + G + F - d`` along the reference (N m, unclipped).

    Evaluation only (it uses the plant model); the law never sees it.
    """
    model = build_model(cfg)
    yd, yd_dot, yd_ddot = build_reference(cfg).evaluate(t)
    return model.inverse_dynamics(yd, yd_dot, yd_ddot, build_disturbance(cfg)(t))


def clipped_ideal_torque(cfg: Config, t: np.ndarray) -> np.ndarray:
    """
    Return ``clip(M(yd) yd_ddot + C yd_dot + G + F - d)`` along the reference (N m).

    Evaluation only (it uses the plant model); the law never sees it.
    """
    lim = cfg.torque_limits
    return np.clip(ideal_torque(cfg, t), lim.lower_array, lim.upper_array)


def demand_outside(cfg: Config, t: np.ndarray) -> np.ndarray:
    """Return the share of ``t`` at which :func:`ideal_torque` is outside the limits, ``(n,)``."""
    u = ideal_torque(cfg, t)
    lim = cfg.torque_limits
    return np.mean((u > lim.upper_array) | (u < lim.lower_array), axis=0)


def chattering(t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Return the total variation of ``u`` per second (N m/s) along axis 0."""
    return np.abs(np.diff(u, axis=0)).sum(axis=0) / (t[-1] - t[0])


@dataclass(frozen=True)
class CaseRuns:
    """
    The closed loops of one case: ``anticipating`` and reactive laws at the same gains.

    ``reactive`` maps each law name (``proposed`` always among them) to its run;
    ``stats`` are the anticipating law's plan hand-over counters, ``seconds``
    the wall time of its run.
    """

    case: Case
    config: Config
    result: SimResult
    reactive: Mapping[str, SimResult]
    stats: PlannerStats
    seconds: float
    duration: float


def case_runs(case: Case, *, base: Optional[Config] = None, duration: Optional[float] = None,
              laws: Sequence[str] = ('proposed',)) -> CaseRuns:
    """Run ``case`` with ``anticipating`` and each law of ``laws`` (``proposed`` is added)."""
    cfg = (load_config(CONFIG) if base is None else base).with_params(dict(case.overrides))
    T = cfg.simulation.duration if duration is None else float(duration)
    start = time.perf_counter()
    ctrl = build_controller(cfg)
    res = simulate(cfg, duration=T, controller=ctrl)
    seconds = time.perf_counter() - start
    names = tuple(dict.fromkeys(('proposed',) + tuple(laws)))
    reactive = {law: simulate(cfg.with_params({'law': law}), duration=T) for law in names}
    return CaseRuns(case, cfg, res, reactive, ctrl.stats,  # type: ignore[attr-defined]
                    seconds, T)


def summarize_case(runs: CaseRuns) -> CaseResult:
    """Reduce :class:`CaseRuns` to the numbers of :class:`CaseResult` (against ``proposed``)."""
    cfg, res, ref, stats = runs.config, runs.result, runs.reactive['proposed'], runs.stats
    T = runs.duration
    lim = cfg.torque_limits
    within = bool(np.all((res.u >= lim.lower_array) & (res.u <= lim.upper_array)))
    yd = build_reference(cfg).evaluate(res.t)[0]
    radius = check_lemma1(build_model(cfg), cfg.gains.mbar, yd).max_spectral_radius
    mode = res.diagnostics['anticipation_mode']
    n_plans = max(stats.installed, 1)
    return CaseResult(
        runs.case, window_rmse(res, 2.0), window_rmse(res, 4.0, T), window_rmse(res, 0.0),
        window_rmse(ref, 2.0), window_rmse(ref, 4.0, T), window_rmse(ref, 0.0),
        chattering(res.t, res.u), chattering(ref.t, ref.u),
        chattering(res.t, clipped_ideal_torque(cfg, res.t)), within,
        np.mean(mode == MODE_ACTIVE, axis=0), 1e3 * stats.seconds_total / n_plans,
        1e3 * stats.seconds_max, stats.installed, stats.late, runs.seconds, radius)


def evaluate_case(case: Case, *, base: Optional[Config] = None,
                  duration: Optional[float] = None) -> CaseResult:
    """Run ``case`` with ``anticipating`` and ``proposed`` and collect the numbers."""
    return summarize_case(case_runs(case, base=base, duration=duration))


@dataclass(frozen=True)
class MonteCarloResult:
    """
    Per-draw numbers of :func:`monte_carlo` (arrays over the draws).

    ``rmse_*`` are ``(D, n)``: ``anticipating`` (``law``) and ``proposed``
    (``base``) over ``t >= 2 s`` (``after2``), ``4 <= t < T`` (``late``, NaN
    when ``T <= 4 s``) and the whole run (``all``); ``*_chattering`` the
    total variation of the applied torque per second, ``*_saturated`` the
    share of samples whose commanded torque was clipped, ``demand_outside``
    the share of time the inverse-dynamics torque along the reference is
    outside the limits (evaluation only: it uses the plant model).
    """

    configs: List[Config]
    law_after2: np.ndarray
    base_after2: np.ndarray
    law_all: np.ndarray
    base_all: np.ndarray
    lemma1_radius: np.ndarray      # (D,) max spectral radius of I - M^-1 Mbar along yd
    periodic: np.ndarray           # (D,) the disturbance's periods divide the reference's
    seconds: float
    law_late: np.ndarray
    base_late: np.ndarray
    law_chattering: np.ndarray
    base_chattering: np.ndarray
    law_saturated: np.ndarray
    base_saturated: np.ndarray
    demand_outside: np.ndarray
    duration: float
    seed: int


@dataclass(frozen=True)
class DrawSpec:
    """
    The distribution of the Monte-Carlo draws (:func:`draws`), relative to the base case.

    Each mass and each link length is multiplied by its own ``U(*mass_scale)``
    (``U(*length_scale)``), the disturbance scale is ``U(*disturbance_scale)``,
    both reference amplitudes of every joint are multiplied by one
    ``U(*amplitude_scale)``; with probability ``base_frequency_share`` the
    reference keeps the base frequency (the disturbance's periods then divide
    its period), otherwise its frequency is multiplied by
    ``U(*frequency_scale)``; the upper torque limit of every joint is one of
    ``effort_max`` (the lower limits are the base case's).
    """

    mass_scale: Tuple[float, float] = (0.8, 1.2)
    length_scale: Tuple[float, float] = (0.8, 1.2)
    disturbance_scale: Tuple[float, float] = (0.0, 1.5)
    amplitude_scale: Tuple[float, float] = (0.8, 1.2)
    base_frequency_share: float = 0.5
    frequency_scale: Tuple[float, float] = (0.8, 1.2)
    effort_max: Tuple[float, ...] = (14.0, 15.0, 16.0)


def draws(n_draws: int, seed: int, base: Config, spec: DrawSpec = DrawSpec()) -> List[Config]:
    """Draw ``n_draws`` variations of ``base`` from ``spec`` (the same seed, the same draws)."""
    rng = np.random.default_rng(seed)
    masses = np.asarray(base.plant.masses, dtype=float)
    lengths = np.asarray(base.plant.lengths, dtype=float)
    sin_a = np.asarray(base.reference.sin_amplitude, dtype=float)
    cos_a = np.asarray(base.reference.cos_amplitude, dtype=float)
    omega = np.asarray(base.reference.omega, dtype=float)
    n = base.n_joints
    out = []
    for _ in range(n_draws):
        a = rng.uniform(*spec.amplitude_scale)
        w = 1.0 if rng.random() < spec.base_frequency_share \
            else rng.uniform(*spec.frequency_scale)
        hi = float(rng.choice(spec.effort_max))
        out.append(base.with_params({
            'plant.masses': [float(v) for v in masses * rng.uniform(*spec.mass_scale, n)],
            'plant.lengths': [float(v) for v in lengths * rng.uniform(*spec.length_scale, n)],
            'disturbance.scale': float(rng.uniform(*spec.disturbance_scale)),
            'reference.sin_amplitude': [float(v) for v in sin_a * a],
            'reference.cos_amplitude': [float(v) for v in cos_a * a],
            'reference.omega': [float(v) for v in omega * w],
            'limits.effort_max': [hi] * n}))
    return out


def monte_carlo(n_draws: int = 200, seed: int = 0, *, duration: Optional[float] = None,
                base: Optional[Config] = None, spec: DrawSpec = DrawSpec()) -> MonteCarloResult:
    """
    Run both laws on ``n_draws`` random variations of the paper case (batch simulator).

    The draws (:func:`draws`) are grouped by their limits, which a batch must
    share; everything else varies within a batch.
    """
    cfg0 = load_config(CONFIG) if base is None else base
    configs = draws(n_draws, seed, cfg0, spec)
    T = cfg0.simulation.duration if duration is None else float(duration)
    start = time.perf_counter()
    D, n = len(configs), cfg0.n_joints
    keys = [f'{who}_{what}' for who in ('law', 'base')
            for what in ('after2', 'late', 'all', 'chattering', 'saturated')]
    arrays = {k: np.full((D, n), np.nan) for k in keys}
    groups: Dict[tuple, List[int]] = {}
    for i, c in enumerate(configs):
        groups.setdefault(c.limits.effort_max, []).append(i)
    for idx in groups.values():
        members = [configs[i] for i in idx]
        law = simulate_batch(members, duration=T)
        ref = simulate_batch([c.with_params({'law': 'proposed'}) for c in members],
                             duration=T)
        for res, who in ((law, 'law'), (ref, 'base')):
            e = res.error
            after2 = res.t >= 2.0 - 1e-9
            late = (res.t >= 4.0 - 1e-9) & (res.t < T - 1e-9)
            arrays[f'{who}_after2'][idx] = np.sqrt(np.mean(e[after2] ** 2, axis=0))
            if late.any():
                arrays[f'{who}_late'][idx] = np.sqrt(np.mean(e[late] ** 2, axis=0))
            arrays[f'{who}_all'][idx] = np.sqrt(np.mean(e ** 2, axis=0))
            arrays[f'{who}_chattering'][idx] = chattering(res.t, res.u)
            arrays[f'{who}_saturated'][idx] = np.mean(res.saturated, axis=0)
    radius = np.array([
        check_lemma1(build_model(c), c.gains.mbar,
                     build_reference(c).evaluate(np.arange(0.0, 4.0, 2e-3))[0]).max_spectral_radius
        for c in configs])
    periodic = np.array([c.reference.omega == cfg0.reference.omega for c in configs])
    t_demand = np.arange(0.0, T, cfg0.control_period)
    outside = np.array([demand_outside(c, t_demand) for c in configs]).reshape(D, n)
    a = arrays
    return MonteCarloResult(configs, a['law_after2'], a['base_after2'], a['law_all'],
                            a['base_all'], radius, periodic, time.perf_counter() - start,
                            a['law_late'], a['base_late'], a['law_chattering'],
                            a['base_chattering'], a['law_saturated'], a['base_saturated'],
                            outside, T, seed)


def format_monte_carlo(mc: MonteCarloResult) -> str:
    """Return the RMSE ratios to ``proposed`` by group of draws, as a markdown table."""
    lines = ['| draws | n | window | joint 1 ratio: p10, median, p90, max | joint 2 ratio: '
             'median, max | draws > 1.05 on a joint |', '|---|---|---|---|---|---|']
    ok = mc.lemma1_radius < 1.0
    groups = (('all', np.ones_like(ok)), ('Lemma 1 holds, disturbance periodic', ok & mc.periodic),
              ('Lemma 1 holds, disturbance not periodic', ok & ~mc.periodic),
              ('Lemma 1 violated', ~ok))
    for label, sel in groups:
        if not sel.any():
            continue
        for window, law, base in (('t >= 2 s', mc.law_after2, mc.base_after2),
                                  ('whole run', mc.law_all, mc.base_all)):
            r = law[sel] / base[sel]
            q = np.percentile(r[:, 0], [10, 50, 90])
            lines.append(f'| {label} | {int(sel.sum())} | {window} | {q[0]:.3f}, {q[1]:.3f}, '
                         f'{q[2]:.3f}, {r[:, 0].max():.3f} | {np.median(r[:, 1]):.3f}, '
                         f'{r[:, 1].max():.3f} | {int((r.max(axis=1) > 1.05).sum())} |')
    return '\n'.join(lines)


def _pair(a: np.ndarray, fmt: str = '.4f') -> str:
    return ', '.join(format(float(v), fmt) for v in a)


def format_results(results: Sequence[CaseResult]) -> str:
    """Return the results as a markdown table."""
    head = ('| case | RMSE t >= 2 s [rad] | reactive | ratio | RMSE 4 <= t < T | reactive | '
            'RMSE all | reactive | ratio | chattering [N m/s] | clipped ideal | in limits | '
            'active | plan ms (mean, max) | late | Lemma 1 rho |')
    lines = [head, '|' + '---|' * 16]
    for r in results:
        lines.append(
            f'| {r.case.name} ({r.case.role}) | {_pair(r.rmse_after2)} | '
            f'{_pair(r.base_after2)} | {_pair(r.rmse_after2 / r.base_after2, ".3f")} | '
            f'{_pair(r.rmse_late)} | {_pair(r.base_late)} | {_pair(r.rmse_all)} | '
            f'{_pair(r.base_all)} | {_pair(r.rmse_all / r.base_all, ".3f")} | '
            f'{_pair(r.chattering, ".0f")} | {_pair(r.ideal_chattering, ".0f")} | '
            f'{"yes" if r.within_limits else "NO"} | {_pair(r.active_share, ".2f")} | '
            f'{r.plan_ms_mean:.1f}, {r.plan_ms_max:.1f} | {r.late} | {r.lemma1_radius:.2f} |')
    return '\n'.join(lines)


def main(argv: Optional[List[str]] = None) -> int:
    """Print the evaluation table (and the ablation with ``--ablation``)."""
    parser = argparse.ArgumentParser(prog='python -m tdectl_ros.analysis.anticipation',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--cases', nargs='*', help='case names (default: all)')
    parser.add_argument('--duration', type=float, help='simulated time, s (default: 10)')
    parser.add_argument('--ablation', action='store_true',
                        help='run the ablation of the law on the paper case instead')
    parser.add_argument('--monte-carlo', type=int, metavar='N',
                        help='run N random draws on the batch simulator instead')
    parser.add_argument('--seed', type=int, default=0, help='seed of the draws (default 0)')
    args = parser.parse_args(argv)
    if args.monte_carlo:
        mc = monte_carlo(args.monte_carlo, args.seed, duration=args.duration)
        print(format_monte_carlo(mc))
        print(f'({len(mc.configs)} draws, seed {args.seed}, {mc.seconds:.0f} s)')
        return 0
    pool = ABLATIONS if args.ablation else CASES
    names = {c.name for c in pool}
    chosen = [c for c in pool if not args.cases or c.name in args.cases]
    unknown = set(args.cases or ()) - names
    if unknown:
        print(f'unknown case(s) {sorted(unknown)}; known: {sorted(names)}', file=sys.stderr)
        return 2
    results = []
    for case in chosen:
        r = evaluate_case(case, duration=args.duration)
        results.append(r)
        print(f'{case.name}: worst ratio to proposed {r.worst_ratio:.3f} ({r.seconds:.1f} s)',
              file=sys.stderr, flush=True)
    print(format_results(results))
    return 0


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
