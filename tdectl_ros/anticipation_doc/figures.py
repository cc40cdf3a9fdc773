"""
The figures of ``docs/anticipation.md``.

* ``<case>.png`` for every figure case: per joint (columns), the position with
  the law's plan ``r``, the tracking error and the applied torque with the
  torque the plan expects, for the law, ``proposed`` and the bound's optimal
  trajectory;
* ``monte_carlo.png``: the empirical CDF of the joint-1 RMSE as a multiple
  of the bound (two windows) for both laws, and of the law's RMSE as a
  multiple of ``proposed``'s.

Drawn and written through :func:`tdectl_ros.analysis.plots.pyplot` and
:func:`~tdectl_ros.analysis.plots.save_figure`.
"""

from pathlib import Path
from typing import List, Union

import numpy as np

from .document import material_draws, worst_vs_proposed
from .study import CaseSeries, LAW, Study
from ..analysis.plots import pyplot, save_figure
from ..bound.summary import WINDOWS

__all__ = ['write_figures']

_LABEL = {w.name: w.label for w in WINDOWS}
_C_LAW, _C_BASE, _C_BOUND = 'tab:blue', 'tab:orange', 'k'
_TORQUE_MARGIN = 3.0     # y margin of the torque axes around the limits, N m


def _case_figure(s: CaseSeries, path: Path, dpi: int) -> Path:
    plt = pyplot()
    n = s.q.shape[1]
    fig, axes = plt.subplots(3, n, figsize=(6.0 * n, 9.0), sharex=True, squeeze=False)
    for j in range(n):
        ax = axes[0, j]
        ax.plot(s.t, s.yd[:, j], color='0.5', ls='--', lw=1.0, label='reference yd')
        ax.plot(s.t, s.q_bound[:, j], color=_C_BOUND, lw=1.0, label='bound q')
        ax.plot(s.t, s.q_proposed[:, j], color=_C_BASE, lw=0.9, label='proposed q')
        ax.plot(s.t, s.q[:, j], color=_C_LAW, lw=0.9, label=f'{LAW} q')
        ax.plot(s.t, s.plan[:, j], color=_C_LAW, ls=':', lw=1.0, label='plan r')
        ax.set_title(f'joint {j + 1}', fontsize=10)
        ax.set_ylabel('position [rad]')
        ax = axes[1, j]
        runs = ((s.q_bound, _C_BOUND, 'bound'), (s.q_proposed, _C_BASE, 'proposed'),
                (s.q, _C_LAW, LAW))
        for q, colour, label in runs:
            ax.plot(s.t, q[:, j] - s.yd[:, j], color=colour, lw=0.8, label=label)
        ax.plot(s.t, s.plan[:, j] - s.yd[:, j], color=_C_LAW, ls=':', lw=1.0,
                label='plan r - yd')
        ax.axhline(0.0, color='0.5', lw=0.5)
        ax.set_ylabel('error q - yd [rad]')
        ax = axes[2, j]
        ax.plot(s.t, s.u_bound[:, j], color=_C_BOUND, lw=0.8, label='bound u')
        ax.plot(s.t, s.u_proposed[:, j], color=_C_BASE, lw=0.6, label='proposed u')
        ax.plot(s.t, s.u[:, j], color=_C_LAW, lw=0.6, label=f'{LAW} u')
        ax.plot(s.t, s.tau_plan[:, j], color='tab:green', ls=':', lw=1.0,
                label='torque the plan expects')
        for lim in (s.lower[j], s.upper[j]):
            ax.axhline(lim, color='r', ls='--', lw=0.9)
        ax.set_ylim(s.lower[j] - _TORQUE_MARGIN, s.upper[j] + _TORQUE_MARGIN)
        ax.set_ylabel('torque [N m]')
        ax.set_xlabel('time [s]')
        for ax in axes[:, j]:
            ax.grid(True, alpha=0.3)
            ax.legend(loc='lower right', fontsize=7)
    fig.suptitle(f'case {s.name}: law {LAW}, proposed and the physical-limit bound')
    fig.tight_layout()
    return save_figure(fig, path, dpi)


def _cdf(ax, values: np.ndarray, colour: str, label: str) -> None:
    v = np.sort(values[np.isfinite(values)])
    if v.size:
        ax.step(v, np.arange(1, v.size + 1) / v.size, where='post', color=colour, label=label)


def _log_axis(ax) -> None:
    """Log x axis with plain major labels and no minor labels."""
    from matplotlib.ticker import NullFormatter, ScalarFormatter
    ax.set_xscale('log')
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())


def _mc_figure(study: Study, path: Path, dpi: int) -> Path:
    plt = pyplot()
    mc, s = study.monte_carlo, study.settings
    sel = material_draws(mc, s.material_bound)
    fig, axes = plt.subplots(1, 3, figsize=(16.0, 4.6))
    for ax, w in zip(axes[:2], ('from_2s', 'from_4s')):
        b = mc.bound[w][sel, 0]
        _cdf(ax, mc.base[w][sel, 0] / b, _C_BASE, 'proposed')
        _cdf(ax, mc.law[w][sel, 0] / b, _C_LAW, LAW)
        _log_axis(ax)
        ax.set_xlabel(f'joint-1 RMSE / bound, {_LABEL[w]}')
        ax.set_title(f'{int(sel.sum())} draws where the limits cost tracking', fontsize=9)
    worst = worst_vs_proposed(mc)
    ax = axes[2]
    for j, colour in zip(range(worst.shape[1]), ('tab:blue', 'tab:purple')):
        _cdf(ax, worst[:, j], colour, f'joint {j + 1}')
    ax.axvline(1.0 + s.worse_tolerance, color='r', ls='--', lw=0.9,
               label=f'{100.0 * s.worse_tolerance:g} % worse')
    _log_axis(ax)
    ax.set_xlabel(f'{LAW} RMSE / proposed RMSE (worst window)')
    ax.set_title(f'all {mc.n_draws} draws', fontsize=9)
    for ax in axes:
        ax.set_ylabel('share of draws')
        ax.grid(True, alpha=0.3, which='both')
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc='lower right', fontsize=8)
    fig.suptitle(f'Monte-Carlo study: {mc.n_draws} draws, T = {mc.duration:g} s')
    fig.tight_layout()
    return save_figure(fig, path, dpi)


def write_figures(study: Study, out_dir: Union[str, Path], *, dpi: int = 100) -> List[Path]:
    """Write the figures of ``study`` into ``out_dir``; return the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [_case_figure(s, out / f'{s.name}.png', dpi) for s in study.series]
    paths.append(_mc_figure(study, out / 'monte_carlo.png', dpi))
    return paths
