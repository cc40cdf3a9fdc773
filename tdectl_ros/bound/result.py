"""The result of a bound computation and its files (CSV, YAML summary, figure)."""

import csv
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Dict, Optional, Tuple, Union

import numpy as np

from .summary import BoundSummary, SUMMARY_KIND, SUMMARY_VERSION, WINDOWS
from ..core.saturation import TorqueLimits

__all__ = ['BoundResult', 'SolverStatus']

PathLike = Union[str, Path]


@dataclass(frozen=True)
class SolverStatus:
    """
    How the optimiser ended.

    Attributes
    ----------
    return_status : str
        IPOPT's return status (``Solve_Succeeded``, ``Maximum_Iterations_Exceeded``, ...).
    iterations : int
        IPOPT iterations.
    solve_time : float
        Wall time of the IPOPT call, s.
    build_time : float
        Wall time spent building the NLP (0 when a built solver was reused), s.
    converged : bool
        True for ``Solve_Succeeded`` and ``Solved_To_Acceptable_Level``.

    """

    return_status: str
    iterations: int
    solve_time: float
    build_time: float
    converged: bool

    def line(self) -> str:
        """Return the one-line status report."""
        word = 'converged' if self.converged else 'NOT CONVERGED'
        return (f'solver: IPOPT {self.return_status} ({word}), {self.iterations} iterations, '
                f'{self.solve_time:.1f} s solve + {self.build_time:.1f} s build')


@dataclass(frozen=True)
class BoundResult:
    """
    The physical-limit bound of one configuration.

    The trajectory is the **verified** one: the optimal torque sequence
    replayed through :class:`tdectl_ros.core.simulate.Plant` from the
    configured initial state, sampled at the control instants
    ``t_k = k L`` (``k < K``, as ``simulate`` samples).  ``rmse`` is computed
    from it with the definitions of :mod:`tdectl_ros.core.metrics` (windows
    in :data:`tdectl_ros.bound.summary.WINDOWS`); ``optimiser_rmse`` is the
    whole-run RMSE of the optimiser's own (multiple-shooting) trajectory,
    for comparison.

    Attributes
    ----------
    t : numpy.ndarray, (K,)
        Control-sample times, s.
    q, qd, yd, u : numpy.ndarray, (K, n)
        Position (rad), velocity (rad/s), reference (rad) and the torque
        (N m) held over ``[t_k, t_k + L)``.
    joints : tuple of str
        Joint names.
    control_period, grid, duration : float
        ``L``, the torque grid and ``T``, s.
    limits : TorqueLimits
        The configured limits the torques respect.
    rmse : dict of str to numpy.ndarray
        Per-joint RMSE (rad) of the verified trajectory per window (NaN when empty).
    samples : dict of str to int
        Samples in each window.
    objective : float
        The optimiser's objective ``sum_k |q_k - yd_k|^2`` (all joints and samples), rad^2.
    optimiser_rmse : numpy.ndarray, (n,)
        Whole-run RMSE of the optimiser's trajectory, rad.
    verification_gap : float
        Largest ``|q|`` difference between the optimiser's shooting nodes and
        the verified trajectory at the same instants, rad.
    status : SolverStatus
        How IPOPT ended.
    on_limit_fraction : numpy.ndarray, (n,)
        Fraction of the samples at which the torque is within ``on_limit_tol``
        of either limit.
    on_limit_tol : float
        That tolerance, N m.
    u_grid : numpy.ndarray, (N, n)
        The optimal torque per grid interval, N m.
    x_nodes : numpy.ndarray, (N + 1, 2 n)
        The optimiser's state ``(q, qd)`` at the grid instants (a warm start).
    config_path : str or None
        The configuration file, when known.

    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    yd: np.ndarray
    u: np.ndarray
    joints: Tuple[str, ...]
    control_period: float
    grid: float
    duration: float
    limits: TorqueLimits
    rmse: Dict[str, np.ndarray]
    samples: Dict[str, int]
    objective: float
    optimiser_rmse: np.ndarray
    verification_gap: float
    status: SolverStatus
    on_limit_fraction: np.ndarray
    on_limit_tol: float
    u_grid: np.ndarray
    x_nodes: np.ndarray
    config_path: Optional[str] = None

    @property
    def converged(self) -> bool:
        """Return whether IPOPT reported a (possibly acceptable-level) optimum."""
        return self.status.converged

    @property
    def error(self) -> np.ndarray:
        """Tracking error ``q - yd``, rad, ``(K, n)``."""
        return self.q - self.yd

    # -- reports ---------------------------------------------------------------------
    def report(self) -> str:
        """Return the lines ``tdectl bound`` prints: RMSE per window and joint, status."""
        width = max(len(w.label) for w in WINDOWS)
        lines = [f'bound: grid {self.grid * 1e3:g} ms, L = {self.control_period * 1e3:g} ms, '
                 f'T = {self.duration:g} s, {self.t.size} samples, limits '
                 f'{list(self.limits.lower)} .. {list(self.limits.upper)} N m']
        head = ''.ljust(width) + '  ' + '  '.join(f'{j:>10}' for j in self.joints)
        lines.append('RMSE [rad] of the verified trajectory')
        lines.append('  ' + head)
        for w in WINDOWS:
            cells = ['       n/a' if not math.isfinite(v) else f'{v:10.4f}'
                     for v in self.rmse[w.name]]
            lines.append('  ' + w.label.ljust(width) + '  ' + '  '.join(cells))
        opt = '  '.join(f'{v:10.4f}' for v in self.optimiser_rmse)
        lines.append('  ' + 'optimiser'.ljust(width) + '  ' + opt
                     + f'   (whole run; objective {self.objective:.6g} rad^2, '
                     f'verification gap {self.verification_gap:.1e} rad)')
        frac = ', '.join(f'{j} {100.0 * f:.1f} %' for j, f in zip(self.joints,
                                                                  self.on_limit_fraction))
        lines.append(f'time on a limit: {frac}')
        lines.append(self.status.line())
        return '\n'.join(lines)

    def summary(self, path: Optional[PathLike] = None) -> BoundSummary:
        """Return the :class:`BoundSummary` of this result (what the summary file holds)."""
        return BoundSummary(joints=self.joints, control_period=self.control_period,
                            grid=self.grid, duration=self.duration, rmse=dict(self.rmse),
                            samples=dict(self.samples), converged=self.converged,
                            status=self.status.return_status, config=self.config_path,
                            path=None if path is None else str(path))

    # -- files -----------------------------------------------------------------------
    def write_csv(self, path: PathLike) -> Path:
        """
        Write the trajectory, one row per control sample; return the path.

        Columns ``t``, then per joint ``q_i, qd_i, yd_i, tau_cmd_i, u_i`` as
        ``tdectl simulate --csv`` writes them (here ``tau_cmd_i = u_i``: the
        optimal torque is inside the limits).  Floats are written
        repr-exact.
        """
        n = len(self.joints)
        head = ['t'] + [f'{c}_{i + 1}' for i in range(n)
                        for c in ('q', 'qd', 'yd', 'tau_cmd', 'u')]
        cols = [self.t[:, None]]
        for i in range(n):
            cols.append(np.stack([self.q[:, i], self.qd[:, i], self.yd[:, i], self.u[:, i],
                                  self.u[:, i]], axis=1))
        table = np.hstack(cols)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open('w', newline='') as fh:
            writer = csv.writer(fh)
            writer.writerow(head)
            writer.writerows([[repr(float(v)) for v in row] for row in table])
        return path

    def summary_dict(self) -> dict:
        """Return the content of the summary file as plain Python values."""
        def nums(values):
            return [None if not math.isfinite(float(v)) else float(v) for v in values]

        return {
            'kind': SUMMARY_KIND,
            'version': SUMMARY_VERSION,
            'config': self.config_path,
            'joints': list(self.joints),
            'control_period': float(self.control_period),
            'grid': float(self.grid),
            'duration': float(self.duration),
            'samples': int(self.t.size),
            'limits': {'effort_min': list(self.limits.lower),
                       'effort_max': list(self.limits.upper)},
            'windows': {w.name: {'label': w.label, 'start': w.start,
                                 'end': float(self.duration),
                                 'samples': int(self.samples[w.name]),
                                 'rmse': nums(self.rmse[w.name])} for w in WINDOWS},
            'optimiser': {'objective': float(self.objective),
                          'rmse_whole': nums(self.optimiser_rmse),
                          'verification_gap': float(self.verification_gap)},
            'solver': {'name': 'ipopt', 'status': self.status.return_status,
                       'converged': bool(self.status.converged),
                       'iterations': int(self.status.iterations),
                       'solve_time': float(self.status.solve_time),
                       'build_time': float(self.status.build_time)},
            'on_limit_fraction': nums(self.on_limit_fraction),
            'on_limit_tol': float(self.on_limit_tol),
        }

    def write_summary(self, path: PathLike) -> Path:
        """Write the YAML summary (read it back with :func:`~tdectl_ros.bound.load_bound`)."""
        import yaml
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        header = ('# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).\n'
                  '# RMSE in rad of the verified trajectory; windows on the control samples.\n')
        path.write_text(header + yaml.safe_dump(self.summary_dict(), sort_keys=False),
                        encoding='utf-8')
        return path

    def write_figure(self, path: PathLike, *, dpi: int = 110) -> Path:
        """
        Write a PNG: positions against the reference, and torques with both limits.

        Needs matplotlib (``pip install "tdectl_ros[plot]"``).
        """
        import matplotlib
        matplotlib.use('Agg', force=True)
        import matplotlib.pyplot as plt
        n = len(self.joints)
        fig, axes = plt.subplots(2, n, figsize=(6.0 * n, 6.5), sharex=True, squeeze=False)
        for j, name in enumerate(self.joints):
            ax = axes[0, j]
            ax.plot(self.t, self.yd[:, j], 'k--', lw=1.0, label='reference yd')
            ax.plot(self.t, self.q[:, j], 'C0', lw=1.2, label='bound q')
            ax.set_title(f'{name}: RMSE t >= 2 s = {self.rmse["from_2s"][j]:.4f} rad')
            ax.set_ylabel('position [rad]')
            ax.legend(loc='upper right', fontsize=8)
            ax = axes[1, j]
            ax.step(self.t, self.u[:, j], 'C1', lw=1.0, where='post', label='bound u')
            ax.axhline(self.limits.upper[j], color='r', ls=':', lw=1.0, label='limits')
            ax.axhline(self.limits.lower[j], color='r', ls=':', lw=1.0)
            ax.set_ylabel('torque [N m]')
            ax.set_xlabel('t [s]')
            ax.legend(loc='upper right', fontsize=8)
        mark = '' if self.converged else f'  -- NOT CONVERGED ({self.status.return_status})'
        fig.suptitle(f'Physical-limit bound, grid {self.grid * 1e3:g} ms{mark}')
        fig.tight_layout()
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        return path

    def write(self, out_dir: PathLike, *, figure: bool = True) -> Dict[str, Path]:
        """Write ``bound.csv``, ``bound_summary.yaml`` and ``bound.png`` into ``out_dir``."""
        out = Path(out_dir)
        files = {'csv': self.write_csv(out / 'bound.csv'),
                 'summary': self.write_summary(out / 'bound_summary.yaml')}
        if figure:
            files['figure'] = self.write_figure(out / 'bound.png')
        return files
