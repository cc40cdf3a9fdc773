"""
The figures of the reproduction, in the spirit of the paper's Figs. 3-10, and the evidence.

Per case: ``case<N>/torques.png`` (paper Figs. 3, 8), ``positions.png``
(4, 9), ``errors.png`` (5, 10), ``d_hat.png`` (6) and ``theta_hat.png`` (7);
at the top level ``torque_demand.png`` and ``lemma1.png``.  Every figure is
drawn and written through :func:`tdectl_ros.analysis.plots.pyplot` and
:func:`~tdectl_ros.analysis.plots.save_figure`.
"""

from pathlib import Path
from typing import Any, List, Mapping, Tuple, Union

from .paper import Case
from .study import CASES, Law, Reading, Study
from .tables import fmt, TABLE2_METHODS
from ..analysis.plots import pyplot, save_figure

__all__ = ['PAPER_FIGURES', 'FIGURE_NAMES', 'write_figures']

#: Figure of the paper per (figure name, case).
PAPER_FIGURES: Mapping[Tuple[str, Case], int] = {
    ('torques', Case.LARGER_GAIN): 3, ('torques', Case.SMALLER_GAIN): 8,
    ('positions', Case.LARGER_GAIN): 4, ('positions', Case.SMALLER_GAIN): 9,
    ('errors', Case.LARGER_GAIN): 5, ('errors', Case.SMALLER_GAIN): 10,
    ('d_hat', Case.LARGER_GAIN): 6, ('theta_hat', Case.LARGER_GAIN): 7,
}

#: The per-case figures, in the order of the document's links.
FIGURE_NAMES = ('torques', 'positions', 'errors', 'd_hat', 'theta_hat')

_COLOURS: Mapping[Law, str] = {Law.TDE: 'tab:orange', Law.AUX: 'tab:green',
                               Law.MODEL: 'tab:purple', Law.PROPOSED: 'tab:blue'}

# y margin of the torque axes around the limits, N m
_TORQUE_MARGIN = 3.0


def _cf(name: str, case: Case) -> str:
    """Return ``'; cf. paper Fig. N'`` where the paper has the figure."""
    number = PAPER_FIGURES.get((name, case))
    return '' if number is None else f'; cf. paper Fig. {number}'


def _series(study: Study, law: Law, case: Case) -> Mapping[str, Any]:
    series = study.get(Reading.MAIN, law, case).series
    if series is None:
        raise ValueError(f'main/{law} case{int(case)}: expected a run with its time series, '
                         'got a reduced record only')
    return series


def write_figures(study: Study, out_dir: Union[str, Path], *, dpi: int = 100) -> List[Path]:
    """Write the figures of the main runs of ``study`` into ``out_dir``; return the paths."""
    plt = pyplot()
    out = Path(out_dir)
    written: List[Path] = []
    dem = study.evidence.demand
    lo, hi = dem.lower, dem.upper
    k2 = study.evidence.facts.k2
    for case in CASES:
        d = out / f'case{int(case)}'
        d.mkdir(parents=True, exist_ok=True)
        runs = [(law, _series(study, law, case)) for _, law in TABLE2_METHODS]
        tag = f'case {int(case)}, K2 = {fmt(k2[case][0], "g")}'
        # torques: one row per law, one column per joint
        fig, axes = plt.subplots(len(runs), 2, figsize=(11, 2.1 * len(runs) + 0.8),
                                 sharex=True, squeeze=False)
        for i, (law, s) in enumerate(runs):
            for j in range(2):
                ax = axes[i, j]
                ax.plot(s['t'], s['u'][:, j], color=_COLOURS[law], lw=0.6, label='u (applied)')
                ax.axhline(hi[j], color='r', ls='--', lw=0.9,
                           label=f'limits {lo[j]:g} / +{hi[j]:g} N m')
                ax.axhline(lo[j], color='r', ls='--', lw=0.9)
                ax.set_ylim(lo[j] - _TORQUE_MARGIN, hi[j] + _TORQUE_MARGIN)
                ax.set_title(f'{law.label}, joint {j + 1}', fontsize=9)
                ax.set_ylabel('torque [N m]')
                ax.grid(True, alpha=0.3)
                if i == 0:
                    ax.legend(loc='lower right', fontsize=7)
        for j in range(2):
            axes[-1, j].set_xlabel('time [s]')
        fig.suptitle(f'Applied control torques ({tag}{_cf("torques", case)})')
        written.append(save_figure(fig, d / 'torques.png', dpi))
        # positions and errors: one row per joint, every law
        for name in ('positions', 'errors'):
            fig, axes = plt.subplots(2, 1, figsize=(10, 6.2), sharex=True)
            for j in range(2):
                ax = axes[j]
                for law, s in runs:
                    y = s['q'][:, j] if name == 'positions' else s['q'][:, j] - s['yd'][:, j]
                    ax.plot(s['t'], y, color=_COLOURS[law], lw=0.9, label=law.label)
                if name == 'positions':
                    s0 = runs[0][1]
                    ax.plot(s0['t'], s0['yd'][:, j], 'k--', lw=1.0, label='reference yd')
                    ax.set_ylabel(f'joint {j + 1} position [rad]')
                else:
                    ax.set_ylabel(f'joint {j + 1} error q - yd [rad]')
                    ax.axhline(0.0, color='k', lw=0.5)
                ax.grid(True, alpha=0.3)
                ax.legend(loc='upper right', fontsize=7)
            axes[-1].set_xlabel('time [s]')
            what = 'Joint positions and reference' if name == 'positions' else 'Tracking errors'
            fig.suptitle(f'{what} ({tag}{_cf(name, case)})')
            written.append(save_figure(fig, d / f'{name}.png', dpi))
        # D_hat and theta_hat of the proposed law
        s = _series(study, Law.PROPOSED, case)
        for key, name, ylabel, title in (
                ('D_hat', 'd_hat', 'D_hat [rad/s^2]', 'TDE-error estimate D_hat'),
                ('theta_hat', 'theta_hat', 'theta_hat [-]',
                 'Adaptive saturation-deviation bound theta_hat')):
            fig, axes = plt.subplots(2, 1, figsize=(10, 5.6), sharex=True)
            for j in range(2):
                axes[j].plot(s['t'], s[key][:, j], color=_COLOURS[Law.PROPOSED], lw=0.7,
                             label=f'{key}, joint {j + 1} (proposed)')
                axes[j].set_ylabel(f'joint {j + 1}\n{ylabel}')
                axes[j].grid(True, alpha=0.3)
                axes[j].legend(loc='upper right', fontsize=8)
            axes[-1].set_xlabel('time [s]')
            fig.suptitle(f'{title}, proposed law ({tag}{_cf(name, case)})')
            written.append(save_figure(fig, d / f'{name}.png', dpi))
    written.append(_torque_demand_figure(study, out / 'torque_demand.png', dpi))
    written.append(_lemma1_figure(study, out / 'lemma1.png', dpi))
    return written


def _torque_demand_figure(study: Study, path: Path, dpi: int) -> Path:
    plt = pyplot()
    dem = study.evidence.demand
    fig, axes = plt.subplots(2, 1, figsize=(10, 5.6), sharex=True)
    for j in range(2):
        ax = axes[j]
        ax.plot(dem.t, dem.u_id[:, j], 'k', lw=1.0,
                label='inverse-dynamics torque along yd (with disturbance)')
        ax.axhline(dem.upper[j], color='r', ls='--', lw=0.9, label='limits')
        ax.axhline(dem.lower[j], color='r', ls='--', lw=0.9)
        ax.fill_between(dem.t, dem.upper[j], dem.u_id[:, j],
                        where=dem.u_id[:, j] > dem.upper[j], color='r', alpha=0.25,
                        label=f'above +{dem.upper[j]:g} N m: {100.0 * dem.above[j]:.1f} % '
                        'of the time')
        ax.set_ylabel(f'joint {j + 1} torque [N m]')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='lower right', fontsize=7)
    span = study.evidence.facts.reference_period
    axes[-1].set_xlabel(f'time [s] (one {span:g} s period of the reference)')
    fig.suptitle(f'Torque the trajectory needs ({dem.gravity} gravity)')
    return save_figure(fig, path, dpi)


def _lemma1_figure(study: Study, path: Path, dpi: int) -> Path:
    plt = pyplot()
    lem = study.evidence.lemma1
    fig, ax = plt.subplots(1, 1, figsize=(10, 3.6))
    for one, colour in ((lem.paper, 'tab:red'), (lem.alternative, 'tab:blue')):
        mb = ', '.join(f'{v:g}' for v in one.mbar)
        ax.plot(lem.t, one.rho_t, color=colour, lw=1.2, label=f'Mbar = diag({mb})')
    ax.axhline(1.0, color='k', ls='--', lw=0.9, label='Lemma 1 bound')
    ax.set_xlabel('time along the reference [s]')
    ax.set_ylabel('spectral radius of\nI - M(yd)^-1 Mbar [-]')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='upper right', fontsize=8)
    fig.suptitle('Lemma 1 along the reference trajectory')
    return save_figure(fig, path, dpi)
