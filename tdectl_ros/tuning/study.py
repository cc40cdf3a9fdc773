"""
``tdectl study``: Monte-Carlo robustness of one configuration.

``N`` draws of the configuration (:mod:`tdectl_ros.tuning.variations`, seeded;
``--vary`` selects and scales what varies: plant masses and lengths, the
disturbance scale, the reference amplitude and frequency, the torque limits)
run on the batch simulator in chunks (:mod:`tdectl_ros.tuning.chunks`), in
process or on Dask (:mod:`tdectl_ros.tuning.backends`), with the same numbers.

Per draw and joint: the metrics of :mod:`tdectl_ros.core.metrics` (``rmse``,
``rmse_settled`` over ``t >= settle``, ``max_abs_error``, ``saturation_time``,
``chattering``), ``chattering_ratio`` (the chattering index over that of the
draw's clipped inverse-dynamics torque along its reference), and for a law
with Mbar ``lemma1_rho``: the largest spectral radius of
``I - M(q)^-1 Mbar`` on the draw's plant along its reference (one value per
draw).  With ``bound``, each draw's physical-limit bound is solved
(:mod:`tdectl_ros.bound`, one :class:`~tdectl_ros.bound.BoundSolver` built
for the first draw and reused for all: the draws share its structure) and
``bound_ratio_<window>`` is the draw's RMSE over the window divided by its
bound's (windows ``whole``, ``from_2s``, ``from_4s``, those the duration
reaches).

The distribution table gives, per metric and joint, the median, the 90th
percentile (linear interpolation) and the worst (largest) value over the
draws whose loop did not diverge, and how many diverged (a NaN metric).
Files written to the output folder: ``draws.csv`` (one row per draw: its
factors and metrics), ``summary.csv`` and ``summary.md`` (the table) and
``study.png`` (one box plot per metric, joints side by side).
"""

import csv
from dataclasses import dataclass
import math
from pathlib import Path
import sys
import time
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, TextIO, Tuple

import numpy as np

from .backends import open_runner, Runner
from .chunks import DEFAULT_CHUNK_SIZE, gather_metrics, plan_chunks
from .space import uses_mbar
from .variations import Draw, draw_variations, NAMES, parse_vary
from ..core.config import Config

__all__ = ['StudySettings', 'StudyResult', 'SummaryRow', 'study', 'summary_rows',
           'format_summary', 'write_study', 'run_study', 'METRIC_COLUMNS']

#: Per-joint metrics of the table, in order (the bound ratios follow with ``--bound``).
METRIC_COLUMNS = ('rmse', 'rmse_settled', 'max_abs_error', 'saturation_time', 'chattering',
                  'chattering_ratio')
_UNITS = {'rmse': 'rad', 'rmse_settled': 'rad', 'max_abs_error': 'rad', 'saturation_time': 's',
          'chattering': 'N m/s', 'chattering_ratio': '', 'lemma1_rho': ''}


@dataclass(frozen=True)
class StudySettings:
    """The options of a study (``tdectl study --help``); ``duration`` None: the file's."""

    draws: int
    vary: str = 'all'
    seed: int = 0
    settle: float = 1.0
    bound: bool = False
    bound_grid: float = 0.01
    bound_jit: bool = False
    chunk_size: int = DEFAULT_CHUNK_SIZE
    duration: Optional[float] = None

    def __post_init__(self):
        if self.draws < 1:
            raise ValueError(f'draws: expected at least 1, got {self.draws}')


@dataclass(frozen=True)
class StudyResult:
    """
    The numbers of a study.

    ``metrics[name]`` is ``(D, n)`` per joint, or ``(D,)`` for ``lemma1_rho``;
    ``bound_converged`` ``(D,)`` (empty without ``--bound``).
    """

    base: Config
    settings: StudySettings
    draws: Tuple[Draw, ...]
    metrics: Mapping[str, np.ndarray]
    duration: float
    seconds: float
    chunk_cpu_seconds: float
    chunks: int
    runner: str
    bound_seconds: float = 0.0
    bound_converged: Tuple[bool, ...] = ()


@dataclass(frozen=True)
class SummaryRow:
    """One row of the distribution table: a metric of one joint (or of the draw: ``'-'``)."""

    metric: str
    joint: str
    median: float
    p90: float
    worst: float
    count: int
    diverged: int


def _lemma1_along(cfg: Config, duration: float) -> float:
    from ..core.build import build_model, build_reference
    from ..core.stability import check_lemma1
    t = np.arange(0.0, duration, 1e-3)
    q = np.vstack([build_reference(cfg).evaluate(t)[0],
                   np.asarray(cfg.simulation.q0, dtype=float)[None]])
    return check_lemma1(build_model(cfg), cfg.gains.mbar, q).max_spectral_radius


def study(base: Config, settings: StudySettings, *, runner: Runner,
          on_chunk: Optional[Callable[[int, int], None]] = None,
          bound_progress: Optional[Callable[[int, int], None]] = None) -> StudyResult:
    """Run the study of ``base`` (module docstring) on ``runner``."""
    start = time.perf_counter()
    T = float(base.simulation.duration if settings.duration is None else settings.duration)
    if not settings.settle < T - base.control_period:
        raise ValueError(f'settle: expected a settling time shorter than the run ({T:g} s), '
                         f'got {settings.settle:g} s')
    spec = parse_vary(settings.vary)
    draws = tuple(draw_variations(base, spec, settings.draws, settings.seed))
    members = [dict(d.overrides) for d in draws]
    chunks, where = plan_chunks(base, members, chunk_size=settings.chunk_size, duration=T,
                                settle=settings.settle, ideal_chattering=True)
    done = {'n': 0}

    def count(_result) -> None:
        done['n'] += 1
        if on_chunk is not None:
            on_chunk(done['n'], len(chunks))
    results = runner.run(chunks, count)
    m = gather_metrics(results, where, len(members))
    with np.errstate(invalid='ignore', divide='ignore'):
        m['chattering_ratio'] = m['chattering'] / m['chattering_ideal']
    configs = [base.with_params(o) if o else base for o in members]
    if uses_mbar(base.law):
        m['lemma1_rho'] = np.array([_lemma1_along(c, T) for c in configs])
    bound_seconds = 0.0
    converged: Tuple[bool, ...] = ()
    if settings.bound:
        t0 = time.perf_counter()
        ratios, converged = _bounds(configs, m, settings, T, bound_progress)
        m.update(ratios)
        bound_seconds = time.perf_counter() - t0
    return StudyResult(base, settings, draws, m, T, time.perf_counter() - start,
                       sum(r.cpu_seconds for r in results), len(results), runner.describe(),
                       bound_seconds, converged)


def _bounds(configs: Sequence[Config], m: Mapping[str, np.ndarray], settings: StudySettings,
            T: float, progress: Optional[Callable[[int, int], None]]
            ) -> Tuple[Dict[str, np.ndarray], Tuple[bool, ...]]:
    """Solve each draw's bound with one reused solver; return the RMSE ratios to it."""
    from ..bound import BoundSolver, SolverOptions, WINDOWS
    from ..bound._casadi import require_casadi
    require_casadi()
    solver = BoundSolver.for_config(configs[0], grid=settings.bound_grid, duration=T,
                                    options=SolverOptions(jit=settings.bound_jit))
    D = len(configs)
    n = configs[0].n_joints
    bound_rmse = {w.name: np.full((D, n), np.nan) for w in WINDOWS}
    converged = []
    for d, cfg in enumerate(configs):
        res = solver.solve(cfg)
        converged.append(bool(res.converged))
        for w in WINDOWS:
            bound_rmse[w.name][d] = res.rmse[w.name]
        if progress is not None:
            progress(d + 1, D)
    out: Dict[str, np.ndarray] = {}
    for w in WINDOWS:
        if np.all(np.isnan(bound_rmse[w.name])):
            continue                  # the duration does not reach this window
        out[f'bound_rmse_{w.name}'] = bound_rmse[w.name]
        with np.errstate(invalid='ignore', divide='ignore'):
            out[f'bound_ratio_{w.name}'] = m[f'rmse_{w.name}'] / bound_rmse[w.name]
    return out, tuple(converged)


def _columns(result: StudyResult) -> List[str]:
    cols = list(METRIC_COLUMNS)
    cols += sorted(k for k in result.metrics if k.startswith('bound_ratio_'))
    if 'lemma1_rho' in result.metrics:
        cols.append('lemma1_rho')
    return cols


def summary_rows(result: StudyResult) -> List[SummaryRow]:
    """Return the distribution table (module docstring), one row per metric and joint."""
    rows = []
    joints = result.base.joints
    for name in _columns(result):
        values = np.asarray(result.metrics[name], dtype=float)
        per = [(j, values[:, i]) for i, j in enumerate(joints)] if values.ndim == 2 else \
            [('-', values)]
        for joint, v in per:
            ok = v[np.isfinite(v)]
            if ok.size:
                rows.append(SummaryRow(name, joint, float(np.median(ok)),
                                       float(np.percentile(ok, 90.0)), float(ok.max()),
                                       int(ok.size), int(v.size - ok.size)))
            else:
                rows.append(SummaryRow(name, joint, math.nan, math.nan, math.nan, 0,
                                       int(v.size)))
    return rows


def _num(v: float) -> str:
    return 'nan' if not math.isfinite(v) else f'{v:.4g}'


def format_summary(result: StudyResult) -> str:
    """Return the distribution table as markdown, with a line on what was drawn."""
    s = result.settings
    lines = [f'Monte-Carlo study of law {result.base.law}: {len(result.draws)} draws (seed '
             f'{s.seed}) of {parse_vary(s.vary).text()}; {result.duration:g} s runs at L = '
             f'{result.base.control_period:g} s; rmse_settled over t >= {s.settle:g} s.', '',
             '| metric | unit | joint | median | p90 | worst | draws | diverged |',
             '|---|---|---|---|---|---|---|---|']
    for r in summary_rows(result):
        unit = _UNITS.get(r.metric, '')
        lines.append(f'| {r.metric} | {unit} | {r.joint} | {_num(r.median)} | {_num(r.p90)} '
                     f'| {_num(r.worst)} | {r.count} | {r.diverged} |')
    if result.bound_converged:
        bad = sum(1 for c in result.bound_converged if not c)
        lines += ['', f'Bound: solved for every draw ({result.bound_seconds:.1f} s, one reused '
                  f'solver, grid {s.bound_grid:g} s); {bad} did not converge (their ratios are '
                  'those of the last iterate).']
    return '\n'.join(lines)


def write_study(result: StudyResult, output: Path, *, figure: bool = True) -> Dict[str, Path]:
    """Write ``draws.csv``, ``summary.csv``, ``summary.md`` and (``figure``) ``study.png``."""
    output.mkdir(parents=True, exist_ok=True)
    files: Dict[str, Path] = {}
    joints = result.base.joints
    names = list(_columns(result)) + sorted(
        k for k in result.metrics if k.startswith('bound_rmse_'))
    head = ['draw'] + [f'{name}_{i + 1}' if len(result.draws[0].factors[name]) > 1 else name
                       for name in NAMES for i in range(len(result.draws[0].factors[name]))]
    for name in names:
        v = result.metrics[name]
        head += [f'{name}_{j}' for j in joints] if np.ndim(v) == 2 else [name]
    if result.bound_converged:
        head.append('bound_converged')
    path = output / 'draws.csv'
    with open(path, 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(head)
        for d, draw in enumerate(result.draws):
            row: List[Any] = [d] + [f for name in NAMES for f in draw.factors[name]]
            for name in names:
                v = np.asarray(result.metrics[name])
                row += list(v[d]) if v.ndim == 2 else [v[d]]
            if result.bound_converged:
                row.append(result.bound_converged[d])
            w.writerow(row)
    files['draws'] = path
    path = output / 'summary.csv'
    with open(path, 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(['metric', 'unit', 'joint', 'median', 'p90', 'worst', 'draws', 'diverged'])
        for r in summary_rows(result):
            w.writerow([r.metric, _UNITS.get(r.metric, ''), r.joint, r.median, r.p90, r.worst,
                        r.count, r.diverged])
    files['summary'] = path
    path = output / 'summary.md'
    path.write_text(format_summary(result) + '\n')
    files['markdown'] = path
    if figure:
        files['figure'] = _figure(result, output / 'study.png')
    return files


def _figure(result: StudyResult, path: Path) -> Path:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    cols = _columns(result)
    ncol = 3
    nrow = int(math.ceil(len(cols) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.0 * ncol, 3.0 * nrow), squeeze=False)
    for ax, name in zip(axes.ravel(), cols):
        v = np.asarray(result.metrics[name], dtype=float)
        series = [v[:, i] for i in range(v.shape[1])] if v.ndim == 2 else [v]
        labels = list(result.base.joints) if v.ndim == 2 else ['all']
        ax.boxplot([s[np.isfinite(s)] for s in series], whis=(0.0, 90.0))
        ax.set_xticks(range(1, len(labels) + 1), labels)
        unit = _UNITS.get(name, '')
        ax.set_title(name + (f' [{unit}]' if unit else ''), fontsize=9)
        ax.grid(True, alpha=0.3)
    for ax in axes.ravel()[len(cols):]:
        ax.axis('off')
    fig.suptitle(f'{result.base.law}: {len(result.draws)} draws (whiskers: min to p90, '
                 'points beyond)', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_study(config: str, *, overrides: Optional[Mapping[str, Any]] = None,
              settings: StudySettings, output: str = 'study',
              workers: Optional[int] = None, scheduler: Optional[str] = None,
              figure: bool = True, quiet: bool = False, out: Optional[TextIO] = None,
              err: Optional[TextIO] = None) -> int:
    """
    Run ``tdectl study`` on the parameter file ``config``; print the table and write the files.

    Returns 0 (the figure is skipped with a one-line note when matplotlib is
    missing), or 130 when interrupted (nothing is written).
    """
    from ..core import load_config
    from ..extras import MissingExtraError, require
    from ..resources import resolve_config
    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err
    path = resolve_config(config)
    base = load_config(path, overrides)
    if settings.bound:
        require('bound', 'tdectl study --bound')
    if figure:
        try:
            require('plot', 'the study figure')
        except MissingExtraError as exc:
            print(f'tdectl study: no figure: {exc}', file=err)
            figure = False

    def line(label: str) -> Optional[Callable[[int, int], None]]:
        if quiet:
            return None

        def show(done: int, total: int) -> None:
            print(f'\rstudy: {label} {done}/{total}', end='' if done < total else '\n',
                  file=err, flush=True)
        return show
    try:
        with open_runner(workers=workers, scheduler=scheduler) as runner:
            if not quiet:
                print(runner.describe(), file=err, flush=True)
            result = study(base, settings, runner=runner, on_chunk=line('chunks'),
                           bound_progress=line('bounds'))
    except KeyboardInterrupt:
        print('\ntdectl study: interrupted; nothing written', file=err)
        return 130
    print(format_summary(result), file=out)
    print(f'\n{len(result.draws)} draws in {result.seconds:.1f} s ({result.chunks} chunks, '
          f'{result.chunk_cpu_seconds:.1f} s CPU in them; {result.runner})', file=out)
    for kind, file in write_study(result, Path(output), figure=figure).items():
        print(f'{kind}: {file}', file=out)
    return 0
