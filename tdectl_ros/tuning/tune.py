"""
``tdectl tune``: robust gain tuning with CMA-ES on the batch simulator.

What is searched and where: :mod:`tdectl_ros.tuning.space` (the gains of the
law, their ranges, the admissible region: the parameter table's rules and the
paper's proof conditions, Lemma 1 with a margin over the workspace the
reference visits).  What is minimised: :mod:`tdectl_ros.tuning.objective`
(settled RMSE plus a chattering penalty relative to the clipped
inverse-dynamics torque), averaged over ``K`` perturbed plants drawn once
with the seed (:mod:`tdectl_ros.tuning.variations`; default masses and
lengths +-20 %, disturbance scale +-50 %).

Search
------
CMA-ES (the ``cmaes`` package, ask/tell) on the unit cube of the search
space, started at the input file's gains (clipped into the ranges) with step
``sigma`` (default 0.15 of each range) and ``population`` candidates per
generation (default 16), seeded with ``seed``.  Each generation's admissible
candidates x the ``K`` plants are split into batch chunks
(:mod:`tdectl_ros.tuning.chunks`) and run on the runner
(:mod:`tdectl_ros.tuning.backends`): in process or on Dask, with the same
result.  When CMA-ES reports convergence it restarts from the best point with
the initial step and twice the population (a local IPOP restart).

Candidates outside the admissible region are **never simulated**: the
optimiser is told a penalty (:data:`INFEASIBLE` times ``1 + excess spectral
radius`` for Lemma 1, twice :data:`INFEASIBLE` for a table rule) so it moves
away.  ``budget`` counts the simulated (admissible) candidates; the
refused ones are counted apart (and the search stops when they exceed
:data:`MAX_REFUSED_PER_BUDGET` times the budget: the region is then almost
empty).  The last generation is cut to the remaining budget.

After the search the best candidate, the input configuration and any
``--compare`` files are scored on the tuning plants and on held-out plants
drawn with a second seed (``holdout_seed``, default ``seed + 1``); a compared
file runs with its own gains, options and nominal plant, perturbed by the
same factors.

Ctrl-C (or a ``KeyboardInterrupt`` raised by the progress hook) stops the
search: the best candidate found so far is scored (in this process) and
written as usual, and :func:`run_tune` returns exit code 130 (after writing).
A second Ctrl-C during that scoring writes the file without the scores.
"""

from dataclasses import dataclass, field, replace
import math
from pathlib import Path
import sys
import time
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, TextIO, Tuple

import numpy as np

from .backends import InProcessRunner, open_runner, Runner
from .chunks import Chunk, DEFAULT_CHUNK_SIZE, gather_metrics, ideal_chattering, plan_chunks
from .objective import Objective
from .space import Candidate, reference_workspace, Region, search_space, SearchSpace, uses_mbar
from .variations import apply_factors, Draw, draw_variations, parse_vary, VarySpec
from ..core.config import Config
from ..core.stability import Lemma1Report

__all__ = ['TuneSettings', 'TuneProgress', 'Evaluation', 'TuneResult', 'PlantSet', 'tune',
           'score_configs', 'run_tune', 'INFEASIBLE', 'INTERRUPTED_EXIT']

#: Base of the value told to CMA-ES for a refused candidate.
INFEASIBLE = 1.0e7
#: The search stops when refused candidates exceed this many times the budget.
MAX_REFUSED_PER_BUDGET = 20
#: Exit code of ``tdectl tune`` after an interrupt (the best found is written first).
INTERRUPTED_EXIT = 130


@dataclass(frozen=True)
class TuneSettings:
    """
    The options of a tuning run (``tdectl tune --help``).

    ``law`` None keeps the file's; ``gains`` empty tunes the law's default
    set; ``holdout_seed`` None is ``seed + 1``; ``duration`` None is the
    file's ``simulation.duration``.
    """

    law: Optional[str] = None
    gains: Tuple[str, ...] = ()
    budget: int = 2000
    robust: int = 8
    seed: int = 0
    holdout_seed: Optional[int] = None
    perturb: str = 'plant,disturbance'
    rho_max: float = 0.9
    max_rate: float = 0.5
    population: int = 16
    sigma: float = 0.15
    chunk_size: int = DEFAULT_CHUNK_SIZE
    duration: Optional[float] = None
    objective: Objective = field(default_factory=Objective)

    def __post_init__(self):
        if self.budget < 1:
            raise ValueError(f'budget: expected at least 1 candidate, got {self.budget}')
        if self.robust < 1:
            raise ValueError(f'robust: expected at least 1 plant, got {self.robust}')
        if self.population < 2:
            raise ValueError(f'population: expected at least 2, got {self.population}')
        if not 0.0 < self.sigma <= 1.0:
            raise ValueError(f'sigma: expected a step in (0, 1] of each range, got '
                             f'{self.sigma}')
        if not 0.0 < self.rho_max < 1.0:
            raise ValueError(f'rho_max: expected a spectral-radius bound in (0, 1), got '
                             f'{self.rho_max}')

    @property
    def heldout(self) -> int:
        """Return the seed of the held-out plants."""
        return self.seed + 1 if self.holdout_seed is None else int(self.holdout_seed)


@dataclass(frozen=True)
class TuneProgress:
    """What the progress hook is told after each generation."""

    evaluated: int
    refused: int
    budget: int
    generation: int
    best_score: float
    elapsed: float


@dataclass(frozen=True)
class PlantSet:
    """The perturbed plants of one seed: their draws (factors and overrides of the base)."""

    seed: int
    spec: VarySpec
    draws: Tuple[Draw, ...]

    def overrides_for(self, cfg: Config) -> List[Dict[str, Any]]:
        """Return each plant's overrides for ``cfg`` (its own nominal values, same factors)."""
        return [apply_factors(cfg, self.spec, d.factors) for d in self.draws]


@dataclass(frozen=True)
class Evaluation:
    """
    A configuration scored on a plant set.

    ``per_plant`` ``(K,)``; ``rmse_settled``, ``chattering``,
    ``chattering_ideal`` ``(K, n)``.
    """

    score: float
    per_plant: np.ndarray
    rmse_settled: np.ndarray
    chattering: np.ndarray
    chattering_ideal: np.ndarray

    @property
    def diverged(self) -> int:
        """Return on how many plants the loop diverged."""
        return int(np.sum(~np.all(np.isfinite(self.rmse_settled), axis=-1)))


@dataclass(frozen=True)
class Scored:
    """
    One configuration's scores on the tuning and the held-out plants, and its Lemma 1.

    ``outside`` says why the configuration is outside the Lemma 1 part of the
    admissible region (None when inside, or for a law without Mbar).
    """

    label: str
    config: Config
    tuning: Optional[Evaluation]
    heldout: Optional[Evaluation]
    lemma1: Optional[Lemma1Report]
    outside: Optional[str]


@dataclass(frozen=True)
class TuneResult:
    """
    The outcome of :func:`tune`.

    ``best`` is None when no admissible candidate was simulated;
    ``scored`` lists the tuned configuration (``'tuned'``), the input
    (``'input'``) and the compared files, each on both plant sets (empty when
    the final scoring was interrupted).  ``seconds`` and ``cpu_seconds`` are
    the wall and this process's CPU time of the whole call; ``chunk_cpu_seconds``
    the CPU time the search's ``chunks`` took where they ran;
    ``search_seconds`` the wall time of the search alone (without the final scoring).
    """

    settings: TuneSettings
    space: SearchSpace
    region: Region
    base: Config
    best: Optional[Candidate]
    best_score: float
    evaluated: int
    refused: int
    generations: int
    restarts: int
    interrupted: bool
    stop_reason: str
    seconds: float
    cpu_seconds: float
    runner: str
    history: Tuple[Tuple[int, float], ...]
    scored: Tuple[Scored, ...] = ()
    wide_lemma1: Optional[Lemma1Report] = None
    chunk_cpu_seconds: float = 0.0
    chunks: int = 0
    search_seconds: float = 0.0
    duration: float = 0.0

    def get(self, label: str) -> Optional[Scored]:
        """Return the scores of ``label`` (``'tuned'``, ``'input'``, a compared file)."""
        for s in self.scored:
            if s.label == label:
                return s
        return None


def _steps(cfg: Config, duration: float) -> np.ndarray:
    return np.arange(int(round(duration / cfg.control_period))) * cfg.control_period


def _penalty(c: Candidate, rho_max: float) -> float:
    if c.reason is not None and c.reason.startswith('Lemma 1'):
        return INFEASIBLE * (1.0 + max(0.0, c.lemma1 - rho_max))
    return 2.0 * INFEASIBLE


def _new_optimiser(mean: np.ndarray, settings: TuneSettings, population: int, seed: int):
    from cmaes import CMA
    d = mean.size
    bounds = np.tile([0.0, 1.0], (d, 1))
    return CMA(mean=np.clip(mean, 1e-6, 1.0 - 1e-6), sigma=settings.sigma, bounds=bounds,
               seed=seed, population_size=population)


def score_configs(runner: Runner, configs: Mapping[str, Config], plants: PlantSet,
                  objective: Objective, *, duration: float, chunk_size: int
                  ) -> Dict[str, Evaluation]:
    """Score each configuration on ``plants`` (its own nominal plant, the plants' factors)."""
    out: Dict[str, Evaluation] = {}
    chunks: List[Chunk] = []
    where: List[List[int]] = []
    spans: List[Tuple[str, int, int, int]] = []
    for label, cfg in configs.items():
        members = plants.overrides_for(cfg)
        c, w = plan_chunks(cfg, members, chunk_size=chunk_size, duration=duration,
                           settle=objective.settle, ideal_chattering=True,
                           first_index=len(chunks))
        spans.append((label, len(chunks), len(chunks) + len(c), len(members)))
        chunks += c
        where += w
    results = runner.run(chunks)
    for label, a, b, count in spans:
        m = gather_metrics(results[a:b], where[a:b], count)
        per = objective.per_plant(m['rmse_settled'], m['chattering'], m['chattering_ideal'])
        out[label] = Evaluation(float(objective.combine(per)), per, m['rmse_settled'],
                                m['chattering'], m['chattering_ideal'])
    return out


def tune(base: Config, settings: TuneSettings, *, runner: Runner,
         compare: Optional[Mapping[str, Config]] = None,
         progress: Optional[Callable[[TuneProgress], None]] = None) -> TuneResult:
    """
    Tune the gains of ``base`` (module docstring); return the result, not written anywhere.

    ``progress`` is called after every generation; a ``KeyboardInterrupt``
    raised there or during a generation stops the search and keeps the best.
    """
    from ..extras import require
    require('tune', 'tdectl tune')
    start, cpu0 = time.perf_counter(), time.process_time()
    law = settings.law or base.law
    cfg = base if base.law == law else base.with_params({'law': law})
    T = float(cfg.simulation.duration if settings.duration is None else settings.duration)
    if not settings.objective.settle < T - cfg.control_period:
        raise ValueError(f'settle: expected a settling time shorter than the run ({T:g} s), '
                         f'got {settings.objective.settle:g} s')
    grid, lo, hi = reference_workspace(cfg, duration=T)
    region = Region(settings.rho_max, grid, lo, hi, uses_mbar(law))
    space = search_space(cfg, law=law, gains=settings.gains or None,
                         max_rate=settings.max_rate, workspace=grid)
    spec = parse_vary(settings.perturb)
    plants = PlantSet(settings.seed, spec,
                      tuple(draw_variations(cfg, spec, settings.robust, settings.seed)))
    plant_over = plants.overrides_for(cfg)
    t = _steps(cfg, T)
    c_ideal = np.stack([ideal_chattering(cfg.with_params(o) if o else cfg, t)
                        for o in plant_over])                          # (K, n)
    K = settings.robust
    population = settings.population
    opt = _new_optimiser(space.encode(cfg), settings, population, settings.seed)
    best: Optional[Candidate] = None
    best_score = math.inf
    evaluated = refused = generations = restarts = 0
    history: List[Tuple[int, float]] = []
    interrupted = False
    stop = 'budget spent'
    chunk_cpu, n_chunks = 0.0, 0
    try:
        while evaluated < settings.budget:
            xs = [opt.ask() for _ in range(opt.population_size)]
            cands = [space.candidate(x, cfg, region) for x in xs]
            ok = [i for i, c in enumerate(cands) if c.admissible]
            refused += len(cands) - len(ok)
            run = ok[:settings.budget - evaluated]
            values = [_penalty(c, settings.rho_max) for c in cands]
            if run:
                members = [{**cands[i].overrides, **p} for i in run for p in plant_over]
                chunks, where = plan_chunks(cfg, members, chunk_size=settings.chunk_size,
                                            duration=T, settle=settings.objective.settle)
                results = runner.run(chunks)
                chunk_cpu += sum(r.cpu_seconds for r in results)
                n_chunks += len(results)
                m = gather_metrics(results, where, len(members))
                n = cfg.n_joints
                scores = settings.objective.score(m['rmse_settled'].reshape(len(run), K, n),
                                                  m['chattering'].reshape(len(run), K, n),
                                                  c_ideal)
                for i, s in zip(run, scores):
                    values[i] = float(s)
                    if s < best_score:
                        best_score, best = float(s), cands[i]
                evaluated += len(run)
            generations += 1
            history.append((evaluated, best_score))
            if len(run) < len(ok):
                break                       # the budget ends inside this generation
            opt.tell([(np.asarray(x), v) for x, v in zip(xs, values)])
            if progress is not None:
                progress(TuneProgress(evaluated, refused, settings.budget, generations,
                                      best_score, time.perf_counter() - start))
            if refused > MAX_REFUSED_PER_BUDGET * settings.budget:
                stop = (f'stopped: {refused} candidates refused (outside the admissible '
                        f'region) for {evaluated} simulated; widen --rho-max or the ranges')
                break
            if opt.should_stop():
                restarts += 1
                population *= 2
                mean = np.array(best.unit) if best is not None else space.encode(cfg)
                opt = _new_optimiser(mean, settings, population, settings.seed + restarts)
    except KeyboardInterrupt:
        interrupted = True
        stop = f'interrupted after {evaluated} simulated candidates'
    result = TuneResult(settings, space, region, cfg, best, best_score, evaluated, refused,
                        generations, restarts, interrupted, stop, time.perf_counter() - start,
                        time.process_time() - cpu0, runner.describe(), tuple(history),
                        chunk_cpu_seconds=chunk_cpu, chunks=n_chunks,
                        search_seconds=time.perf_counter() - start, duration=T)
    if best is None or best.config is None:
        return result
    # After a Ctrl-C the final scoring runs here: a terminal's SIGINT also reaches the
    # processes of an embedded Dask cluster, which may be gone (the numbers are the same).
    final = InProcessRunner() if interrupted else runner
    try:
        result = _final_scores(result, final, base, compare or {}, plants, T)
    except KeyboardInterrupt:
        result = replace(result, interrupted=True,
                         stop_reason=result.stop_reason + '; final scoring interrupted')
    return replace(result, seconds=time.perf_counter() - start,
                   cpu_seconds=time.process_time() - cpu0)


def _final_scores(result: TuneResult, runner: Runner, base: Config,
                  compare: Mapping[str, Config], plants: PlantSet, T: float) -> TuneResult:
    s = result.settings
    assert result.best is not None and result.best.config is not None
    configs: Dict[str, Config] = {'tuned': result.best.config, 'input': result.base}
    configs.update(compare)
    heldout = PlantSet(s.heldout, plants.spec,
                       tuple(draw_variations(result.base, plants.spec, s.robust, s.heldout)))
    on_tuning = score_configs(runner, configs, plants, s.objective, duration=T,
                              chunk_size=s.chunk_size)
    on_heldout = score_configs(runner, configs, heldout, s.objective, duration=T,
                               chunk_size=s.chunk_size)
    scored = []
    for label, cfg in configs.items():
        lemma = result.region.lemma1(cfg) if uses_mbar(cfg.law) else None
        reason = result.region.check(cfg)[0] if uses_mbar(cfg.law) else None
        scored.append(Scored(label, cfg, on_tuning[label], on_heldout[label], lemma, reason))
    wide = None
    if uses_mbar(result.best.config.law):
        from ..core.build import build_model
        from ..core.stability import check_lemma1, workspace_grid
        n = result.base.n_joints
        wide = check_lemma1(build_model(result.best.config), result.best.config.gains.mbar,
                            workspace_grid([-math.pi] * n, [math.pi] * n, 73))
    return replace(result, scored=tuple(scored), wide_lemma1=wide)


# --------------------------------------------------------------------------- the command

def _progress_line(stream: TextIO) -> Callable[[TuneProgress], None]:
    def show(p: TuneProgress) -> None:
        rate = p.evaluated / p.elapsed if p.elapsed > 0 else 0.0
        left = (p.budget - p.evaluated) / rate if rate > 0 else math.nan
        eta = f'{int(left // 60)}:{int(left % 60):02d}' if math.isfinite(left) else '-'
        print(f'\rtune: {p.evaluated}/{p.budget} candidates ({p.refused} refused), best '
              f'{p.best_score:.4g} (generation {p.generation}), {rate:.1f}/s, ETA {eta}  ',
              end='', file=stream, flush=True)
    return show


def run_tune(config: str, *, overrides: Optional[Mapping[str, Any]] = None,
             settings: TuneSettings, output: str = 'tuned.yaml',
             compare: Sequence[str] = (), workers: Optional[int] = None,
             scheduler: Optional[str] = None, quiet: bool = False,
             progress: Optional[Callable[[TuneProgress], None]] = None,
             out: Optional[TextIO] = None, err: Optional[TextIO] = None) -> int:
    """
    Run ``tdectl tune`` on the parameter file ``config``; write the best gains to ``output``.

    Prints the summary (stdout) and a progress line (stderr, unless
    ``quiet``); ``progress`` replaces that line (tests).  Returns 0, or
    :data:`INTERRUPTED_EXIT` (130) when interrupted (after writing the best
    found), or 1 when no admissible candidate was simulated (nothing written).
    """
    from ..core import load_config
    from ..resources import resolve_config
    from .output import summary_text, write_tuned
    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err

    path = resolve_config(config)
    base = load_config(path, overrides)
    others = {str(c): load_config(resolve_config(c)) for c in compare}
    hook = progress if progress is not None else (None if quiet else _progress_line(err))
    try:
        with open_runner(workers=workers, scheduler=scheduler) as runner:
            if not quiet:
                print(runner.describe(), file=err, flush=True)
            result = tune(base, settings, runner=runner, compare=others, progress=hook)
    except KeyboardInterrupt:          # while the cluster started or stopped
        print('\ntdectl tune: interrupted before a result; nothing written', file=err)
        return INTERRUPTED_EXIT
    if hook is not None and progress is None:
        print(file=err)
    print(summary_text(result, str(path)), file=out)
    if result.best is None:
        print(f'tdectl tune: no admissible candidate was simulated ({result.refused} refused); '
              'nothing written', file=err)
        return 1
    write_tuned(Path(output), result, source=path, overrides=overrides or {})
    print(f'wrote {output}', file=out)
    if result.interrupted:
        print(f'tdectl tune: {result.stop_reason}; the best found was written to {output}',
              file=err)
        return INTERRUPTED_EXIT
    return 0
