"""
Benchmark of ``tdectl reproduce``: this tree against a baseline git revision, side by side.

Each variant runs the whole command in a fresh interpreter (figures included,
output into a temporary folder); the baseline is the tree of ``--baseline``
exported with ``git archive`` and run from there.  Reported per variant: the
wall-clock time, the CPU time of the process (``getrusage`` of the child,
robust to other jobs sharing the cores) and the wall time of every batch, as
the command logs it (the code before the package timed ``simulate_batch``
only; this tree also counts the reduction of the batch's members).

    python bench/bench_reproduce.py --baseline f45d9ae            # full (~5 min each)
    python bench/bench_reproduce.py --baseline f45d9ae --quick
"""

import argparse
import os
from pathlib import Path
import re
import resource
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional, Tuple

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'bench'))

from machine import describe  # noqa: E402

# "[1/18] main/proposed: ... in 12.3 s (CPU ...)" (this tree) or
# "[1/18] main/proposed: ..." followed by "    done in 12.3 s" (the code before the package)
NEW = re.compile(r'^\[\d+/\d+\] (\S+): .* in ([\d.]+) s \(CPU ([\d.]+) s')
OLD_HEAD = re.compile(r'^\[\d+/\d+\] (\S+): ')
OLD_DONE = re.compile(r'^\s+done in ([\d.]+) s')

#: group -> (wall, CPU or None), s
Times = Dict[str, Tuple[float, Optional[float]]]


def _name(group: str) -> str:
    """Return the group's name in this tree (``ablation/x`` was ``x/proposed``)."""
    if group.startswith('ablation/'):
        return group.split('/', 1)[1] + '/proposed'
    return 'recommended/proposed' if group == 'coarse/recommended' else group


def _groups(log: str) -> Times:
    """Return ``group -> (wall, cpu or None)`` from a reproduce log."""
    out: Times = {}
    head = None
    for line in log.splitlines():
        m = NEW.match(line)
        if m:
            out[_name(m.group(1))] = (float(m.group(2)), float(m.group(3)))
            continue
        m = OLD_HEAD.match(line)
        if m:
            head = m.group(1)
            continue
        m = OLD_DONE.match(line)
        if m and head is not None:
            out[_name(head)] = (float(m.group(1)), None)
            head = None
    return out


def _run(tree: Path, argv: List[str]) -> Tuple[float, float, Times]:
    """Run ``tdectl <argv>`` from ``tree``; return wall, CPU and the per-group times."""
    code = ('import sys; from tdectl_ros.cli import main; '
            f'sys.exit(main({argv!r}))')
    env = dict(os.environ, PYTHONPATH=str(tree), MPLBACKEND='Agg')
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, '-c', code], cwd=tree, env=env, capture_output=True,
                         text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode != 0:
        raise RuntimeError(f'{tree}: tdectl {" ".join(argv)} failed:\n{res.stderr[-2000:]}')
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, _groups(res.stderr)


def _export(rev: str, dest: Path) -> Path:
    archive = subprocess.run(['git', '-C', str(ROOT), 'archive', rev], check=True,
                             capture_output=True).stdout
    dest.mkdir(parents=True)
    subprocess.run(['tar', '-x', '-C', str(dest)], input=archive, check=True)
    return dest


def main(argv=None) -> int:
    """Run the benchmark and print a markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--baseline', help='git revision to compare with (e.g. f45d9ae)')
    parser.add_argument('--quick', action='store_true', help='tdectl reproduce --quick')
    args = parser.parse_args(argv)

    tmp = Path(tempfile.mkdtemp(prefix='bench_repro_'))
    variants: List[Tuple[str, Path, List[str]]] = []
    if args.baseline:
        variants.append((f'baseline {args.baseline}', _export(args.baseline, tmp / 'baseline'),
                         []))
    variants.append(('this tree', ROOT, []))
    print(describe())
    results = []
    for label, tree, extra in variants:
        out = tmp / label.replace(' ', '_')
        cmd = ['reproduce', '--output', str(out), '--doc', str(out / 'reproduction.md')]
        cmd += (['--quick'] if args.quick else []) + extra
        print(f'running {label} ...', file=sys.stderr, flush=True)
        results.append((label, *_run(tree, cmd)))
    print()
    print('| variant | wall [s] | CPU [s] | batches [s, wall] |')
    print('|---|---|---|---|')
    for label, wall, cpu, groups in results:
        total = sum(w for w, _ in groups.values())
        print(f'| {label} | {wall:.1f} | {cpu:.1f} | {total:.1f} in {len(groups)} |')
    print()
    names = list(dict.fromkeys(name for r in results for name in r[3]))
    print('| batch | ' + ' | '.join(r[0] for r in results) + ' |')
    print('|---|' + '---|' * len(results))
    for name in names:
        cells = []
        for r in results:
            wall_cpu = r[3].get(name)
            cells.append('-' if wall_cpu is None else f'{wall_cpu[0]:.1f}'
                         + ('' if wall_cpu[1] is None else f' (CPU {wall_cpu[1]:.1f})'))
        print(f'| {name} | ' + ' | '.join(cells) + ' |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
