"""
Benchmark of the bag analysis on a 10-minute, 1 kHz closed-loop bag.

The bag is written synthetically (:func:`tdectl_ros.analysis.synth.write_sim_bag`)
from a 60 s simulation of ``config/recommended.yaml`` repeated end to end
(``--minutes`` x 60 s; four topics, 2.4 million messages for 10 min).
Timed, each the best of ``--repeat`` runs:

* ``rosbags read only``: iterating the raw messages with rosbags' Reader (the
  floor: storage access, no decoding);
* ``naive``: :func:`read_bag` with ``vectorised=False``, every message
  deserialised by the rosbags typestore (the baseline);
* ``vectorised``: :func:`read_bag` as ``tdectl analyze`` uses it;
* then series alignment + metrics, and ``tdectl analyze --no-plots`` as a whole.

    python bench/bench_analyze.py --minutes 10
"""

import argparse
from dataclasses import replace
from pathlib import Path
import sys
import tempfile
import time

import numpy as np


def _best(func, repeat):
    best = float('inf')
    for _ in range(repeat):
        t0 = time.perf_counter()
        func()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None) -> int:
    """Run the benchmark and print a table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--minutes', type=float, default=10.0)
    parser.add_argument('--repeat', type=int, default=2)
    args = parser.parse_args(argv)

    from rosbags.rosbag2 import Reader

    from tdectl_ros.analysis.bag import read_bag
    from tdectl_ros.analysis.report import aligned_series, bag_metrics
    from tdectl_ros.cli import main as tdectl
    from tdectl_ros.analysis.synth import write_sim_bag
    from tdectl_ros.core import load_config, simulate

    root = Path(__file__).resolve().parent.parent
    base = simulate(load_config(root / 'config' / 'recommended.yaml'), duration=60.0)
    reps = max(1, int(round(args.minutes)))
    K = base.t.size * reps
    tile = lambda a: np.concatenate([a] * reps, axis=0)  # noqa: E731
    big = replace(base, t=np.arange(K) * base.period, q=tile(base.q), qd=tile(base.qd),
                  tau_cmd=tile(base.tau_cmd), u=tile(base.u), saturated=tile(base.saturated),
                  diagnostics={k: tile(v) for k, v in base.diagnostics.items()})
    bag = Path(tempfile.mkdtemp(prefix='bench_ana_')) / 'run'
    t0 = time.perf_counter()
    write_sim_bag(big, bag)
    t_write = time.perf_counter() - t0
    size = sum(f.stat().st_size for f in bag.iterdir())

    def plain():
        with Reader(bag) as reader:
            for _ in reader.messages():
                pass

    t_plain = _best(plain, args.repeat)
    t_naive = _best(lambda: read_bag(bag, vectorised=False), 1)
    t_fast = _best(lambda: read_bag(bag), args.repeat)
    data = read_bag(bag)
    t_metrics = _best(lambda: bag_metrics(aligned_series(data)), args.repeat)
    t_cli = _best(lambda: tdectl(['analyze', str(bag), '--no-plots']), 1)
    t_plots = _best(lambda: tdectl(['analyze', str(bag), '--output', str(bag.parent / 'figs')]), 1)
    print(f'\nbag: {K} steps ({K * base.period / 60:.1f} min at 1 kHz), 4 topics, '
          f'{4 * K} messages, {size / 2**20:.0f} MiB (written in {t_write:.1f} s)')
    rows = [('rosbags read only (no decoding)', t_plain),
            ('naive: read_bag(vectorised=False)', t_naive),
            ('vectorised: read_bag()', t_fast),
            ('align + metrics', t_metrics),
            ('tdectl analyze --no-plots (total)', t_cli),
            ('tdectl analyze with 5 figures (total)', t_plots)]
    for label, t in rows:
        print(f'{label:40s} {t:8.2f} s')
    print(f'decode speed-up naive / vectorised: {t_naive / t_fast:.1f}x; '
          f'vectorised / read-only floor: {t_fast / t_plain:.2f}x')
    return 0


if __name__ == '__main__':
    sys.exit(main())
