"""
PNG figures of one run or several overlaid runs (matplotlib, Agg backend).

One figure per quantity, one row of axes per joint, time in s on the x axis:

=================  ==============================================================
``positions.png``  measured position ``q`` (solid) and reference ``yd`` (dashed), rad
``errors.png``     tracking error ``q - yd``, rad
``torques.png``    commanded ``tau_cmd`` and applied ``u`` torque (and the effort the
                   robot reported, when recorded), N m; the limits as dashed lines
``d_hat.png``      TDE-error estimate ``D_hat``, rad/s^2
``theta_hat.png``  adaptive saturation-deviation bound ``theta_hat`` (paper Eq. 37)
=================  ==============================================================

With several runs every run keeps one colour across the figures; quantities a
run does not have (NaN, e.g. ``D_hat`` of a baseline law) are left out.
"""

from pathlib import Path
from typing import Any, List, Mapping, Optional, Protocol, Sequence, Tuple, Union

import numpy as np

__all__ = ['FIGURES', 'MatplotlibMissing', 'PlotSeries', 'plot_runs', 'pyplot',
           'require_matplotlib', 'save_figure']

#: File name, title, y label of each figure.
FIGURES = (
    ('positions.png', 'Joint position and reference', 'position [rad]'),
    ('errors.png', 'Tracking error q - yd', 'error [rad]'),
    ('torques.png', 'Commanded and applied torque', 'torque [N m]'),
    ('d_hat.png', 'TDE-error estimate D_hat', 'D_hat [rad/s^2]'),
    ('theta_hat.png', 'Adaptive saturation-deviation bound theta_hat', 'theta_hat [-]'),
)


class PlotSeries(Protocol):
    """What :func:`plot_runs` reads of a run (e.g. :class:`tdectl_ros.analysis.report.Series`)."""

    @property
    def joints(self) -> Sequence[str]:
        """Return the joint names."""

    @property
    def t(self) -> np.ndarray:
        """Return the sample times ``(K,)``, s."""

    @property
    def q(self) -> np.ndarray:
        """Return the positions ``(K, n)``, rad."""

    @property
    def yd(self) -> np.ndarray:
        """Return the reference ``(K, n)``, rad."""

    @property
    def u(self) -> np.ndarray:
        """Return the applied torque ``(K, n)``, N m."""

    @property
    def tau_cmd(self) -> np.ndarray:
        """Return the commanded torque ``(K, n)``, N m."""

    @property
    def effort(self) -> Optional[np.ndarray]:
        """Return the effort the robot reported ``(K, n)``, N m, or None."""

    @property
    def extra(self) -> Mapping[str, np.ndarray]:
        """Return the diagnostics by name (``D_hat``, ``theta_hat``), ``(K, n)``."""


class MatplotlibMissing(ImportError, ValueError):
    """matplotlib, the ``plot`` extra, is not installed."""


def require_matplotlib() -> None:
    """
    Check that matplotlib can be imported, before any work that ends in a figure.

    Raises
    ------
    MatplotlibMissing
        Naming the install command (a ``ValueError`` too, so a command prints
        it as one line).

    """
    import importlib.util
    if importlib.util.find_spec('matplotlib') is None:
        raise MatplotlibMissing('figures: expected matplotlib, got none installed; '
                                'pip install "tdectl_ros[plot]"')


def pyplot() -> Any:
    """
    Return ``matplotlib.pyplot`` on the non-interactive Agg backend.

    Every figure of the package is drawn through it, so no window opens and
    no display is needed.
    """
    require_matplotlib()
    import matplotlib
    matplotlib.use('Agg', force=True)
    import matplotlib.pyplot as plt
    return plt


def save_figure(fig: Any, path: Union[str, Path], dpi: int) -> Path:
    """Lay out ``fig``, write it to ``path`` (PNG by suffix) and close it; return the path."""
    path = Path(path)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path


def _has(values: np.ndarray) -> bool:
    return bool(np.any(np.isfinite(values)))


def plot_runs(runs: Sequence[Tuple[str, PlotSeries]], out_dir: Union[str, Path], *,
              limits: Optional[Tuple[np.ndarray, np.ndarray]] = None, dpi: int = 110
              ) -> List[Path]:
    """
    Write the figures of :data:`FIGURES` for ``runs`` into ``out_dir``.

    Parameters
    ----------
    runs:
        ``(label, series)`` pairs; ``series`` is a
        :class:`tdectl_ros.analysis.report.Series`.  All runs must have the
        same joints.
    out_dir:
        Directory for the PNG files (created if missing).
    limits:
        ``(effort_min, effort_max)`` per joint, N m, drawn on the torque
        figure; ``None`` draws none.
    dpi:
        Resolution of the PNG files.

    Returns
    -------
    list of Path
        The files written, in the order of :data:`FIGURES`.

    """
    plt = pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    joints = runs[0][1].joints
    for label, s in runs[1:]:
        if s.joints != joints:
            raise ValueError(f'plot_runs: run {label!r} has joints {s.joints}, '
                             f'the first run {joints}')
    n = len(joints)
    single = len(runs) == 1
    colours = plt.rcParams['axes.prop_cycle'].by_key()['color']
    written: List[Path] = []
    for name, title, ylabel in FIGURES:
        fig, axes = plt.subplots(n, 1, figsize=(11.5, 2.6 * n + 0.8), sharex=True,
                                 squeeze=False)
        for j, ax in enumerate(axes[:, 0]):
            for r, (label, s) in enumerate(runs):
                colour = colours[r % len(colours)]
                tag = '' if single else f'{label}: '
                if name == 'positions.png':
                    ax.plot(s.t, s.q[:, j], color=colour, lw=1.2, label=f'{tag}q')
                    ax.plot(s.t, s.yd[:, j], color='k' if single else colour, ls='--', lw=1.0,
                            label=f'{tag}yd (reference)')
                elif name == 'errors.png':
                    ax.plot(s.t, s.q[:, j] - s.yd[:, j], color=colour, lw=1.0,
                            label=f'{tag}q - yd')
                elif name == 'torques.png':
                    ax.plot(s.t, s.tau_cmd[:, j], color=colour, lw=0.9, alpha=0.6, ls='-.',
                            label=f'{tag}tau_cmd (commanded)')
                    ax.plot(s.t, s.u[:, j], color=colour if not single else colours[1],
                            lw=1.2, label=f'{tag}u (applied)')
                    if single and s.effort is not None and _has(s.effort[:, j]):
                        ax.plot(s.t, s.effort[:, j], color=colours[2], lw=0.8, ls=':',
                                label='effort (reported by the robot)')
                else:
                    key = 'D_hat' if name == 'd_hat.png' else 'theta_hat'
                    values = s.extra.get(key)
                    if values is not None and _has(values[:, j]):
                        ax.plot(s.t, values[:, j], color=colour, lw=1.0, label=f'{tag}{key}')
            if name == 'torques.png' and limits is not None:
                lo, hi = limits
                ax.axhline(lo[j], color='r', ls='--', lw=1.0, label=f'limits [{lo[j]:g}, '
                           f'{hi[j]:g}] N m')
                ax.axhline(hi[j], color='r', ls='--', lw=1.0)
            ax.set_ylabel(f'{joints[j]}\n{ylabel}')
            ax.grid(True, alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                # outside the axes: the curves stay visible
                ax.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), fontsize=8)
            else:
                ax.text(0.5, 0.5, 'not available for this law', ha='center', va='center',
                        transform=ax.transAxes, color='0.4')
        axes[-1, 0].set_xlabel('time [s]')
        runs_label = runs[0][0] if single else ', '.join(label for label, _ in runs)
        fig.suptitle(f'{title} ({runs_label})')
        written.append(save_figure(fig, out / name, dpi))
    return written
