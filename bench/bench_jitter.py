"""
Stamp jitter against the control loop: chattering with and without the stamp grid.

Run:  python bench/bench_jitter.py [--duration 10] [--jitter 0.3e-3] [--seed 3]

The ROS-free ``ControlLoop`` closes the loop on the core's simulated arm (the
same ``Plant`` as ``tdectl simulate``), driven by a fake clock: every period the
arm is sampled, the sample is stamped with the true time plus a uniform jitter
of +-``jitter`` s (what a normal PC adds when it stamps a driver's messages),
and the loop steps the law.  Side by side, same seed: no jitter; jitter with the
stamp grid (``loop.jitter_tolerance`` 0.45, the default); jitter with the grid
off (0.0, the law differences the raw stamps); and jitter with 5 % of the
samples lost.  Reported per joint: the chattering index (total variation of the
applied torque per second, ``core.metrics``), the fraction of saturated steps
and the RMSE after 1 s, and their ratio to the jitter-free run.
"""

import argparse
import sys

from machine import describe
import numpy as np

from tdectl_ros.core import build_disturbance, build_model, Config, Plant
from tdectl_ros.loop import ActionKind, ControlLoop, Sample

MS = 1_000_000


def run(cfg: Config, steps: int, jitter_ns: np.ndarray, lost: np.ndarray):
    plant = Plant(build_model(cfg), cfg.torque_limits, build_disturbance(cfg),
                  cfg.control_period, cfg.simulation.substeps)
    loop = ControlLoop(cfg)
    loop.activate()
    q = np.array(cfg.simulation.q0, dtype=float)
    qd = np.array(cfg.simulation.qd0, dtype=float)
    applied = np.zeros(2)
    u_hist, err, sat = [], [], []
    period = loop.settings.period_ns
    for k in range(steps):
        now = k * period
        if not lost[k]:
            loop.on_sample(Sample(q.copy(), qd.copy(), applied.copy(),
                                  now + int(jitter_ns[k]), now))
        action = loop.tick(now)
        if action.publishes:
            applied = plant.limits.clip(action.u)
        if action.kind is ActionKind.STEP:
            u_hist.append(action.u)
            err.append(action.result.diagnostics['error'] if k * 1e-3 >= 1.0 else None)
            sat.append(action.result.saturated)
        q, qd = plant.step(k * cfg.control_period, q, qd, applied)
    u = np.array(u_hist)
    chat = np.abs(np.diff(u, axis=0)).sum(axis=0) / (len(u) * cfg.control_period)
    e = np.array([x for x in err if x is not None]).reshape(-1, 2)
    rmse = np.sqrt(np.mean(e ** 2, axis=0)) if len(e) else np.full(2, np.nan)
    c = loop.state.counters.as_dict()
    counts = ', '.join(f'{k} {v}' for k, v in c.items() if v and k != 'saturated_steps')
    return chat, np.mean(sat, axis=0), rmse, counts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--jitter', type=float, default=0.3e-3, help='+- s')
    ap.add_argument('--seed', type=int, default=3)
    args = ap.parse_args(argv)
    print(describe())
    base = Config().with_params({'simulation.duration': args.duration})
    steps = int(round(args.duration / base.control_period))
    rng = np.random.default_rng(args.seed)
    jitter = rng.uniform(-args.jitter, args.jitter, size=steps) * 1e9
    none = np.zeros(steps, dtype=bool)
    lost = rng.random(steps) < 0.05
    cases = [
        ('no jitter', base, np.zeros(steps), none),
        (f'+-{args.jitter * 1e3:g} ms, grid on (default)', base, jitter, none),
        (f'+-{args.jitter * 1e3:g} ms, grid off', base.with_params(
            {'loop.jitter_tolerance': 0.0}), jitter, none),
        (f'+-{args.jitter * 1e3:g} ms and 5 % of samples lost, grid on', base, jitter, lost),
    ]
    rows = []
    for label, cfg, jit, drop in cases:
        rows.append((label,) + run(cfg, steps, jit, drop))
    ref = rows[0]
    print(f'recommended.yaml, L = 1 ms, T = {args.duration:g} s, seed {args.seed}')
    print('| case | chattering j1, j2 [N m/s] | x no jitter | saturated steps j1, j2 | '
          'RMSE after 1 s j1, j2 [rad] | loop counters |')
    print('|---|---|---|---|---|---|')
    for label, chat, sat, rmse, counts in rows:
        ratio = chat / ref[1]
        print(f'| {label} | {chat[0]:.0f}, {chat[1]:.0f} | {ratio[0]:.2f}, {ratio[1]:.2f} | '
              f'{100 * sat[0]:.1f} %, {100 * sat[1]:.1f} % | {rmse[0]:.4f}, {rmse[1]:.4f} | '
              f'{counts} |')
    print('(chattering and saturation over the steps the law made; RMSE over its steps '
          'after 1 s, nan when it made none)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
