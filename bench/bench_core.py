"""
Benchmark the control core, against another source tree in the same run.

Run:  python bench/bench_core.py [--tree before=PATH] [--repeat 3] [--quick]

Each tree (this checkout, and each ``--tree LABEL=PATH``: e.g. a worktree of
the commit before a change) is measured in its own fresh processes
(``PYTHONPATH`` set to it; the same interpreter and numba), the trees
alternating, ``--repeat`` times; medians are reported with the ratio of this
tree to each other one.  Measured in every process:

* one ``Controller.step`` of every kernel law, 2 joints
  (``config/recommended.yaml``, input validation and the reference included),
  on the ``python`` and the ``numba`` backend: the median of 5 blocks;
* the paper's case 1 offline (T = 10 s, L = 0.1 ms: 100 000 steps, RK4),
  ``simulate``, on both backends;
* a batch of 256 configurations x 10 s at L = 1 ms (``simulate_batch``, numba);
* for this tree, the numpy reference classes (``tdectl_ros.core.oracle``, the
  oracle of the equality tests and the naive baseline) per step.

numba's compile (a cold cache) and its load from the on-disk cache are
measured once per tree in fresh processes.  Every time is wall time, with the
process's CPU time (``time.process_time``) beside it: on a shared machine the
wall time also counts the waits for a core.
"""

import argparse
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

from machine import describe
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LAWS = ('proposed', 'tde_backstepping', 'aux_backstepping', 'model_backstepping', 'tdc', 'pd')
WARM_UP = ('import time; t0 = time.perf_counter(); from tdectl_ros.core import backend; '
           'backend.warm_up("numba"); print(time.perf_counter() - t0)')


# --------------------------------------------------------------------------- in a tree
def _time_steps(ctrl, qs, blocks=5):
    """Return the medians over ``blocks`` of one ``ctrl.step`` (wall s, CPU s)."""
    n = len(qs)
    ctrl.reset(0.0, qs[0])
    wall, cpu = [], []
    for b in range(blocks):
        t0, c0 = time.perf_counter(), time.process_time()
        for k in range(n):
            ctrl.step((b * n + k) * 1e-3, qs[k])      # sample times keep increasing
        wall.append((time.perf_counter() - t0) / n)
        cpu.append((time.process_time() - c0) / n)
    return statistics.median(wall), statistics.median(cpu)


def _timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def worker(quick: bool, oracle: bool) -> dict:
    """Measure the importable tree; return the numbers."""
    from tdectl_ros.core import build_controller, load_config, simulate, simulate_batch
    from tdectl_ros.core.backend import warm_up

    warm_up('numba')
    rec = load_config(ROOT / 'config' / 'recommended.yaml')
    case1 = load_config(ROOT / 'config' / 'paper_case1.yaml')
    n = 2000 if quick else 20000
    rng = np.random.default_rng(0)
    qs = 0.55 + 1e-3 * rng.standard_normal((n, 2))
    out: dict = {'step': {}, 'oracle': {}}
    for law in LAWS:
        cfg = rec.with_params({'law': law, 'options.gravity_compensation': True})
        for backend in ('python', 'numba'):
            ctrl = build_controller(cfg, backend=backend)
            assert ctrl.backend == backend, (law, backend, ctrl.backend)
            out['step'][f'{law}/{backend}'] = _time_steps(ctrl, qs)
        if oracle:
            sys.path.insert(0, str(ROOT / 'test' / 'core'))
            from oracles import build_oracle
            out['oracle'][law] = _time_steps(build_oracle(cfg), qs[: n // 10])
    T = 1.0 if quick else 10.0
    for backend in ('python', 'numba'):
        out[f'case1/{backend}'] = _timed(lambda: simulate(case1, duration=T, backend=backend))
    B = 32 if quick else 256
    rng = np.random.default_rng(42)
    configs = [rec.with_params({'gains.k2': [float(k), float(k)], 'gains.j': [float(j)] * 2})
               for k, j in zip(rng.uniform(5, 40, B), rng.uniform(20, 200, B))]
    out['batch/numba'] = _timed(lambda: simulate_batch(configs, duration=T, backend='numba'))
    return out


# --------------------------------------------------------------------------- the run
def _run_worker(tree: Path, quick: bool, oracle: bool) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), OPENBLAS_NUM_THREADS='1')
    args = [sys.executable, str(Path(__file__).resolve()), '--worker']
    args += ['--quick'] if quick else []
    args += ['--oracle'] if oracle else []
    done = subprocess.run(args, env=env, cwd=str(tree), check=True, capture_output=True,
                          text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _numba_seconds(tree: Path):
    """Return (cold compile s, cached load s) of ``tree``, each in a fresh process."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(tree))
        return [float(subprocess.run([sys.executable, '-c', WARM_UP], env=env, check=True,
                                     cwd=str(tree), capture_output=True,
                                     text=True).stdout.strip().splitlines()[-1])
                for _ in range(2)]


def _median(runs, key, sub=None):
    values = [r[key] if sub is None else r[key][sub] for r in runs]
    return (statistics.median(v[0] for v in values), statistics.median(v[1] for v in values))


def _cell(pair, unit=1.0, digits=2):
    return f'{pair[0] * unit:.{digits}f} ({pair[1] * unit:.{digits}f})'


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='shorter runs')
    parser.add_argument('--repeat', type=int, default=3, help='processes per tree (medians)')
    parser.add_argument('--tree', action='append', default=[],
                        help='LABEL=PATH of another source tree (e.g. before=...)')
    parser.add_argument('--no-compile', action='store_true', help='skip the cold compile')
    parser.add_argument('--worker', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--oracle', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(args.quick, args.oracle)))
        return 0
    trees = [tuple(t.split('=', 1)) for t in args.tree] + [('this', str(ROOT))]
    print(describe())
    print('command: python bench/bench_core.py ' + ' '.join(
        [f'--tree {t}' for t in args.tree] + [f'--repeat {args.repeat}'] +
        (['--quick'] if args.quick else [])))
    compile_s = {}
    if not args.no_compile:
        for label, path in trees:
            compile_s[label] = _numba_seconds(Path(path))
    for label, path in trees:                   # fill each tree's own cache, untimed
        _run_worker(Path(path), True, False)
    runs = {label: [] for label, _ in trees}
    for r in range(args.repeat):
        for label, path in trees:
            runs[label].append(_run_worker(Path(path), args.quick, label == 'this'))
            print(f'  run {r + 1}: {label} done (load {os.getloadavg()[0]:.2f})', flush=True)
    others = [label for label, _ in trees if label != 'this']
    heads = [label for label, _ in trees]
    print('\nwall time (CPU time) in each cell, medians of the runs')
    print('| law | backend | ' + ' | '.join(f'{h} µs/step' for h in heads) + ' | ' +
          ' | '.join(f'this / {o}' for o in others) + ' |')
    print('|---|---|' + '---|' * (len(heads) + len(others)))
    for law in LAWS:
        for backend in ('python', 'numba'):
            key = f'{law}/{backend}'
            cells = {h: _median(runs[h], 'step', key) for h in heads}
            print(f'| {law} | {backend} | ' + ' | '.join(_cell(cells[h], 1e6) for h in heads) +
                  ' | ' + ' | '.join(f'{cells["this"][0] / cells[o][0]:.3f} '
                                     f'({cells["this"][1] / cells[o][1]:.3f})'
                                     for o in others) + ' |')
    for key, what in (('case1/python', 'paper case 1, 100 000 steps, python'),
                      ('case1/numba', 'paper case 1, 100 000 steps, numba'),
                      ('batch/numba', 'batch 256 x 10 s, numba')):
        cells = {h: _median(runs[h], key) for h in heads}
        print(f'| {what} | s | ' + ' | '.join(_cell(cells[h]) for h in heads) + ' | ' +
              ' | '.join(f'{cells["this"][0] / cells[o][0]:.3f} '
                         f'({cells["this"][1] / cells[o][1]:.3f})' for o in others) + ' |')
    print('\nthe numpy reference classes (core/oracle, the naive baseline), this tree:')
    print('| law | numpy oracle µs/step | numba µs/step | oracle / numba |')
    print('|---|---|---|---|')
    for law in LAWS:
        o = _median(runs['this'], 'oracle', law)
        nb = _median(runs['this'], 'step', f'{law}/numba')
        print(f'| {law} | {_cell(o, 1e6)} | {_cell(nb, 1e6)} | {o[0] / nb[0]:.1f}x |')
    for label, (cold, cached) in compile_s.items():
        print(f'\nnumba, {label}: cold compile {cold:.1f} s, from the on-disk cache '
              f'{cached:.2f} s')
    print(f'\nload average at the end {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
