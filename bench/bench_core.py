"""
Benchmark the control core on its three backends, side by side in one run.

Run:  python bench/bench_core.py [--quick]

Backends (tdectl_ros.core.backend): ``numpy`` (the reference implementation),
``python`` (the scalar kernels in CPython) and ``numba`` (the same kernels
compiled; skipped with a note when numba is not installed).  Measured:

* numba's compile time (a cold cache in a fresh process) and its warm-up
  from the on-disk cache (another fresh process);
* one ``Controller.step`` of every law, 2 joints (``config/recommended.yaml``;
  input validation and the reference included), median of 5 blocks;
* the paper's case 1 offline (T = 10 s, L = 0.1 ms: 100 000 steps, RK4);
* a batch of 256 configurations x 10 s at L = 1 ms (``simulate_batch``);
* how far the kernel results are from numpy's, and, for scale, how far a
  one-ulp change of ``q0`` moves the numba result itself.

Ratios are against the numpy backend in the same run.  Every time is given
as wall time and as this process's CPU time (``time.process_time``): on a
machine shared with other jobs the wall time also counts the time the
process waited for a core, the CPU time does not.
"""

import argparse
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

from machine import describe
import numpy as np

from tdectl_ros.core import build_controller, load_config, simulate, simulate_batch
from tdectl_ros.core.backend import numba_module
from tdectl_ros.core.fastpath import LAW_KERNELS
from tdectl_ros.core.laws import LAW_NAMES as LAWS

ROOT = Path(__file__).resolve().parents[1]
WARM_UP = ('import time; t0 = time.perf_counter(); from tdectl_ros.core import backend; '
           'backend.warm_up("numba"); print(time.perf_counter() - t0)')


def numba_warm_up_seconds():
    """Return (cold compile s, cached load s), each measured in a fresh process."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        runs = [float(subprocess.run([sys.executable, '-c', WARM_UP], env=env, check=True,
                                     capture_output=True, text=True).stdout)
                for _ in range(2)]
    return runs[0], runs[1]


def time_steps(ctrl, qs, blocks=5):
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


def timed(fn):
    """Return ((wall s, CPU s), result) of one call."""
    t0, c0 = time.perf_counter(), time.process_time()
    result = fn()
    return (time.perf_counter() - t0, time.process_time() - c0), result


def fmt_times(pair, unit=1.0, digits=2):
    """Format (wall, CPU) as ``wall (CPU)``."""
    return f'{pair[0] * unit:.{digits}f} ({pair[1] * unit:.{digits}f})'


def ratios(base, pair):
    """Format the ratios of wall and CPU times against ``base``."""
    return f'{base[0] / pair[0]:.1f}x ({base[1] / pair[1]:.1f}x)'


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('--quick', action='store_true')
    args = parser.parse_args()
    rec = load_config(ROOT / 'config' / 'recommended.yaml')
    case1 = load_config(ROOT / 'config' / 'paper_case1.yaml')
    have_numba = numba_module() is not None
    backends = ('numpy', 'python', 'numba') if have_numba else ('numpy', 'python')
    print(describe())
    print(f'command: python bench/bench_core.py{" --quick" if args.quick else ""}')
    if not have_numba:
        print('numba is not installed: pip install "tdectl_ros[fast]" (numba rows skipped)')
    else:
        cold, cached = numba_warm_up_seconds()
        print(f'| numba warm_up(), fresh process | cold cache (compile) {cold:.1f} s | '
              f'on-disk cache {cached:.2f} s |')

    # (a) one Controller.step of every law
    n = 2000 if args.quick else 20000
    rng = np.random.default_rng(0)
    qs = 0.55 + 1e-3 * rng.standard_normal((n, 2))
    print('\nwall time (CPU time) in each cell')
    print('| law | ' + ' | '.join(f'{b} us/step' for b in backends) + ' | ' +
          ' | '.join(f'{b} vs numpy' for b in backends[1:]) + ' |')
    for law in [law for law in LAWS if law in LAW_KERNELS]:     # composed laws: not timed
        cfg = rec.with_params({'law': law, 'options.gravity_compensation': True})
        times = {}
        for b in backends:
            ctrl = build_controller(cfg, backend=b)
            assert ctrl.backend == b, (law, b, ctrl.backend)
            steps = qs[: n // 10] if b == 'numpy' else qs      # numpy: fewer calls, same median
            times[b] = time_steps(ctrl, steps)
        print(f'| {law} | ' + ' | '.join(fmt_times(times[b], 1e6) for b in backends) + ' | ' +
              ' | '.join(ratios(times['numpy'], times[b]) for b in backends[1:]) + ' |')

    # (b) paper case 1 offline
    T = 1.0 if args.quick else 10.0
    steps = int(round(T / case1.control_period))
    runs = {b: timed(lambda b=b: simulate(case1, duration=T, backend=b)) for b in backends}
    print(f'\n| paper case 1 offline, {steps} steps at L = 0.1 ms | ' +
          ' | '.join(f'{b} {fmt_times(runs[b][0])} s' for b in backends) + ' | ' +
          ' | '.join(f'{b} {ratios(runs["numpy"][0], runs[b][0])}' for b in backends[1:]) +
          ' |')
    ref = runs['numpy'][1]
    for b in backends[1:]:
        r = runs[b][1]
        print(f'|   {b} vs numpy | max |dq| {np.max(np.abs(r.q - ref.q)):.2e} rad | '
              f'max |du| {np.max(np.abs(r.u - ref.u)):.2e} N m |')
    last = backends[-1]
    q0 = np.nextafter(np.array(case1.simulation.q0), np.inf)
    ulp = simulate(case1.with_params({'simulation.q0': q0.tolist()}), duration=T, backend=last)
    print(f'|   {last} with q0 + 1 ulp vs {last} | max |dq| '
          f'{np.max(np.abs(ulp.q - runs[last][1].q)):.2e} rad | '
          f'max |du| {np.max(np.abs(ulp.u - runs[last][1].u)):.2e} N m |')
    rec_runs = {b: simulate(rec, duration=T, backend=b) for b in backends}
    for b in backends[1:]:
        print(f'|   recommended.yaml {T:g} s, {b} vs numpy | max |dq| '
              f'{np.max(np.abs(rec_runs[b].q - rec_runs["numpy"].q)):.2e} rad | max |du| '
              f'{np.max(np.abs(rec_runs[b].u - rec_runs["numpy"].u)):.2e} N m |')

    # (c) batch
    B = 32 if args.quick else 256
    Tb = 1.0 if args.quick else 10.0
    rng = np.random.default_rng(42)
    configs = [rec.with_params({'gains.k2': [float(k), float(k)], 'gains.j': [float(j)] * 2})
               for k, j in zip(rng.uniform(5, 40, B), rng.uniform(20, 200, B))]
    batch_backends = [b for b in backends if b != 'python']
    bruns = {b: timed(lambda b=b: simulate_batch(configs, duration=Tb, backend=b))
             for b in batch_backends}
    print(f'\n| batch {B} x {Tb:g} s at L = 1 ms | ' +
          ' | '.join(f'{b} {fmt_times(bruns[b][0])} s' for b in batch_backends) + ' | ' +
          ' | '.join(f'{b} {ratios(bruns["numpy"][0], bruns[b][0])}'
                     for b in batch_backends[1:]) + ' |')
    for b in batch_backends[1:]:
        print(f'|   {b} vs numpy | max |dq| '
              f'{np.max(np.abs(bruns[b][1].q - bruns["numpy"][1].q)):.2e} rad |')
    print(f'\nload average at the end {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
