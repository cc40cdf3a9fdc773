"""
``tdectl bound``: compute, print and write the physical-limit bound of a configuration.

Exit codes: 0 solved, 1 IPOPT did not converge (the files are still written
and marked), 2 user error (bad configuration, grid not a multiple of ``L``,
CasADi missing).
"""

import argparse
from pathlib import Path
import sys
from typing import Optional, Sequence

__all__ = ['add_bound_parser', 'bound_main', 'run_bound']


def add_bound_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``bound`` subcommand to ``subparsers``; it calls :func:`run_bound`."""
    p = subparsers.add_parser(
        'bound', help='physical-limit bound: optimal tracking under the limits (CasADi)',
        description='Optimal control with perfect knowledge of the configured plant, '
                    'disturbance and reference: torques piecewise constant on a grid and '
                    'inside the limits, the plant integrated as in `tdectl simulate`, '
                    'minimising the summed squared tracking error. Prints the RMSE per '
                    'joint and writes bound.csv, bound_summary.yaml and bound.png.')
    _fill_parser(p)
    p.set_defaults(func=run_bound)
    return p


def _fill_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument('--config', required=True,
                   help='parameter file, or the name of a shipped config')
    p.add_argument('--set', action='append', metavar='NAME=VALUE',
                   help='override a parameter, e.g. --set limits.effort_max=[14.0,14.0]')
    p.add_argument('--grid', type=float, default=0.01,
                   help='torque grid, s, a whole multiple of the control period (default 0.01)')
    p.add_argument('--duration', type=float, default=None,
                   help='horizon, s, a whole multiple of the grid (default simulation.duration)')
    p.add_argument('--output', metavar='DIR', default='bound',
                   help='folder for bound.csv, bound_summary.yaml, bound.png (default bound)')
    p.add_argument('--max-iter', type=int, default=1000, help='IPOPT iteration limit')
    p.add_argument('--jit', action='store_true',
                   help='compile the derivatives with the C compiler: ~80 s build, 6-8x '
                   'faster solve at L = 1 ms; impractical at L = 0.1 ms')
    p.add_argument('--no-figure', action='store_true', help='skip bound.png')
    p.add_argument('--verbose', action='store_true', help="print IPOPT's iteration log")


def _config(args):
    import yaml
    from ..core import load_config
    from ..resources import config_path
    overrides = {}
    for item in args.set or []:
        if '=' not in item:
            raise ValueError(f'--set {item!r}: expected NAME=VALUE')
        key, value = item.split('=', 1)
        overrides[key.strip()] = yaml.safe_load(value)
    path = Path(args.config)
    if not path.exists():
        path = config_path(args.config)
    return load_config(path, overrides), path


def run_bound(args: argparse.Namespace, out=None) -> int:
    """Run ``tdectl bound`` with parsed ``args``; return the exit code."""
    out = sys.stdout if out is None else out
    from ._casadi import CasadiMissingError, require_casadi
    try:
        require_casadi()
    except CasadiMissingError as err:
        print(f'tdectl bound: error: {err}', file=sys.stderr)
        return 2
    from ..core.errors import CoreError
    from .solver import bound_layout, compute_bound, SolverOptions
    try:
        cfg, path = _config(args)
        lay = bound_layout(cfg, grid=args.grid, duration=args.duration)
        options = SolverOptions(max_iter=args.max_iter, jit=args.jit, verbose=args.verbose)
    except (CoreError, ValueError, FileNotFoundError) as err:
        print(f'tdectl bound: error: {err}', file=sys.stderr)
        return 2
    print(f'solving the bound of {path}: {lay.intervals} intervals of {lay.grid * 1e3:g} ms, '
          f'{lay.samples} samples, RK4 with {lay.substeps} substep(s) per '
          f'{lay.control_period * 1e3:g} ms period', file=sys.stderr, flush=True)
    try:
        result = compute_bound(cfg, grid=args.grid, duration=args.duration, options=options,
                               config_path=str(path))
    except (CoreError, ValueError) as err:
        print(f'tdectl bound: error: {err}', file=sys.stderr)
        return 2
    print(result.report(), file=out)
    try:
        files = result.write(args.output, figure=not args.no_figure)
    except ImportError as err:       # matplotlib missing: the data files are written
        files = result.write(args.output, figure=False)
        print(f'no figure ({err}); install it with: pip install "tdectl_ros[plot]"',
              file=sys.stderr)
    except OSError as err:
        print(f'tdectl bound: error: cannot write into {args.output}: {err}', file=sys.stderr)
        return 2
    for kind, file in files.items():
        print(f'{kind}: {file}', file=out)
    if not result.converged:
        print(f'NOT CONVERGED: IPOPT ended with {result.status.return_status}; the numbers '
              'above are those of the last iterate (files marked)', file=out)
        return 1
    return 0


def bound_main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``tdectl bound`` with command-line arguments ``argv``; return the exit code."""
    parser = argparse.ArgumentParser(prog='tdectl bound')
    _fill_parser(parser)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    return run_bound(args)
