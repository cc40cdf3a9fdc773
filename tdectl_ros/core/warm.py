"""
``python -m tdectl_ros.core.warm [--law NAME] [--group G]``: compile the kernels, or load them.

The child process of :class:`~tdectl_ros.core.backend.BackgroundCompile`: it
fills the compiled kernels' on-disk cache (a cold compile takes 17-30 s on a
2-core machine) without holding the interpreter lock of the node that waits
for them, records them in it (:func:`~tdectl_ros.core.backend.mark_cached`: a
node loads them before its loop runs only when they are there), and prints
one JSON line: the seconds it took and whether anything
had to be compiled.  Exit code 2 without numba.
"""

import argparse
import json
import sys
import time
from typing import Optional, Sequence

from . import backend

__all__ = ['main']


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Compile or load the entry points of the groups and the laws' steps; print a report."""
    parser = argparse.ArgumentParser(prog='python -m tdectl_ros.core.warm')
    parser.add_argument('--law', action='append', default=[],
                        help="a law whose step to compile (with the law's kernel_groups)")
    parser.add_argument('--group', action='append', default=[],
                        help=f'entry points to compile (of {list(backend.GROUPS)}; default all)')
    args = parser.parse_args(argv)
    if backend.numba_module() is None:
        print(backend.INSTALL_HINT, file=sys.stderr)
        return 2
    from .laws import get_law
    t0 = time.perf_counter()
    groups = tuple(args.group) or tuple(backend.GROUPS)
    backend.warm_up('numba', groups)
    backend.mark_cached((), groups)
    for name in args.law:      # a law's step, with the groups it uses beside them
        spec = get_law(name)
        own = groups + tuple(g for g in spec.kernel_groups if g not in groups)
        backend.warm_up('numba', own, (spec.kernel.step,))
        backend.mark_cached((spec.kernel.step,), own)   # what a node looks for first
    print(json.dumps({'seconds': time.perf_counter() - t0,
                      'compiled': backend.compiled_anything()}))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
