"""
Benchmark law ``anticipating``: its control step, its planner, and runs with it.

Run:  python bench/bench_anticipation.py [--quick]

Side by side in one run, on config/anticipating.yaml (L = 1 ms):
* one control step of ``anticipating`` in worker mode (no planning in the step;
  plans computed outside the timed call and offered back, as the node will do)
  vs one step of ``proposed``, both replaying the same measured positions
  (per-step times: median, p99, max);
* the same step while a :class:`PlannerWorker` thread plans concurrently (the
  GIL is shared), with the default switch interval and with 0.2 ms;
* the planner's time per plan (``compute_plan`` on every request of the run);
* an offline run (T = 10 s) of each law, and a batch of B members of each.
"""

import argparse
import os
from pathlib import Path
import sys
import time

from machine import describe
import numpy as np

from tdectl_ros.core import build_controller, load_config, simulate, simulate_batch
from tdectl_ros.core.build import build_reference
from tdectl_ros.core.planning import compute_plan, PlannerWorker

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config' / 'anticipating.yaml'


def _percentiles(ns):
    us = np.asarray(ns, dtype=float) / 1e3
    return float(np.median(us)), float(np.percentile(us, 99)), float(us.max())


def _wait_until(deadline_ns):
    """Sleep, then spin, until ``perf_counter_ns() >= deadline_ns`` (pacing only)."""
    while True:
        left = deadline_ns - time.perf_counter_ns()
        if left <= 0:
            return
        if left > 300_000:
            time.sleep((left - 200_000) / 1e9)


def replay_steps(ctrl, cfg, q, u, *, worker=None, paced=False, node=False, taken=None):
    """
    Time each step of ``ctrl`` replaying positions ``q`` (``(K, n)``), in ns.

    For the anticipating law (worker mode) each request is planned outside the timed
    call: by ``compute_plan`` right away (its time is returned), or by ``worker``.
    ``paced``: start step ``k`` at ``k L`` of wall time, as a real-time loop does.
    ``node``: the node's path, ``Controller.step`` (inputs checked, reference evaluated
    by the law; one compiled call for both laws on numba) instead of ``step_arrays``
    with the reference evaluated outside; ``taken`` (a list) then gets the time of each
    ``take_request`` that returned a request (the node calls it after its publish).
    """
    ref = build_reference(cfg)
    L = cfg.control_period
    anticipating = ctrl.name == 'anticipating'
    if anticipating:
        ctrl.planning.inline = False
    ctrl.reset(0.0, q[0])
    times = np.empty(len(q), dtype=np.int64)
    grid = ref.evaluate(np.arange(len(q)) * L)
    applied = np.zeros(q.shape[1])
    plans = []
    start = time.perf_counter_ns()
    for k in range(len(q)):
        t = k * L
        if paced:
            _wait_until(start + int(round(t * 1e9)))
        t0 = time.perf_counter_ns()
        if node:
            ctrl.step(t, q[k], None, applied)
        else:
            ctrl.step_arrays(t, q[k], None, grid[0][k], grid[1][k], grid[2][k], applied)
        times[k] = time.perf_counter_ns() - t0
        applied = u[k]
        if anticipating:
            t1 = time.perf_counter_ns()
            req = ctrl.planning.take_request()
            if req is not None and taken is not None:
                taken.append(time.perf_counter_ns() - t1)
            if req is not None:
                if worker is None:
                    p0 = time.perf_counter()
                    ctrl.planning.offer(compute_plan(req))
                    plans.append(time.perf_counter() - p0)
                else:
                    worker.submit(req)
    return times, plans


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='3 s instead of 10 s, small batch')
    args = parser.parse_args(argv)
    cfg = load_config(CONFIG)
    T = 3.0 if args.quick else 10.0
    B = 8 if args.quick else 32
    print(describe())
    print(f'OPENBLAS_NUM_THREADS={os.environ.get("OPENBLAS_NUM_THREADS", "unset")}, '
          f'switch interval {sys.getswitchinterval() * 1e3:.1f} ms')
    sim = simulate(cfg, duration=T)
    q, u = sim.q, sim.u

    t_prop, _ = replay_steps(build_controller(cfg.with_params({'law': 'proposed'})), cfg, q, u)
    t_ant, plans = replay_steps(build_controller(cfg), cfg, q, u)
    p, a = _percentiles(t_prop), _percentiles(t_ant)
    print(f'control step, {len(q)} steps (median / p99 / max, us):')
    print(f'  proposed                         {p[0]:7.1f} {p[1]:7.1f} {p[2]:8.1f}')
    print(f'  anticipating (worker mode)       {a[0]:7.1f} {a[1]:7.1f} {a[2]:8.1f}'
          f'   ratio of medians {a[0] / p[0]:.2f}')
    taken = []
    n_p = _percentiles(replay_steps(build_controller(cfg.with_params({'law': 'proposed'})),
                                    cfg, q, u, node=True)[0])
    n_a = _percentiles(replay_steps(build_controller(cfg), cfg, q, u, node=True,
                                    taken=taken)[0])
    print('  the node path (Controller.step: inputs checked, reference evaluated by the law):')
    print(f'  proposed                         {n_p[0]:7.1f} {n_p[1]:7.1f} {n_p[2]:8.1f}')
    print(f'  anticipating (worker mode)       {n_a[0]:7.1f} {n_a[1]:7.1f} {n_a[2]:8.1f}'
          f'   ratio of medians {n_a[0] / n_p[0]:.2f}, of p99 {n_a[1] / n_p[1]:.2f}')
    tk = np.asarray(taken) / 1e3
    print(f'  take_request with a request (after the publish in a node): {tk.size} calls, '
          f'median {np.median(tk):.1f} us, max {tk.max():.1f} us')
    pl = np.asarray(plans) * 1e3
    print(f'planner: {len(pl)} plans, time per plan median {np.median(pl):.2f} ms, '
          f'p95 {np.percentile(pl, 95):.2f} ms, max {pl.max():.2f} ms '
          f'(install delay {cfg.anticipation.install_delay * 1e3:.0f} ms, one request every '
          f'{cfg.anticipation.replan_period * 1e3:.0f} ms)')
    print('at 1 kHz wall time (each step starts at k L; median / p99 / max, us):')
    t_pp, _ = replay_steps(build_controller(cfg.with_params({'law': 'proposed'})), cfg, q, u,
                           paced=True)
    pp = _percentiles(t_pp)
    print(f'  proposed                                       {pp[0]:7.1f} {pp[1]:7.1f} '
          f'{pp[2]:8.1f}')
    t_ap, _ = replay_steps(build_controller(cfg), cfg, q, u, paced=True)
    ap = _percentiles(t_ap)
    print(f'  anticipating, plans computed between steps     {ap[0]:7.1f} {ap[1]:7.1f} '
          f'{ap[2]:8.1f}')
    old = sys.getswitchinterval()
    for interval in (old, 2e-4):
        sys.setswitchinterval(interval)
        try:
            ctrl = build_controller(cfg)
            with PlannerWorker(ctrl.planning.offer) as worker:
                t_w, _ = replay_steps(ctrl, cfg, q, u, worker=worker, paced=True)
            w = _percentiles(t_w)
            print(f'  anticipating, planner thread, switch {interval * 1e3:.1f} ms  '
                  f'{w[0]:7.1f} {w[1]:7.1f} {w[2]:8.1f}   plans late {ctrl.stats.late} of '
                  f'{ctrl.stats.requests}')
        finally:
            sys.setswitchinterval(old)

    runs = {}
    for law in ('proposed', 'anticipating'):
        c = cfg.with_params({'law': law})
        t0 = time.perf_counter()
        simulate(c, duration=T)
        runs[law] = time.perf_counter() - t0
    print(f'offline run T = {T:g} s: proposed {runs["proposed"]:.3f} s, anticipating '
          f'{runs["anticipating"]:.3f} s (ratio {runs["anticipating"] / runs["proposed"]:.1f})')
    rng = np.random.default_rng(0)
    members = [cfg.with_params({'plant.masses': [2.0 * s1, 0.85 * s2],
                                'disturbance.scale': float(d)})
               for s1, s2, d in zip(rng.uniform(0.8, 1.2, B), rng.uniform(0.8, 1.2, B),
                                    rng.uniform(0.0, 1.5, B))]
    batch = {}
    for law in ('proposed', 'anticipating'):
        t0 = time.perf_counter()
        simulate_batch([m.with_params({'law': law}) for m in members], duration=T)
        batch[law] = time.perf_counter() - t0
    print(f'batch of {B} x {T:g} s: proposed {batch["proposed"]:.2f} s, anticipating '
          f'{batch["anticipating"]:.2f} s (ratio {batch["anticipating"] / batch["proposed"]:.1f});'
          f' 200 members would take ~{batch["anticipating"] * 200 / B / 60:.0f} min')
    return 0


if __name__ == '__main__':
    sys.exit(main())
