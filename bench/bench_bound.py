"""
Benchmark of ``tdectl bound`` on the paper's case 1 (10 s, L = 0.1 ms).

In one run, each solve built from scratch (``compute_bound``):

* the 10 s horizon at torque grids of 10 ms (the reference), 20 ms and 5 ms,
  with the ratio of each to the 10 ms solve;
* a 4 s horizon at 10 ms with the NLP's derivatives as CasADi derives them
  from the mapped MX graph (the baseline) and as this package assembles
  them from per-interval SX blocks, side by side;
* a 4 s horizon at 10 ms, built once and solved twice: the paper's plant,
  then masses +10 % and limits [-15, 14] N m on the same built solver (what
  a Monte-Carlo study pays per draw).

Every line gives build time, IPOPT time, the total wall time of the call
(build + solve + the replay through the core Plant), iterations and the
verified RMSE over t >= 2 s.  ``--jit`` adds the 4 s pair with CasADi's C compilation.

    python bench/bench_bound.py            # about 15 min on 2 cores
    python bench/bench_bound.py --quick    # L = 1 ms instead of 0.1 ms
"""

import argparse
from pathlib import Path
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import describe  # noqa: E402


def _line(label, r, total, build=None):
    s = r.status
    build = s.build_time if build is None else build
    j = r.rmse['from_2s']
    rmse = '   n/a   n/a' if j[0] != j[0] else f'{j[0]:.4f} {j[1]:.4f}'
    return (f'{label:34s} build {build:6.1f} s  solve {s.solve_time:6.1f} s  '
            f'total {total:6.1f} s  {s.iterations:3d} it  {s.return_status:16s}  '
            f'RMSE t>=2 s {rmse}')


def _casadi_derivatives_solver(cfg, *, grid, duration):
    """
    Build the same NLP with CasADi's own derivatives of the mapped MX graph (the baseline).

    This is how ``tdectl_ros.bound`` built it before its per-interval SX
    derivative blocks: ``nlpsol`` differentiates the MX expression itself.
    """
    import casadi as ca

    from tdectl_ros.bound.dynamics import symbolic_model
    from tdectl_ros.bound.solver import _interval_function, bound_layout, BoundSolver
    from tdectl_ros.bound.solver import SolverOptions
    from tdectl_ros.core import build_model

    t0 = time.perf_counter()
    lay = bound_layout(cfg, grid=grid, duration=duration)
    sym = symbolic_model(build_model(cfg))
    n, M, N, S = lay.n_joints, lay.periods, lay.intervals, lay.substeps
    n_p = sym.parameters().size
    mapped = _interval_function(ca, lay, sym, n_p).map(N)
    X = ca.MX.sym('X', 2 * n, N + 1)
    U = ca.MX.sym('U', n, N)
    D = ca.MX.sym('D', n, N * M * (2 * S + 1))
    Y = ca.MX.sym('Y', n, N * M)
    P = ca.MX.sym('P', n_p)
    x_end, sq_err = mapped(X[:, :N], U, D, Y, P)
    w = ca.vertcat(ca.vec(X), ca.vec(U))
    p = ca.vertcat(ca.vec(D), ca.vec(Y), P)
    options = SolverOptions()
    nlp = ca.nlpsol('baseline', 'ipopt', {'x': w, 'p': p, 'f': ca.sum1(ca.sum2(sq_err)),
                                          'g': ca.vec(X[:, 1:] - x_end)}, options.ipopt())
    errors = ca.Function('errors', [w, p], [sq_err])
    return BoundSolver(lay, sym.structure, int(n_p), options, time.perf_counter() - t0, nlp,
                       errors)


def main(argv=None) -> int:
    """Run the benchmark and print the results."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--quick', action='store_true', help='L = 1 ms (10x fewer steps)')
    parser.add_argument('--jit', action='store_true', help='also time the 4 s pair with jit')
    parser.add_argument('--grids', type=float, nargs='+', default=[0.01, 0.02, 0.005])
    args = parser.parse_args(argv)

    from tdectl_ros.bound import BoundSolver, compute_bound, SolverOptions
    from tdectl_ros.core import load_config

    root = Path(__file__).resolve().parent.parent
    overrides = {'control_period': 0.001} if args.quick else {}
    cfg = load_config(root / 'config' / 'paper_case1.yaml', overrides)
    print(describe())
    print(f'paper_case1.yaml, L = {cfg.control_period * 1e3:g} ms, T = 10 s', flush=True)
    totals = {}
    for grid in args.grids:
        t0 = time.perf_counter()
        r = compute_bound(cfg, grid=grid)
        totals[grid] = time.perf_counter() - t0
        print(_line(f'10 s, grid {grid * 1e3:g} ms', r, totals[grid]), flush=True)
    ref = args.grids[0]
    for grid in args.grids[1:]:
        print(f'  grid {grid * 1e3:g} ms / {ref * 1e3:g} ms: total '
              f'{totals[grid] / totals[ref]:.2f}x')

    base = _casadi_derivatives_solver(cfg, grid=0.01, duration=4.0)
    t0 = time.perf_counter()
    rb = compute_bound(cfg, solver=base)
    t_base = time.perf_counter() - t0
    print(_line('4 s, 10 ms, CasADi MX derivatives', rb, t_base + base.build_time,
                base.build_time), flush=True)
    new = BoundSolver.for_config(cfg, grid=0.01, duration=4.0)
    t0 = time.perf_counter()
    rn = compute_bound(cfg, solver=new)
    t_new = time.perf_counter() - t0
    print(_line('4 s, 10 ms, SX derivative blocks', rn, t_new + new.build_time,
                new.build_time), flush=True)
    print(f'  IPOPT time baseline / blocks: {rb.status.solve_time / rn.status.solve_time:.2f}x, '
          f'build {base.build_time / new.build_time:.1f}x, same objective to '
          f'{abs(rb.objective / rn.objective - 1.0):.1e}')

    varied = cfg.with_params({'plant.masses': [2.2, 0.935], 'limits.effort_min': [-15.0, -15.0],
                              'limits.effort_max': [14.0, 14.0]})
    for jit in ([False, True] if args.jit else [False]):
        opts = SolverOptions(jit=jit)
        tag = ' (jit)' if jit else ''
        t0 = time.perf_counter()
        solver = BoundSolver.for_config(cfg, grid=0.01, duration=4.0, options=opts)
        build = time.perf_counter() - t0
        t0 = time.perf_counter()
        r = compute_bound(cfg, solver=solver)
        first = time.perf_counter() - t0
        print(_line(f'4 s, grid 10 ms, new solver{tag}', r, first + build, build), flush=True)
        t0 = time.perf_counter()
        r2 = compute_bound(varied, solver=solver)
        again = time.perf_counter() - t0
        print(_line(f'4 s, reused solver, varied{tag}', r2, again), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
