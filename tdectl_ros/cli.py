"""
The ``tdectl`` command line: every argument parser of the package lives here.

Each subcommand parses its arguments and calls one function of the package
with explicit keyword arguments (``core.simulate``, ``analysis.report.run_analyze``,
``bound.command.run_bound``, ``reproduce.run_reproduction``,
``anticipation_doc.run_anticipation``, ``demo.run_demo``);
those functions know nothing of argparse.  Subcommands that need an extra
(ROS for ``demo``, CasADi for ``bound``) import it lazily and say which one is
missing in one line, so ``simulate``, ``check-gains`` and ``params`` run with
numpy and PyYAML alone.  Errors in the user's input (a bad configuration, an
unreadable file) end with a one-line message and exit code 2, not a traceback.
"""

import argparse
import csv
import math
from pathlib import Path
import sys
from typing import Any, Dict, List, Optional

import numpy as np

from .extras import MissingExtraError, require

__all__ = ['main']

DEFAULT_CONFIG = 'recommended'
#: Memory the demo's analysis takes per step of the recorded bag (measured upper estimate).
_DEMO_BYTES_PER_STEP = 4000


def _resolve_config(name: Optional[str]) -> Path:
    """Return a config path: an existing file, or a shipped config by its bare name."""
    from .resources import resolve_config
    return resolve_config(DEFAULT_CONFIG if name is None else name)


def _parse_overrides(items: List[str]) -> Dict[str, Any]:
    """
    Parse ``--set name=value`` items.

    Values are read as the nodes read ``-p name:=value`` (:mod:`tdectl_ros.core.paramfile`:
    ``[1.0, 2.0]``, ``true``, ``1.0e300``).
    """
    from .core.paramfile import parse_value
    out: Dict[str, Any] = {}
    for item in items:
        if '=' not in item:
            raise ValueError(f'--set {item!r}: expected NAME=VALUE')
        key, value = item.split('=', 1)
        out[key.strip()] = parse_value(value, f'--set {key.strip()}')
    return out


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (and exit code 2)."""

    def error(self, message: str):  # type: ignore[override]
        """Print ``<prog>: error: <message>`` on one line and exit with code 2."""
        self.exit(2, f'{self.prog}: error: {_one_line(message)} (see {self.prog} --help)\n')


def _one_line(text: str, limit: int = 600) -> str:
    """Return ``text`` on one line, at most ``limit`` characters."""
    text = ' '.join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + '...'


def _number(kind: str = 'float', *, lo: Optional[float] = None, hi: Optional[float] = None,
            lo_open: bool = False, hi_open: bool = False):
    """
    Return an argparse type: a finite number (``int`` or ``float``) inside the bounds.

    The text is read by the rule every entry point uses
    (:func:`tdectl_ros.core.paramfile.parse_scalar`, ROS's own), so ``1e3``,
    ``1.0e300`` and ``0.5`` are numbers here as they are in parameter files.
    """
    from .core.paramfile import parse_scalar

    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_open else '>='} {lo:g}")
    if hi is not None:
        parts.append(f"{'<' if hi_open else '<='} {hi:g}")
    bounds = (' ' + ' and '.join(parts)) if parts else ''
    noun = 'an integer' if kind == 'int' else 'a finite number'

    def convert(text: str):
        value = parse_scalar(text.strip())
        ok_type = (isinstance(value, int) if kind == 'int' else
                   isinstance(value, (int, float))) and not isinstance(value, bool)
        if not ok_type or not math.isfinite(value):
            raise argparse.ArgumentTypeError(f'expected {noun}{bounds}, got {text!r}')
        low = lo is not None and (value < lo or (lo_open and value == lo))
        high = hi is not None and (value > hi or (hi_open and value == hi))
        if low or high:
            raise argparse.ArgumentTypeError(f'expected {noun}{bounds}, got {text!r}')
        return int(value) if kind == 'int' else float(value)
    convert.__name__ = kind    # argparse names the type in its messages
    return convert


def _positive():
    """Return the argparse type of a finite number > 0."""
    return _number(lo=0.0, lo_open=True)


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
    if getattr(args, 'period', None) is not None:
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


def write_csv(path: Path, result, *, rows_per_write: int = 10_000) -> None:
    """Write one row per control step: ``t``, then ``q_i, qd_i, yd_i, tau_cmd_i, u_i``."""
    n = result.q.shape[1]
    head = ['t'] + [f'{name}_{i + 1}' for i in range(n)
                    for name in ('q', 'qd', 'yd', 'tau_cmd', 'u')]
    with open(path, 'w', newline='') as fh:
        writer = csv.writer(fh)
        writer.writerow(head)
        # in blocks: the text of a long run is never all in memory at once
        for start in range(0, len(result.t), rows_per_write):
            sl = slice(start, start + rows_per_write)
            cols = [result.t[sl, None]]
            for i in range(n):
                cols += [result.q[sl, i:i + 1], result.qd[sl, i:i + 1], result.yd[sl, i:i + 1],
                         result.tau_cmd[sl, i:i + 1], result.u[sl, i:i + 1]]
            writer.writerows(np.hstack(cols).tolist())


def _check_writable(path: str, what: str, *, creates_folder: bool = False) -> None:
    """
    Refuse an output file whose folder does not exist or is not writable (before any work).

    ``creates_folder``: the command makes the missing folders of the file (the
    documents), so a folder that can be created is accepted.
    """
    import os
    target = Path(path)
    parent = target.parent if str(target.parent) else Path('.')
    if target.is_dir():
        raise ValueError(f'{what} {path}: is a directory, expected a file')
    if not parent.is_dir() and creates_folder:
        _check_output_dir(str(parent), what)
        return
    if not parent.is_dir():
        raise ValueError(f'{what} {path}: the folder {parent} does not exist')
    if not os.access(parent, os.W_OK) and not (target.exists() and os.access(target, os.W_OK)):
        raise ValueError(f'{what} {path}: cannot write in {parent}')


def _check_output_dir(path: str, what: str = '--output') -> None:
    """Refuse an output folder that cannot be created (a file in its path, no permission)."""
    import os
    target = Path(path)
    for parent in [target, *target.parents]:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f'{what} {path}: {parent} is not a folder')
            if not os.access(parent, os.W_OK):
                raise ValueError(f'{what} {path}: cannot write in {parent}')
            return


def cmd_simulate(args) -> int:
    """Run one offline closed loop and print its metrics."""
    from .core import format_table, simulate
    if args.csv:
        _check_writable(args.csv, '--csv')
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
        try:
            write_csv(Path(args.csv), result)
        except OSError as err:
            raise ValueError(f'--csv {args.csv}: {err.strerror or err}') from None
        print(f'wrote {args.csv}')
    return 0


def cmd_check_gains(args) -> int:
    """Check Lemma 1 for the configured Mbar; exit 1 when it fails."""
    from .core import build_model, build_reference, check_lemma1, workspace_grid
    from .core.budget import check_memory
    cfg = _load(args)
    if args.range is not None and not args.range[0] < args.range[1]:
        raise ValueError(f'--range: expected LO < HI, got {args.range[0]:g} {args.range[1]:g}')
    if args.where in ('workspace', 'both'):
        # the grid, M(q) and I - M(q)^-1 Mbar at each of its points^n points
        n = cfg.n_joints
        check_memory(8.0 * float(args.points) ** n * (4 * n * n + 2 * n),
                     f'--points {args.points}: a grid of {float(args.points) ** n:.3g} points '
                     f'for {n} joints', 'use fewer --points')
    model = build_model(cfg)
    lo = np.full(cfg.n_joints, -np.pi) if args.range is None else np.full(cfg.n_joints,
                                                                          args.range[0])
    hi = -lo if args.range is None else np.full(cfg.n_joints, args.range[1])
    reports = []
    if args.where in ('workspace', 'both'):
        grid = workspace_grid(lo.tolist(), hi.tolist(), args.points)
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
    """Print the parameter table of every node (markdown), or regenerate it in the README."""
    from .ros.params import run_params
    return run_params(write=args.write)


def cmd_dds_profile(args) -> int:
    """Print the path of the DDS discovery profile the executables use by default."""
    import os
    from .ros.discovery import chosen_profile, LOOPBACK_UDP, PROFILE
    if args.loopback_udp:
        print(LOOPBACK_UDP)
        return 0
    print(PROFILE)
    reason = chosen_profile(os.environ)
    if reason is not None:
        sys.stderr.write(f'tdectl dds-profile: the executables do not use it here: {reason}\n')
    return 0


def cmd_layouts(args) -> int:
    """Write the Foxglove and PlotJuggler layouts for a set of joints."""
    from .layouts import run_layouts
    joints = [j.strip() for j in args.joints.split(',')] if args.joints else None
    return run_layouts(joints=joints, config=args.config, output=args.output, write=args.write)


def cmd_demo(args) -> int:
    """Run the simulated arm, the controller and the recorder, then analyse the bag."""
    require(('ros', 'bag', 'plot'), 'the demo')
    from .core.budget import check_memory, run_steps
    from .demo import run_demo
    _check_output_dir(args.output)
    cfg = _load(args)
    steps = run_steps(args.duration, cfg.control_period, '--duration')
    # the bag's messages of every step, read back for the analysis
    check_memory(steps * _DEMO_BYTES_PER_STEP, f'--duration {args.duration:g} s at L = '
                 f'{cfg.control_period:g} s ({steps:.3g} steps)', 'shorten the duration')
    return run_demo(cfg, duration=args.duration, output=args.output,
                    realtime=args.realtime, progress=_progress_printer('closed loop'))


def cmd_analyze(args) -> int:
    """Print the metrics, write the figures and CSV of recorded bags."""
    from .analysis.report import run_analyze
    if args.output:
        _check_output_dir(args.output)
    if args.csv:
        _check_writable(args.csv, '--csv')
    return run_analyze(args.bag, compare=args.compare, output=args.output, csv=args.csv,
                       mape_guard=args.mape_guard, settle_time=args.settle_time,
                       plots=not args.no_plots, bound_file=args.bound, recover=args.recover)


def cmd_bound(args) -> int:
    """Compute the physical-limit bound of a configuration (CasADi + IPOPT)."""
    from .bound.command import run_bound
    _check_output_dir(args.output)
    return run_bound(args.config, overrides=_parse_overrides(args.set or []), grid=args.grid,
                     duration=args.duration, output=args.output, max_iter=args.max_iter,
                     jit=args.jit, figure=not args.no_figure, verbose=args.verbose)


def cmd_reproduce(args) -> int:
    """Reproduce the paper's simulation study."""
    if not args.no_figures:
        require('plot', 'the figures (skip them with --no-figures)')
    _check_output_dir(args.output)
    if args.doc:
        _check_writable(args.doc, '--doc', creates_folder=True)
    from .reproduce import run_reproduction
    run_reproduction(args.output, quick=args.quick, doc=args.doc,
                     ablations=not args.no_ablations, figures=not args.no_figures)
    return 0


def cmd_anticipation(args) -> int:
    """Generate docs/anticipation.md: law anticipating against the bound and reactive laws."""
    require('bound', 'the bound of every case and draw')
    if not args.no_figures:
        require('plot', 'the figures (skip them with --no-figures)')
    _check_output_dir(args.output)
    if args.doc:
        _check_writable(args.doc, '--doc', creates_folder=True)
    from .anticipation_doc import run_anticipation
    run_anticipation(args.output, doc=args.doc, quick=args.quick, draws=args.draws,
                     jit=args.jit, figures=not args.no_figures)
    return 0


def cmd_tune(args) -> int:
    """Search the law's gains robustly over perturbed plants (CMA-ES on the batch simulator)."""
    require('tune', 'tdectl tune')
    _check_writable(args.output, '--output')
    from .tuning.objective import Objective
    from .tuning.tune import run_tune, TuneSettings
    objective = Objective(settle=args.settle, rmse_weight=args.rmse_weight,
                          chatter_weight=args.chatter_weight, aggregate=args.aggregate)
    gains = tuple(g.strip() for g in args.gains.split(',') if g.strip()) if args.gains else ()
    settings = TuneSettings(law=args.law, gains=gains, budget=args.budget, robust=args.robust,
                            seed=args.seed, holdout_seed=args.holdout_seed,
                            perturb=args.perturb, rho_max=args.rho_max,
                            max_rate=args.max_rate, population=args.population,
                            sigma=args.sigma, chunk_size=args.chunk_size,
                            duration=args.duration, objective=objective)
    return run_tune(args.config, overrides=_parse_overrides(args.set or []), settings=settings,
                    output=args.output, compare=args.compare, workers=args.workers,
                    scheduler=args.scheduler, quiet=args.quiet)


def cmd_study(args) -> int:
    """Monte-Carlo robustness of one configuration: distribution tables and a figure."""
    from .tuning.study import run_study, StudySettings
    _check_output_dir(args.output)
    settings = StudySettings(draws=args.draws, vary=args.vary, seed=args.seed,
                             settle=args.settle, bound=args.bound, bound_grid=args.bound_grid,
                             bound_jit=args.bound_jit, chunk_size=args.chunk_size,
                             duration=args.duration)
    return run_study(args.config, overrides=_parse_overrides(args.set or []), settings=settings,
                     output=args.output, workers=args.workers, scheduler=args.scheduler,
                     figure=not args.no_figure, quiet=args.quiet)


def _add_backend_args(p: argparse.ArgumentParser) -> None:
    from .tuning.chunks import DEFAULT_CHUNK_SIZE
    where = p.add_mutually_exclusive_group()
    where.add_argument('--workers', type=_number('int', lo=1), metavar='N',
                       help='run the chunks on a local Dask cluster of N worker processes '
                       '(one thread each), started and stopped by the command (needs '
                       'pip install "tdectl_ros[scale]")')
    where.add_argument('--scheduler', metavar='ADDRESS',
                       help='run the chunks on an existing Dask cluster (tcp://host:8786); '
                       'its workers need tdectl_ros installed')
    p.add_argument('--chunk-size', type=_number('int', lo=1), default=DEFAULT_CHUNK_SIZE,
                   metavar='B',
                   help='closed loops per simulate_batch call (a chunk, the unit of work; '
                   f'default {DEFAULT_CHUNK_SIZE}); results do not depend on it')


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
    parser = _Parser(prog='tdectl', description='TDE joint control: offline simulation, '
                     'checks, demo, bag analysis, reproduction.')
    sub = parser.add_subparsers(dest='command', required=True)

    p = sub.add_parser('simulate', help='offline closed loop (no ROS), prints metrics')
    _add_config_args(p)
    p.add_argument('--controller', help='control law (overrides `law`)')
    p.add_argument('--duration', type=_positive(), help='simulated time, s')
    p.add_argument('--period', type=_positive(), help='control period L, s')
    p.add_argument('--csv', help='write the time series to this CSV file')
    p.add_argument('--mape-guard', type=_number(lo=0.0), default=0.05,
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
    p.add_argument('--points', type=_number('int', lo=2), default=73,
                   help='grid points per joint')
    p.add_argument('--range', type=_number(), nargs=2, metavar=('LO', 'HI'),
                   help='joint range of the workspace grid, rad (default -pi pi)')
    p.set_defaults(func=cmd_check_gains)

    p = sub.add_parser('params', help='print the parameter table of every node')
    p.add_argument('--write', metavar='README', help='regenerate the table in this file')
    p.set_defaults(func=cmd_params)

    p = sub.add_parser('dds-profile', help="print the path of the executables' DDS discovery "
                       'profile', description='Print the path of the Fast DDS profile that '
                       "tdectl_ros's executables use when the deployment names none "
                       '(FASTRTPS_DEFAULT_PROFILES_FILE unset): announcements for 3 s after '
                       'start, then every second. Export it for the other processes of a '
                       'deployment (a driver, a recorder) so that they find each other as fast.')
    p.add_argument('--loopback-udp', action='store_true',
                   help='the profile for one host without shared memory instead (UDP on '
                        'the loopback interface only; with ROS_AUTOMATIC_DISCOVERY_RANGE='
                        'SYSTEM_DEFAULT): what the test suite runs on')
    p.set_defaults(func=cmd_dds_profile)

    p = sub.add_parser('layouts', help='write the Foxglove and PlotJuggler layouts',
                       description='Write the Foxglove and PlotJuggler layouts of the recorded '
                                   'topics for a set of joints.')
    p.add_argument('--joints', help='comma-separated joint names, in the order of the '
                   'controller (default joint1,joint2)')
    p.add_argument('--config', help='take the joints from this parameter file')
    p.add_argument('--output', default='.', help='folder to write to (default: here)')
    p.add_argument('--write', action='store_true',
                   help='regenerate the shipped files (for the demo joints) in the package')
    p.set_defaults(func=cmd_layouts)

    p = sub.add_parser('demo', help='closed loop through the ROS nodes, recorded and analysed')
    _add_config_args(p)
    p.add_argument('--duration', type=_positive(), default=10.0,
                   help='simulated time, s')
    p.add_argument('--output', default='runs', help='folder for the bag and the plots')
    p.add_argument('--realtime', action='store_true',
                   help='real-time mode instead of lock-step')
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser(
        'analyze', help='metrics, plots and CSV of recorded bags',
        description='Read a tdectl bag (rosbag2 MCAP), print the metrics table, write '
                    'figures and, on request, a CSV of the aligned series.')
    p.add_argument('bag', metavar='BAG', help='rosbag2 bag directory')
    p.add_argument('--compare', metavar='BAG2', nargs='+', default=[], action='extend',
                   help='more bags to overlay in the figures and add to the table')
    p.add_argument('--output', metavar='DIR', default=None,
                   help='directory for the figures (default: <BAG>_analysis next to the bag)')
    p.add_argument('--csv', metavar='FILE', default=None,
                   help='write the aligned series of BAG to FILE')
    p.add_argument('--mape-guard', metavar='RAD', type=_number(lo=0.0), default=0.05,
                   help='exclude samples with |yd| < RAD from the MAPE (default 0.05)')
    p.add_argument('--settle-time', metavar='S', type=_number(lo=0.0), default=1.0,
                   help='start of the rmse_settled window after the first sample (default 1.0)')
    p.add_argument('--no-plots', action='store_true', help='skip the figures')
    p.add_argument('--bound', metavar='FILE', default=None,
                   help='bound summary of `tdectl bound`: print RMSE as multiples of it')
    p.add_argument('--recover', action='store_true',
                   help='if a bag is damaged or incomplete (no metadata.yaml, a truncated '
                        'file, a chunk with a bad CRC), rebuild what is readable into '
                        '<BAG>_recovered and analyse that; what was lost is printed')
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser(
        'bound', help='physical-limit bound: optimal tracking under the limits (CasADi)',
        description='Optimal control with perfect knowledge of the configured plant, '
                    'disturbance and reference: torques piecewise constant on a grid and '
                    'inside the limits, the plant integrated as in `tdectl simulate`, '
                    'minimising the summed squared tracking error. Prints the RMSE per '
                    'joint and writes bound.csv, bound_summary.yaml and bound.png.')
    p.add_argument('--config', required=True,
                   help='parameter file, or the name of a shipped config')
    p.add_argument('--set', action='append', metavar='NAME=VALUE',
                   help='override a parameter, e.g. --set limits.effort_max=[14.0,14.0]')
    p.add_argument('--grid', type=_positive(), default=0.01,
                   help='torque grid, s, a whole multiple of the control period (default 0.01)')
    p.add_argument('--duration', type=_positive(), default=None,
                   help='horizon, s, a whole multiple of the grid (default simulation.duration)')
    p.add_argument('--output', metavar='DIR', default='bound',
                   help='folder for bound.csv, bound_summary.yaml, bound.png (default bound)')
    p.add_argument('--max-iter', type=_number('int', lo=1), default=1000,
                   help='IPOPT iteration limit')
    p.add_argument('--jit', action='store_true',
                   help='compile the derivatives with the C compiler: ~80 s build, 6-8x '
                   'faster solve at L = 1 ms; impractical at L = 0.1 ms')
    p.add_argument('--no-figure', action='store_true', help='skip bound.png')
    p.add_argument('--verbose', action='store_true', help="print IPOPT's iteration log")
    p.set_defaults(func=cmd_bound)

    p = sub.add_parser(
        'tune', help='robust gain tuning: CMA-ES over perturbed plants (batch simulator)',
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description='Search the gains of the law (default: Mbar, K1, K2, J for the TDE '
        'backstepping laws; Mbar, kp, kd for tdc; kp, kd for pd) inside the admissible '
        'region: every rule of the parameter table (the proof conditions p1 > 0.5, J > 0.5, '
        '0 < mu < 1 among them), rate gains K L <= --max-rate, and Lemma 1 with a margin: '
        'max spectral radius of I - M(q)^-1 Mbar <= --rho-max on the nominal plant over the '
        'box the reference and q0 span. Candidates outside it are never simulated.',
        epilog='objective (minimised), mean over the K perturbed plants:\n'
        '  sum over joints of  W_E * RMSE(t >= SETTLE) + W_C * max(0, C / C_ideal - 1)\n'
        'RMSE in rad; C = chattering index (total variation per second) of the applied '
        'torque;\nC_ideal = that of the clipped inverse-dynamics torque along the reference '
        'on that plant.\nThe output file is a normal parameter file (check-gains, simulate, '
        '--params-file) whose\nheader says how it was found. Ctrl-C stops the search, writes '
        'the best found and exits 130.')
    p.add_argument('--config', required=True, help='parameter file, or a shipped config name')
    p.add_argument('--set', action='append', metavar='NAME=VALUE',
                   help='override a parameter of the input, e.g. --set control_period=0.001')
    p.add_argument('--law', help="control law to tune (default: the file's)")
    p.add_argument('--gains', metavar='LIST',
                   help='comma-separated gains to tune (mbar, k1, k2, j, p1, p2, sigma, mu, '
                   "beta, gamma, kp, kd); default: the law's set")
    p.add_argument('--budget', type=_number('int', lo=1), default=2000,
                   help='candidates to simulate (default 2000)')
    p.add_argument('--robust', type=_number('int', lo=1), default=8, metavar='K',
                   help='perturbed plants each candidate is scored on (default 8)')
    p.add_argument('--perturb', default='plant,disturbance', metavar='SPEC',
                   help='how the plants are perturbed, the syntax of `tdectl study --vary` '
                   '(default plant,disturbance: masses and lengths +-20 %%, disturbance '
                   'scale +-50 %%)')
    p.add_argument('--seed', type=_number('int', lo=0), default=0,
                   help='seed of the optimiser and of the tuning plants (default 0)')
    p.add_argument('--holdout-seed', type=_number('int', lo=0), default=None,
                   help='seed of the held-out plants the result is also scored on '
                   '(default SEED + 1)')
    p.add_argument('--output', default='tuned.yaml', help='tuned parameter file to write '
                   '(default tuned.yaml)')
    p.add_argument('--compare', action='append', default=[], metavar='FILE',
                   help='also score this parameter file on the same plants, e.g. '
                   'recommended (repeatable)')
    p.add_argument('--settle', type=_number(lo=0.0), default=1.0,
                   help='start of the RMSE window, s (default 1.0)')
    p.add_argument('--rmse-weight', type=_number(lo=0.0), default=1000.0, metavar='W_E',
                   help='weight of the RMSE, per rad (default 1000: the RMSE in mrad)')
    p.add_argument('--chatter-weight', type=_number(lo=0.0), default=10.0, metavar='W_C',
                   help='weight of the chattering excess over the ideal torque (default 10)')
    p.add_argument('--aggregate', choices=('mean', 'worst'), default='mean',
                   help='score of a candidate: the mean of the terms of its plants (default) or '
                   'the worst one (trades the median for the tail)')
    p.add_argument('--rho-max', type=_positive(), default=0.9,
                   help='Lemma 1 margin: largest admitted spectral radius (default 0.9)')
    p.add_argument('--max-rate', type=_positive(), default=0.5,
                   help='largest admitted K L for every rate gain (default 0.5; the table '
                   'refuses >= 1)')
    p.add_argument('--population', type=_number('int', lo=2), default=16,
                   help='CMA-ES candidates per generation (default 16)')
    p.add_argument('--sigma', type=_positive(), default=0.15,
                   help='CMA-ES initial step, as a fraction of each range (default 0.15)')
    p.add_argument('--duration', type=_positive(), default=None,
                   help='simulated time per run, s (default simulation.duration)')
    _add_backend_args(p)
    p.add_argument('--quiet', action='store_true', help='no progress line')
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser(
        'study', help='Monte-Carlo robustness of one configuration (batch simulator)',
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description='Run N seeded draws of the configuration with varied plant, disturbance, '
        'reference and limits; print the median, p90 and worst of every metric per joint and '
        'write draws.csv, summary.csv, summary.md and study.png.',
        epilog='--vary SPEC: comma-separated NAME[=SCALE[:LEVELS]]; each named quantity is '
        'multiplied\nby 1 + SCALE * U(-1, 1) per draw. Names (default SCALE):\n'
        '  masses (0.2, per link)  lengths (0.2, per link)  disturbance (0.5, its scale)\n'
        '  amplitude (0.2, the reference amplitudes)  frequency (0.2, the reference omega)\n'
        '  limits (0.1, both limits; LEVELS evenly spaced factors, default 3, because a batch '
        'shares its limits)\n'
        '  plant = masses,lengths   reference = amplitude,frequency   all   none\n'
        'A later item overrides an earlier one: --vary all,limits=0 keeps the limits.')
    p.add_argument('--config', required=True, help='parameter file, or a shipped config name')
    p.add_argument('--set', action='append', metavar='NAME=VALUE',
                   help='override a parameter, e.g. --set control_period=0.001')
    p.add_argument('--draws', type=_number('int', lo=1), required=True, metavar='N',
                   help='number of draws')
    p.add_argument('--vary', default='all', metavar='SPEC',
                   help='what varies and by how much (below; default all)')
    p.add_argument('--seed', type=_number('int', lo=0), default=0,
                   help='seed of the draws (default 0)')
    p.add_argument('--settle', type=_number(lo=0.0), default=1.0,
                   help='start of the rmse_settled window, s (default 1.0)')
    p.add_argument('--duration', type=_positive(), default=None,
                   help='simulated time per draw, s (default simulation.duration)')
    p.add_argument('--bound', action='store_true',
                   help="also solve each draw's physical-limit bound (one reused solver; "
                   'needs pip install "tdectl_ros[bound]"; ~1 min per 10 s draw at 1 ms) and '
                   'report the RMSE as a ratio to it')
    p.add_argument('--bound-grid', type=_positive(), default=0.01,
                   help='torque grid of the bound, s (default 0.01)')
    p.add_argument('--bound-jit', action='store_true',
                   help='compile the bound derivatives (~80 s once, then 6-8x faster solves)')
    p.add_argument('--output', default='study', metavar='DIR',
                   help='folder for the tables and the figure (default study)')
    p.add_argument('--no-figure', action='store_true', help='skip study.png')
    _add_backend_args(p)
    p.add_argument('--quiet', action='store_true', help='no progress output')
    p.set_defaults(func=cmd_study)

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
    p.add_argument('--draws', type=_number('int', lo=1), default=None,
                   help='Monte-Carlo draws (default 200; 3 with --quick)')
    p.add_argument('--jit', action='store_true',
                   help="compile the bound's derivatives with the C compiler: ~1 min build, "
                   'several times faster solves (worth it for the full study)')
    p.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    p.set_defaults(func=cmd_anticipation)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of ``tdectl``; returns the exit code (2: usage or input error, 130: Ctrl-C)."""
    with _CtrlC():
        try:
            return _main(argv)
        except KeyboardInterrupt:       # anywhere, even while an error is being printed
            print('tdectl: interrupted', file=sys.stderr)
            return 130


class _CtrlC:
    """
    Ctrl-C that reaches the command even where C code swallows it.

    A KeyboardInterrupt raised inside a C callback (LLVM calling back into
    numba while it compiles) cannot propagate: Python reports it as
    "Exception ignored" and the run goes on; CasADi turns it into a solver
    status (``NonIpopt_Exception_Thrown``) and the study goes on to the next
    solve.  Here a swallowed interrupt is recorded (quietly) and, like an
    interrupt the command has not acted on within :attr:`PATIENCE` seconds,
    delivered again to the main thread every half second until the command
    returns.  A command that catches Ctrl-C to save its work (``tune``) has
    that long to do it.
    """

    PATIENCE = 5.0

    def __enter__(self) -> '_CtrlC':
        import signal
        import threading
        self._signal = signal
        self._since: Optional[float] = None
        self._swallowed = threading.Event()
        self._done = threading.Event()
        self._watcher: Optional[threading.Thread] = None
        self._threading = threading
        self._previous_hook = sys.unraisablehook
        sys.unraisablehook = self._hook
        try:
            self._previous_handler = signal.signal(signal.SIGINT, self._handler)
        except ValueError:          # not the main thread (an embedding): leave Ctrl-C alone
            self._previous_handler = None
        return self

    def __exit__(self, *exc: Any) -> None:
        self._done.set()
        if self._watcher is not None:
            self._watcher.join(timeout=2.0)
        if self._previous_handler is not None:
            self._signal.signal(self._signal.SIGINT, self._previous_handler)
        sys.unraisablehook = self._previous_hook

    def _hook(self, unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            self._swallowed.set()
            return
        self._previous_hook(unraisable)

    def _handler(self, signum: int, frame: Any) -> None:
        import time
        if self._since is None:
            self._since = time.monotonic()
            self._watcher = self._threading.Thread(target=self._watch, daemon=True,
                                                   name='tdectl-ctrl-c')
            self._watcher.start()
        raise KeyboardInterrupt

    def _watch(self) -> None:
        import _thread
        import time
        while not self._done.wait(0.5):
            late = self._since is not None and time.monotonic() - self._since > self.PATIENCE
            if self._swallowed.is_set() or late:
                self._swallowed.clear()
                _thread.interrupt_main()


def _main(argv: Optional[List[str]]) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:       # argparse printed the usage error (or --help)
        return int(exc.code or 0)
    from .core.errors import CoreError
    try:
        return int(args.func(args) or 0)
    except (CoreError, ValueError, MissingExtraError) as err:
        message = str(err)
    except OSError as err:          # a file or a folder of the command's arguments
        where = f'{err.filename}: ' if err.filename else ''
        message = f'{where}{err.strerror or err}'
    except MemoryError:
        message = 'out of memory (the run does not fit: shorten it or use fewer points)'
    except RecursionError:
        message = 'input nested too deeply'
    except KeyboardInterrupt:
        print(f'tdectl {args.command}: interrupted', file=sys.stderr)
        return 130
    print(f'tdectl {args.command}: error: {_one_line(message)}', file=sys.stderr)
    return 2


if __name__ == '__main__':
    sys.exit(main())
