"""
Benchmark of the tuning back ends (``tdectl tune``, ``tdectl study``).

On ``config/recommended.yaml`` (10 s at L = 1 ms), ``C`` candidate gain sets
(drawn in the search space around the recommended gains, all admissible)
x ``K = 8`` perturbed plants, as ``tdectl tune`` evaluates them:

(a) cost per candidate against the chunk size (members per ``simulate_batch``
    call), in process: wall and CPU time per candidate;
(b) candidates per second in process, on a local Dask cluster of 1 worker and
    of 2 workers (chunk size 32), with the CPU time the chunks took where
    they ran and the results checked equal to the in-process ones;
(c) the start of a local cluster of 2 workers: each worker's numba warm-up
    from the on-disk cache, and cold (an empty ``NUMBA_CACHE_DIR``: every
    kernel compiled);
(d) the machine's own ceiling for two processes, without Dask: the chunks of
    (b) on a ``ProcessPoolExecutor`` of 1 and of 2 processes (warmed up first).

The load average is printed before and after each part: the machine is shared.

    python bench/bench_tune.py            # about 8 min on 2 cores
    python bench/bench_tune.py --quick    # 2 s runs, fewer candidates
"""

import argparse
import os
from pathlib import Path
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import describe  # noqa: E402

import numpy as np  # noqa: E402, I100

ROOT = Path(__file__).resolve().parents[1]


def _load() -> str:
    return '/'.join(f'{v:.2f}' for v in os.getloadavg())


def _members(cfg, count, robust, seed=0):
    """Return ``count`` admissible candidates x ``robust`` plants, as tune builds them."""
    from tdectl_ros.tuning.space import reference_workspace, Region, search_space, uses_mbar
    from tdectl_ros.tuning.variations import draw_variations, parse_vary
    grid, lo, hi = reference_workspace(cfg)
    region = Region(0.9, grid, lo, hi, uses_mbar(cfg.law))
    space = search_space(cfg, workspace=grid)
    rng = np.random.default_rng(seed)
    x0 = space.encode(cfg)
    cands = []
    while len(cands) < count:
        c = space.candidate(np.clip(x0 + 0.1 * rng.standard_normal(x0.size), 0.0, 1.0), cfg,
                            region)
        if c.admissible:
            cands.append(c)
    plants = draw_variations(cfg, parse_vary('plant,disturbance'), robust, seed)
    return [{**c.overrides, **p.overrides} for c in cands for p in plants]


def _timed(runner, chunks):
    t0, c0 = time.perf_counter(), time.process_time()
    results = runner.run(chunks)
    return results, time.perf_counter() - t0, time.process_time() - c0


def main(argv=None) -> int:
    """Run the benchmark and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='2 s runs, fewer candidates')
    parser.add_argument('--parts', default='abcd', help='which parts to run (default abcd)')
    args = parser.parse_args(argv)
    from tdectl_ros.core import load_config
    from tdectl_ros.tuning.backends import InProcessRunner
    from tdectl_ros.tuning.chunks import DEFAULT_CHUNK_SIZE, plan_chunks
    cfg = load_config(ROOT / 'config' / 'recommended.yaml')
    T = 2.0 if args.quick else 10.0
    robust = 8
    print(describe())
    print(f'recommended.yaml, {T:g} s at L = 1 ms, K = {robust} plants per candidate')

    local = InProcessRunner()
    if 'a' in args.parts:
        _chunk_sizes(cfg, local, T, robust, args.quick)
    count = 16 if args.quick else 64
    members = _members(cfg, count, robust, seed=1)
    chunks, _ = plan_chunks(cfg, members, chunk_size=DEFAULT_CHUNK_SIZE, duration=T,
                            settle=1.0)
    if 'b' in args.parts:
        _back_ends(local, chunks, count, robust)
    if 'c' in args.parts:
        _warm_up()
    if 'd' in args.parts:
        _pool(chunks, count)
    print(f'load at the end: {_load()}')
    return 0


def _chunk_sizes(cfg, local, T, robust, quick):
    """Part (a): cost per candidate against the chunk size, in process."""
    from tdectl_ros.tuning.chunks import plan_chunks
    count = 8 if quick else 32
    members = _members(cfg, count, robust)
    sizes = (1, 2, 4, 8, 16, 32, 64, 128) if not quick else (1, 8, 32)
    print(f'\n(a) in process, {count} candidates x {robust} plants, load {_load()}')
    print('| chunk size | chunks | wall per candidate | CPU per candidate |')
    print('|---|---|---|---|')
    reference = None
    for size in sizes:
        chunks, _ = plan_chunks(cfg, members, chunk_size=size, duration=T, settle=1.0)
        results, wall, cpu = _timed(local, chunks)
        print(f'| {size} | {len(chunks)} | {wall / count * 1e3:.0f} ms | '
              f'{cpu / count * 1e3:.0f} ms |', flush=True)
        flat = np.concatenate([r.metrics['rmse_settled'] for r in results])
        if reference is None:
            reference = flat
        assert np.array_equal(reference, flat), 'chunking changed a result'
    print(f'load after (a): {_load()}')


def _back_ends(local, chunks, count, robust):
    """Part (b): in process, 1 and 2 local Dask workers."""
    from tdectl_ros.tuning.backends import open_runner
    from tdectl_ros.tuning.chunks import DEFAULT_CHUNK_SIZE
    print(f'\n(b) {count} candidates x {robust} plants in {len(chunks)} chunks of '
          f'{DEFAULT_CHUNK_SIZE}, load {_load()}')
    print('| back end | wall | candidates/s | CPU in the chunks | start (warm-up per worker) |')
    print('|---|---|---|---|---|')
    base, wall, _ = _timed(local, chunks)
    base_cpu = sum(r.cpu_seconds for r in base)
    print(f'| in process | {wall:.1f} s | {count / wall:.2f} | {base_cpu:.1f} s | - |',
          flush=True)
    walls = {}
    for workers in (1, 2):
        with open_runner(workers=workers) as runner:
            start = runner.start_seconds
            warm = ', '.join(f'{s:.1f}' for s in runner.warm_up_seconds.values())
            results, wall, _ = _timed(runner, chunks)
        walls[workers] = wall
        cpu = sum(r.cpu_seconds for r in results)
        for a, b in zip(base, results):
            assert np.array_equal(a.metrics['rmse_settled'], b.metrics['rmse_settled'])
        print(f'| Dask, {workers} worker(s) | {wall:.1f} s | {count / wall:.2f} | {cpu:.1f} s '
              f'| {start:.1f} s ({warm} s) |', flush=True)
    print(f'2 workers / 1 worker: {walls[1] / walls[2]:.2f}x; results equal to in process; '
          f'load after (b): {_load()}')


def _warm_up():
    """Part (c): the start of a 2-worker cluster, numba from its cache and cold."""
    from tdectl_ros.tuning.backends import open_runner
    print(f'\n(c) start of a local cluster of 2 workers, load {_load()}')
    for label in ('from the on-disk cache', 'cold (empty NUMBA_CACHE_DIR)'):
        old = os.environ.get('NUMBA_CACHE_DIR')
        with tempfile.TemporaryDirectory() as tmp:
            if label.startswith('cold'):
                os.environ['NUMBA_CACHE_DIR'] = tmp
            try:
                with open_runner(workers=2) as runner:
                    warm = ', '.join(f'{s:.1f}' for s in runner.warm_up_seconds.values())
                    print(f'{label}: ready in {runner.start_seconds:.1f} s, warm-up per worker '
                          f'{warm} s', flush=True)
            finally:
                if old is None:
                    os.environ.pop('NUMBA_CACHE_DIR', None)
                else:
                    os.environ['NUMBA_CACHE_DIR'] = old


def _pool(chunks, count):
    """Part (d): the same chunks on 1 and 2 plain processes (the machine's ceiling)."""
    print(f'\n(d) the chunks of (b) on a ProcessPoolExecutor (no Dask), load {_load()}')
    from concurrent.futures import ProcessPoolExecutor
    from tdectl_ros.tuning.chunks import evaluate_chunk
    pool_walls = {}
    for workers in (1, 2):
        with ProcessPoolExecutor(max_workers=workers) as pool:
            list(pool.map(evaluate_chunk, chunks[:workers]))        # warm up every process
            t0 = time.perf_counter()
            results = list(pool.map(evaluate_chunk, chunks))
            pool_walls[workers] = time.perf_counter() - t0
        cpu = sum(r.cpu_seconds for r in results)
        print(f'{workers} process(es): {pool_walls[workers]:.1f} s wall, '
              f'{count / pool_walls[workers]:.2f} candidates/s, {cpu:.1f} s CPU in the chunks',
              flush=True)
    print(f'2 processes / 1 process: {pool_walls[1] / pool_walls[2]:.2f}x')


if __name__ == '__main__':
    sys.exit(main())
