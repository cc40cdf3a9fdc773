"""
Benchmark of the bag integrity checks: chunk CRCs, the damage-tolerant scan, recovery.

One synthetic closed-loop bag (:func:`tdectl_ros.analysis.synth.write_sim_bag`,
a 60 s simulation of ``config/recommended.yaml`` repeated ``--minutes``
times, four topics at 1 kHz) is written twice, with chunk CRCs (as the
recorder and the writer now do) and without (rosbags' default).  Timed side
by side, each the best of ``--repeat`` runs, alternating the two bags (and
which of them goes first):

* writing the bag (the CRC costs one ``zlib.crc32`` per chunk);
* ``read_bag()`` (rosbags verifies each chunk's CRC when there is one);
* ``McapScan`` over the whole file (what ``--recover`` and the error
  diagnosis read);
* ``recover()``: with CRCs the messages of verified chunks are copied as
  they are; without, each is decoded once by the typestore to drop what
  does not decode.

    python bench/bench_bag_integrity.py --minutes 2
"""

import argparse
from dataclasses import replace
from pathlib import Path
import shutil
import sys
import tempfile
import time

from machine import describe    # bench/ is the script's directory, first on sys.path
import numpy as np


def _time(func) -> float:
    t0 = time.perf_counter()
    func()
    return time.perf_counter() - t0


def main(argv=None) -> int:
    """Run the benchmark and print a table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--minutes', type=float, default=2.0)
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args(argv)

    from tdectl_ros.bagio import McapScan
    from tdectl_ros.analysis.bag import read_bag, recover
    from tdectl_ros.analysis.synth import write_sim_bag
    from tdectl_ros.core import load_config, simulate

    print(describe())
    root = Path(__file__).resolve().parent.parent
    base = simulate(load_config(root / 'config' / 'recommended.yaml'), duration=60.0)
    reps = max(1, int(round(args.minutes)))
    K = base.t.size * reps
    tile = lambda a: np.concatenate([a] * reps, axis=0)  # noqa: E731
    big = replace(base, t=np.arange(K) * base.period, q=tile(base.q), qd=tile(base.qd),
                  tau_cmd=tile(base.tau_cmd), u=tile(base.u), saturated=tile(base.saturated),
                  diagnostics={k: tile(v) for k, v in base.diagnostics.items()})
    tmp = Path(tempfile.mkdtemp(prefix='bench_integrity_'))
    times = {key: {True: [], False: []} for key in ('write', 'read', 'scan', 'recover')}
    bags = {}
    try:
        for r in range(args.repeat):
            for crc in ((True, False) if r % 2 == 0 else (False, True)):
                bag = tmp / f'{"crc" if crc else "nocrc"}{r}'
                times['write'][crc].append(_time(lambda: write_sim_bag(big, bag,
                                                                       chunk_crcs=crc)))
                bags[crc] = bag
                times['read'][crc].append(_time(lambda: read_bag(bag)))
                mcap = next(bag.glob('*.mcap'))
                times['scan'][crc].append(_time(lambda: sum(1 for _ in McapScan(mcap))))
                dst = tmp / f'rec{r}{crc}'
                times['recover'][crc].append(_time(lambda: recover(bag, dst)))
                shutil.rmtree(dst)
                if r < args.repeat - 1:
                    shutil.rmtree(bag)
        size = sum(f.stat().st_size for f in bags[True].iterdir())
        print(f'bag: {K} steps ({K * base.period / 60:.1f} min at 1 kHz), 4 topics, '
              f'{4 * K} messages, {size / 2**20:.0f} MiB; best of {args.repeat}')
        print(f'{"":34s} {"with CRCs":>10s} {"no CRCs":>10s} {"ratio":>7s}')
        labels = {'write': 'write_sim_bag', 'read': 'read_bag() (all four topics)',
                  'scan': 'McapScan, whole file', 'recover': 'recover()'}
        for key, label in labels.items():
            a, b = min(times[key][True]), min(times[key][False])
            print(f'{label:34s} {a:9.2f}s {b:9.2f}s {a / b:7.2f}')
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
