"""
``tdectl bound``: compute, print and write the physical-limit bound of a configuration.

Exit codes: 0 solved, 1 IPOPT did not converge (the files are still written
and marked), 2 user error (bad configuration, grid not a multiple of ``L``,
CasADi missing).
"""

import sys
from typing import Any, Mapping, Optional

__all__ = ['run_bound']


def run_bound(config: str, *, overrides: Optional[Mapping[str, Any]] = None,
              grid: float = 0.01, duration: Optional[float] = None, output: str = 'bound',
              max_iter: int = 1000, jit: bool = False, figure: bool = True,
              verbose: bool = False, out=None) -> int:
    """
    Run ``tdectl bound`` on the parameter file (or shipped config name) ``config``.

    Prints the RMSE per joint over the three windows and the solver status,
    writes ``bound.csv``, ``bound_summary.yaml`` and (``figure``) ``bound.png``
    into ``output``; returns the exit code (0 solved, 1 not converged, 2 user error).
    """
    out = sys.stdout if out is None else out
    from ._casadi import CasadiMissingError, require_casadi
    try:
        require_casadi()
    except CasadiMissingError as err:
        print(f'tdectl bound: error: {err}', file=sys.stderr)
        return 2
    from ..core.errors import CoreError
    from .solver import bound_layout, compute_bound, SolverOptions
    from ..core import load_config
    from ..resources import resolve_config
    try:
        path = resolve_config(config)
        cfg = load_config(path, overrides)
        lay = bound_layout(cfg, grid=grid, duration=duration)
        options = SolverOptions(max_iter=max_iter, jit=jit, verbose=verbose)
    except (CoreError, ValueError, FileNotFoundError) as err:
        print(f'tdectl bound: error: {err}', file=sys.stderr)
        return 2
    print(f'solving the bound of {path}: {lay.intervals} intervals of {lay.grid * 1e3:g} ms, '
          f'{lay.samples} samples, RK4 with {lay.substeps} substep(s) per '
          f'{lay.control_period * 1e3:g} ms period', file=sys.stderr, flush=True)
    try:
        result = compute_bound(cfg, grid=grid, duration=duration, options=options,
                               config_path=str(path))
    except (CoreError, ValueError) as err:
        print(f'tdectl bound: error: {err}', file=sys.stderr)
        return 2
    print(result.report(), file=out)
    try:
        files = result.write(output, figure=figure)
    except ImportError as err:       # matplotlib missing: the data files are written
        files = result.write(output, figure=False)
        print(f'no figure ({err}); install it with: pip install "tdectl_ros[plot]"',
              file=sys.stderr)
    except OSError as err:
        print(f'tdectl bound: error: cannot write into {output}: {err}', file=sys.stderr)
        return 2
    for kind, file in files.items():
        print(f'{kind}: {file}', file=out)
    if not result.converged:
        print(f'NOT CONVERGED: IPOPT ended with {result.status.return_status}; the numbers '
              'above are those of the last iterate (files marked)', file=out)
        return 1
    return 0
