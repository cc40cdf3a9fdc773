"""
The ``tdectl`` command line.

Subcommands that need ROS (``demo``) import it lazily, so ``simulate``,
``check-gains``, ``params``, ``analyze``, ``reproduce`` and ``anticipation`` run on a machine
without rclpy.  Errors in the user's input (a bad configuration, an
unreadable file) end with a one-line message and exit code 2, not a traceback.
"""

import argparse
import csv
from pathlib import Path
import sys
from typing import Any, Dict, List, Optional

import numpy as np

from .extras import MissingExtraError, require

__all__ = ['main']

DEFAULT_CONFIG = 'recommended'


def _resolve_config(name: Optional[str]) -> Path:
    """Return a config path: an existing file, or a shipped config by name."""
    from .resources import config_path
    if name is None:
        return config_path(DEFAULT_CONFIG)
    path = Path(name)
    if path.exists():
        return path
    return config_path(name)


def _parse_overrides(items: List[str]) -> Dict[str, Any]:
    """Parse ``--set name=value`` items; values are YAML (``[1.0, 2.0]``, ``true``)."""
    import yaml
    out: Dict[str, Any] = {}
    for item in items:
        if '=' not in item:
            raise ValueError(f'--set {item!r}: expected NAME=VALUE')
        key, value = item.split('=', 1)
        out[key.strip()] = yaml.safe_load(value)
    return out


def _load(args) -> Any:
    from .core import load_config
    positional = getattr(args, 'config_file', None)
    if positional and args.config and positional != args.config:
        raise ValueError(f'two configurations given: {positional!r} and --config '
                         f'{args.config!r}')
    args.config = args.config or positional
    overrides = _parse_overrides(args.set or [])
    if getattr(args, 'controller', None):
        overrides['law'] = args.controller
    if getattr(args, 'period', None):
        overrides['control_period'] = args.period
    return load_config(_resolve_config(args.config), overrides)


def _progress_printer(label: str):
    state = {'last': -1}

    def show(done: int, total: int) -> None:
        pct = int(100 * done / total)
        if pct != state['last'] and (pct % 10 == 0 or done == total):
            state['last'] = pct
            print(f'\r{label}: {pct:3d} %', end='' if done < total else '\n',
                  file=sys.stderr, flush=True)
    return show


def write_csv(path: Path, result) -> None:
    """Write one row per control step: ``t``, then ``q_i, qd_i, yd_i, tau_cmd_i, u_i``."""
    n = result.q.shape[1]
    head = ['t'] + [f'{name}_{i + 1}' for i in range(n)
                    for name in ('q', 'qd', 'yd', 'tau_cmd', 'u')]
    cols = [result.t[:, None]]
    for i in range(n):
        cols += [result.q[:, i:i + 1], result.qd[:, i:i + 1], result.yd[:, i:i + 1],
                 result.tau_cmd[:, i:i + 1], result.u[:, i:i + 1]]
    data = np.hstack(cols)
    with open(path, 'w', newline='') as fh:
        writer = csv.writer(fh)
        writer.writerow(head)
        writer.writerows(data.tolist())


def cmd_simulate(args) -> int:
    """Run one offline closed loop and print its metrics."""
    from .core import format_table, simulate
    cfg = _load(args)
    bound = None
    if getattr(args, 'bound', None):
        from .bound.summary import load_bound
        bound = load_bound(args.bound)
    progress = None if args.quiet else _progress_printer(f'simulating {cfg.law}')
    result = simulate(cfg, duration=args.duration, progress=progress)
    m = result.metrics(mape_guard=args.mape_guard)
    T = result.t[-1] + result.period
    print(f'{cfg.law}, L = {cfg.control_period * 1e3:g} ms, T = {T:g} s, '
          f'{len(result.t)} steps')
    print(format_table({cfg.law: m}, cfg.joints))
    print(f'MAPE guard excluded {m.mape_excluded.tolist()} samples per joint')
    if bound is not None:
        from .bound.summary import bound_ratio_table
        print(bound_ratio_table(bound, result.t, result.q, result.yd, cfg.joints))
    if args.csv:
        write_csv(Path(args.csv), result)
        print(f'wrote {args.csv}')
    return 0


def cmd_check_gains(args) -> int:
    """Check Lemma 1 for the configured Mbar; exit 1 when it fails."""
    from .core import build_model, build_reference, check_lemma1, workspace_grid
    cfg = _load(args)
    model = build_model(cfg)
    lo = np.full(cfg.n_joints, -np.pi) if args.range is None else np.full(cfg.n_joints,
                                                                          args.range[0])
    hi = -lo if args.range is None else np.full(cfg.n_joints, args.range[1])
    reports = []
    if args.where in ('workspace', 'both'):
        grid = workspace_grid(lo, hi, args.points)
        rep = check_lemma1(model, cfg.gains.mbar, grid, criterion=args.criterion)
        reports.append(('workspace grid', rep))
    if args.where in ('trajectory', 'both'):
        ref = build_reference(cfg)
        t = np.arange(0.0, cfg.simulation.duration, 1e-3)
        q = np.vstack([ref.evaluate(t)[0], np.asarray(cfg.simulation.q0)[None]])
        rep = check_lemma1(model, cfg.gains.mbar, q, criterion=args.criterion)
        reports.append(('reference trajectory', rep))
    print(f'Mbar = diag{tuple(cfg.gains.mbar)} on plant.model = {cfg.plant.model}')
    ok = True
    for label, rep in reports:
        print(f'[{label}] ' + rep.summary())
        ok = ok and rep.satisfied
    if not ok:
        print('FAIL: I - M(q)^-1 Mbar is not a contraction everywhere checked; every TDE law '
              'may chatter at half the sampling rate. Scale Mbar down.')
    return 0 if ok else 1


def cmd_params(args) -> int:
    """Print the parameter table (markdown)."""
    from .core import param_table
    print('| parameter | default | unit | read-only | description |')
    print('|---|---|---|---|---|')
    for s in param_table():
        default = list(s.default) if isinstance(s.default, tuple) else s.default
        print(f'| `{s.name}` | `{default}` | {s.unit} | {"yes" if s.read_only else ""} | '
              f'{s.full_description} |')
    return 0


def cmd_demo(args) -> int:
    """Run the simulated arm, the controller and the recorder, then analyse the bag."""
    require(('ros', 'bag', 'plot'), 'the demo')
    from .demo import run_demo
    return run_demo(args)


def cmd_reproduce(args) -> int:
    """Reproduce the paper's simulation study."""
    if not args.no_figures:
        require('plot', 'the figures (skip them with --no-figures)')
    from .reproduce import run_reproduction
    run_reproduction(args.output, quick=args.quick, doc=args.doc,
                     ablations=not args.no_ablations, figures=not args.no_figures)
    return 0


def cmd_anticipation(args) -> int:
    """Generate docs/anticipation.md: law anticipating against the bound and reactive laws."""
    require('bound', 'the bound of every case and draw')
    if not args.no_figures:
        require('plot', 'the figures (skip them with --no-figures)')
    from .anticipation_doc import run_anticipation
    run_anticipation(args.output, doc=args.doc, quick=args.quick, draws=args.draws,
                     jit=args.jit, figures=not args.no_figures)
    return 0


def _add_config_args(p: argparse.ArgumentParser, positional: bool = False) -> None:
    if positional:
        p.add_argument('config_file', nargs='?', metavar='CONFIG',
                       help='same as --config')
    p.add_argument('--config', help='parameter file, or the name of a shipped config '
                   f'(default: {DEFAULT_CONFIG})')
    p.add_argument('--set', action='append', metavar='NAME=VALUE',
                   help='override a parameter, e.g. --set gains.k2=[10.0,10.0]')


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``tdectl``."""
    parser = argparse.ArgumentParser(prog='tdectl', description='TDE joint control: offline '
                                     'simulation, checks, demo, bag analysis, reproduction.')
    sub = parser.add_subparsers(dest='command', required=True)

    p = sub.add_parser('simulate', help='offline closed loop (no ROS), prints metrics')
    _add_config_args(p)
    p.add_argument('--controller', help='control law (overrides `law`)')
    p.add_argument('--duration', type=float, help='simulated time, s')
    p.add_argument('--period', type=float, help='control period L, s')
    p.add_argument('--csv', help='write the time series to this CSV file')
    p.add_argument('--mape-guard', type=float, default=0.05,
                   help='exclude |yd| below this from the MAPE, rad (default 0.05)')
    p.add_argument('--quiet', action='store_true', help='no progress output')
    p.add_argument('--bound', metavar='FILE',
                   help='bound summary of `tdectl bound`: print RMSE as multiples of it')
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser('check-gains', help='Lemma 1: is I - M(q)^-1 Mbar a contraction?')
    _add_config_args(p, positional=True)
    p.add_argument('--where', choices=('both', 'workspace', 'trajectory'), default='both')
    p.add_argument('--criterion', choices=('spectral_radius', 'norm'),
                   default='spectral_radius',
                   help="spectral radius (default) or the paper's printed 2-norm form")
    p.add_argument('--points', type=int, default=73, help='grid points per joint')
    p.add_argument('--range', type=float, nargs=2, metavar=('LO', 'HI'),
                   help='joint range of the workspace grid, rad (default -pi pi)')
    p.set_defaults(func=cmd_check_gains)

    p = sub.add_parser('params', help='print the parameter table')
    p.set_defaults(func=cmd_params)

    p = sub.add_parser('demo', help='closed loop through the ROS nodes, recorded and analysed')
    _add_config_args(p)
    p.add_argument('--duration', type=float, default=10.0, help='simulated time, s')
    p.add_argument('--output', default='runs', help='folder for the bag and the plots')
    p.add_argument('--realtime', action='store_true',
                   help='real-time mode instead of lock-step')
    p.set_defaults(func=cmd_demo)

    try:
        from .analysis.report import add_analyze_parser
    except ImportError:       # pragma: no cover - analysis extras not installed
        add_analyze_parser = None
    if add_analyze_parser is not None:
        add_analyze_parser(sub)

    from .bound.cli import add_bound_parser
    add_bound_parser(sub)

    p = sub.add_parser('reproduce', help="the paper's Table II and figures, side by side")
    p.add_argument('--output', default='reproduction', help='output folder')
    p.add_argument('--quick', action='store_true', help='short, coarse run (for checks)')
    p.add_argument('--doc', default=None,
                   help='where to write the generated reproduction.md (default: '
                   'docs/reproduction.md, or <output>/reproduction.md with --quick)')
    p.add_argument('--no-ablations', action='store_true',
                   help='main runs only (no sensitivity and ablation batches)')
    p.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser('anticipation',
                       help='docs/anticipation.md: law anticipating vs the bound and reactive '
                       'laws (cases, ablation, Monte Carlo)')
    p.add_argument('--output', default='anticipation',
                   help='folder for the figures and the bounds (default anticipation)')
    p.add_argument('--doc', default=None,
                   help='where to write the document (default: docs/anticipation.md, or '
                   '<output>/anticipation.md with --quick)')
    p.add_argument('--quick', action='store_true',
                   help='short run (2.5 s, two cases, three draws) to check the generator')
    p.add_argument('--draws', type=int, default=None,
                   help='Monte-Carlo draws (default 200; 3 with --quick)')
    p.add_argument('--jit', action='store_true',
                   help="compile the bound's derivatives with the C compiler: ~1 min build, "
                   'several times faster solves (worth it for the full study)')
    p.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    p.set_defaults(func=cmd_anticipation)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of ``tdectl``."""
    args = build_parser().parse_args(argv)
    from .core.errors import CoreError
    try:
        return int(args.func(args) or 0)
    except (CoreError, ValueError, FileNotFoundError, MissingExtraError) as err:
        print(f'tdectl {args.command}: error: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
