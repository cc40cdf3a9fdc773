"""
``docs/reproduction.md``: the template ``template.md`` filled with the numbers of a study.

The template holds all the prose, in named blocks (a line ``%% name`` starts
one); every number of the document is a ``${field}`` filled here from the
:class:`~.study.Study` (its runs, evidence, settings and run information) or
from the :class:`~.paper.Paper`.  :func:`render_doc` is a pure function of
those two, so a study whose numbers are all NaN renders a document whose only
digits are the template's equation and figure numbers
(``test/reproduce/test_document.py``).  A block is filled with exactly its
fields: a missing or an unused field raises.
"""

from importlib import resources
from typing import Any, Dict, Sequence, Union

import numpy as np

from .figures import FIGURE_NAMES
from .paper import Case, PAPER, Paper
from .study import (CASES, GRAVITY_PRINTED_LAWS, Law, MissingRunError, Reading, Study,
                    Variant)
from .tables import (ablation_rows, Check, fmt, guard_head, guard_rows, markdown_table,
                     METRIC_HEAD, recommended_rows, sensitivity_rows, table2_markdown,
                     table2_rows, to_ms, verdict)
from ..docgen import Filler, read_blocks, template_fields

__all__ = ['TEMPLATE', 'BLOCKS', 'template_blocks', 'template_fields', 'render_doc']

#: The template file, shipped inside the package.
TEMPLATE = 'template.md'

#: The blocks the template must define.
BLOCKS = ('document', 'quick_note', 'chatter_caused', 'chatter_mixed', 'floor_exceeded',
          'floor_not_exceeded', 'recommended', 'recommended_best', 'recommended_not_best',
          'recommended_omitted', 'figures', 'no_figures', 'full_sections', 'gravity_missing',
          'zeros_coarse', 'guard_note_zero', 'guard_note', 'full_sections_omitted')


def template_blocks(text: str = '') -> Dict[str, str]:
    """
    Split the template into its blocks (``name -> text``).

    ``text`` defaults to the shipped template.  Text before the first marker
    is a comment.  Blocks lose their leading and trailing blank lines, except
    ``document``, which ends with one newline.

    Raises
    ------
    ValueError
        If the blocks are not exactly :data:`BLOCKS`.

    """
    if not text:
        text = resources.files(__package__).joinpath(TEMPLATE).read_text(encoding='utf-8')
    return read_blocks(text, BLOCKS, TEMPLATE)


def _filler() -> Filler:
    return Filler(template_blocks(), TEMPLATE)


Numbers = Union[Sequence[float], np.ndarray]


def _list(values: Numbers, spec: str = 'g') -> str:
    return ', '.join(fmt(v, spec) for v in values)


def _diag(values: Numbers) -> str:
    return f'diag({_list(values)})'


def _words(items: Sequence[str]) -> str:
    """Join ``items`` as ``'a'``, ``'a and b'``, ``'a, b and c'``."""
    if not items:
        raise ValueError('expected at least one item to list, got none')
    return items[0] if len(items) == 1 else ', '.join(items[:-1]) + ' and ' + items[-1]


def _range(values: Numbers, spec: str = '.4f') -> str:
    return f'{fmt(min(values), spec)}-{fmt(max(values), spec)}'


def _checks(checks: Sequence[Check]) -> str:
    return '\n'.join(f'- case {int(c.case)}: {c.claim}: '
                     f'{"holds" if c.holds else "**does not hold**"}. {c.evidence}.'
                     for c in checks)


def _episodes(u: np.ndarray, upper: float) -> float:
    """Count the separate intervals of one period of ``u`` above ``upper`` (NaN: undefined)."""
    if not (np.all(np.isfinite(u)) and np.isfinite(upper)):
        return float('nan')
    above = u > upper
    if above.all():
        return 1.0
    return float(np.sum(above & ~np.roll(above, 1)))


def _paper_resolution(paper: Paper) -> float:
    """Return the resolution of Table II's saturation times, s (from the printed decimals)."""
    decimals = set()
    for c in paper.table2:
        whole, _, frac = c.saturation_time.partition('.')
        if not (whole.isdigit() and frac.isdigit()):
            return float('nan')
        decimals.add(len(frac))
    return 10.0 ** -max(decimals)


def _paper_saturation_range(paper: Paper) -> str:
    times = [c.saturation_time for c in paper.table2 if c.joint == 1]
    return f'{min(times, key=float)}-{max(times, key=float)}'


def _metrics_text(m: Any) -> Dict[str, str]:
    return {'rmse': _list(m.rmse, '.4f'), 'mape': _list(m.mape, '.2f'),
            'saturation_time': _list(m.saturation_time, '.4f'),
            'chattering': _list(m.chattering, '.0f')}


def _scope(study: Study) -> str:
    s = study.settings
    return '--quick' if s.quick else '--no-ablations' if not s.ablations else 'tdectl reproduce'


def _recommended(study: Study, fill: Filler) -> str:
    """Item 3 of the verdict: recommended.yaml against the baselines at the same L and Mbar."""
    try:
        rec = study.get(Reading.RECOMMENDED, Law.PROPOSED, Case.LARGER_GAIN, Variant.RECOMMENDED)
        base = [(law, study.get(Reading.COARSE, law, Case.LARGER_GAIN, Variant.MBAR_LEMMA1))
                for law in (Law.TDE, Law.AUX)]
    except MissingRunError as err:
        return fill('recommended_omitted', missing=str(err.key), scope=_scope(study))
    f = study.evidence.facts
    m = rec.final
    best = all(np.all(m.rmse < r.final.rmse) and m.saturation_time[0] < r.final.saturation_time[0]
               for _, r in base)
    baselines = '; '.join(f'{law.label}: RMSE {_list(r.final.rmse, ".4f")} rad, saturation '
                          f'time {fmt(r.final.saturation_time[0])} s' for law, r in base)
    return fill('recommended', mbar=_diag(f.recommended_mbar), j=_diag(f.recommended_j),
                compensation=f.recommended_compensation, u_prev=f.recommended_u_prev,
                period_ms=to_ms(rec.period),
                chattering_ref=_list(study.evidence.demand.chattering_ref, '.0f'),
                baselines=baselines,
                comparison=fill('recommended_best' if best else 'recommended_not_best'),
                **_metrics_text(m))


def _full_sections(study: Study, fill: Filler, paper: Paper) -> str:
    s = study.settings
    try:
        sens = markdown_table(sensitivity_rows(study, paper), METRIC_HEAD)
        abl = markdown_table(ablation_rows(study), METRIC_HEAD)
        rec = markdown_table(recommended_rows(study), METRIC_HEAD)
    except MissingRunError as err:
        return fill('full_sections_omitted', missing=str(err.key), scope=_scope(study))
    missing = [law.label for law in Law if law not in GRAVITY_PRINTED_LAWS]
    dem = study.evidence.demand
    period = study.evidence.facts.reference_period
    zero = [g for g in s.mape_guards if g == 0.0]
    return fill(
        'full_sections', short_duration=fmt(s.short_duration, 'g'),
        coarse_period_ms=to_ms(s.coarse_period), duration=fmt(s.duration, 'g'),
        gravity_note=fill('gravity_missing', laws=_words(missing)) if missing else '',
        sensitivity=sens, guards=markdown_table(guard_rows(study), guard_head(study)),
        guard_note=(fill('guard_note_zero', zero_guard=fmt(zero[0], 'g')) if zero
                    else fill('guard_note')),
        period_ms=to_ms(s.period), short_reference_periods=fmt(s.short_duration / period, 'g'),
        short_episodes=fmt(_episodes(dem.u_id[:, 0], dem.upper[0]), '.0f'), ablation=abl,
        recommended=rec)


def render_doc(study: Study, *, figures_rel: str = 'reproduction', paper: Paper = PAPER) -> str:
    """
    Render ``docs/reproduction.md`` from ``study`` and ``paper``.

    ``figures_rel`` is the figures' directory relative to the document.
    """
    fill = _filler()
    s = study.settings
    ev = study.evidence
    f = ev.facts
    dem, dem_p, lem = ev.demand, ev.demand_as_printed, ev.lemma1
    checks = verdict(study)
    checks_alt = verdict(study, Variant.MBAR_LEMMA1)
    tde_laws = [law for law in Law if law.uses_mbar]

    # Lemma 1: where the chattering sits, and the same runs with the other Mbar
    split = '; '.join(f'{law.label} {fmt(ev.chatter[law].inside[0], ".0f")} vs '
                      f'{fmt(ev.chatter[law].outside[0], ".0f")}' for law in tde_laws)
    ratios = [ev.chatter[law].inside[0] / ev.chatter[law].outside[0] for law in tde_laws]
    caused = min(ratios) > s.chatter_ratio
    fraction = ev.chatter[Law.PROPOSED].fraction
    mbar_runs = []
    for law in (Law.TDE, Law.AUX, Law.PROPOSED):
        for variant, what in ((Variant.PAPER, 'the paper Mbar'),
                              (Variant.MBAR_LEMMA1, 'the Lemma 1 Mbar')):
            m = study.get(Reading.MAIN, law, Case.LARGER_GAIN, variant).final
            mbar_runs.append(f'{law.label} with {what}: RMSE {_list(m.rmse, ".4f")} rad, '
                             f'joint-1 saturation {fmt(m.saturation_time[0])} s, chattering '
                             f'{_list(m.chattering, ".0f")} N m/s')

    # torque demand: the floor every law must saturate for, against the measured times
    floor = float(dem.above[0]) * s.duration
    measured = [float(study.get(Reading.MAIN, law, case).final.saturation_time[0])
                for law in Law for case in CASES]
    floor_block = 'floor_exceeded' if min(measured) > floor else 'floor_not_exceeded'

    classes = s.torque_classes
    torque_classes = ', '.join(f'ratio <= {fmt(bound, "g")} "{label}"'
                               for bound, label in classes[:-1])
    torque_classes += f', above "{classes[-1][1]}"'

    if study.info.figures:
        links = ', '.join(f'[{n}]({figures_rel}/case{int(c)}/{n}.png)' for c in CASES
                          for n in FIGURE_NAMES)
        figures = fill('figures', figure_links=links, figures_rel=figures_rel)
    else:
        figures = fill('no_figures')

    info = study.info
    timings = list(study.timings.values())
    friction = {'position': f'{fmt(f.friction_coeff, "g")} sin(q) as printed',
                'velocity': f'{fmt(f.friction_coeff, "g")} sin(qd)',
                'none': 'none'}[f.friction]
    return fill(
        'document',
        quick_note=('\n' + fill('quick_note', period_ms=to_ms(s.period),
                                duration=fmt(s.duration, 'g')) + '\n' if s.quick else ''),
        n_checks=str(len(checks)), n_held=str(sum(c.holds for c in checks)),
        n_failed=str(sum(not c.holds for c in checks)),
        period_ms=to_ms(s.period), duration=fmt(s.duration, 'g'), gravity=f.gravity,
        disturbance_read=paper.disturbance_read, checks=_checks(checks),
        paper_mbar=_diag(lem.paper.mbar),
        rho_paper_trajectory=fmt(lem.paper.trajectory.max_spectral_radius, '.2f'),
        rho_paper_workspace=fmt(lem.paper.workspace.max_spectral_radius, '.2f'),
        worst_q2=fmt(lem.paper.trajectory.worst_q_radius[-1], '.2f'),
        tde_laws=_words([law.label for law in tde_laws]), alt_mbar=_diag(lem.alternative.mbar),
        rho_alt_trajectory=fmt(lem.alternative.trajectory.max_spectral_radius, '.2f'),
        rho_alt_workspace=fmt(lem.alternative.workspace.max_spectral_radius, '.2f'),
        chatter_fraction=fmt(100.0 * fraction, '.0f'), chatter_split=split,
        chatter_conclusion=fill('chatter_caused' if caused else 'chatter_mixed'),
        mbar_runs='; '.join(mbar_runs),
        upper_1=fmt(dem.upper[0], 'g'), above_1=fmt(100.0 * dem.above[0], '.1f'),
        reference_period=fmt(f.reference_period, 'g'), max_1=fmt(dem.highest[0], '.1f'),
        lower_1=fmt(dem.lower[0], 'g'), below_1=fmt(100.0 * dem.below[0], '.1f'),
        min_2=fmt(dem.lowest[1], '.1f'), max_2=fmt(dem.highest[1], '.1f'), floor=fmt(floor, '.1f'),
        floor_conclusion=fill(floor_block, saturation_range=_range(measured)),
        paper_saturation_range=_paper_saturation_range(paper),
        above_1_printed=fmt(100.0 * dem_p.above[0], '.1f'),
        max_1_printed=fmt(dem_p.highest[0], '.1f'),
        recommended=_recommended(study, fill),
        model_law=Law.MODEL.label, n_held_alt=str(sum(c.holds for c in checks_alt)),
        n_checks_alt=str(len(checks_alt)), checks_alt=_checks(checks_alt),
        mape_guard=fmt(s.mape_guard, 'g'), chattering_ref=_list(dem.chattering_ref, '.0f'),
        torque_classes=torque_classes, table2=table2_markdown(table2_rows(study, paper)),
        figures=figures, full_sections=_full_sections(study, fill, paper) + '\n',
        paper_resolution=fmt(_paper_resolution(paper), 'g'),
        aux_rates=_range(f.aux_rates, '.0f'), euler_limit_ms=fmt(f.euler_limit * 1e3, '.2g'),
        coarse_period_ms=to_ms(s.coarse_period),
        n_reference_periods=fmt(s.duration / f.reference_period, 'g'),
        gravity_printed=paper.gravity_printed, gravity_corrected=paper.gravity_corrected,
        disturbance_printed=paper.disturbance_printed, compensation=f.paper_compensation,
        integration=f.integration,
        reference_zeros=_words([fmt(z, 'g') for z in f.reference_zeros]),
        zeros_coarse=(fill('zeros_coarse', coarse_period_ms=to_ms(s.coarse_period))
                      if f.zeros_on_coarse_grid and s.coarse_period != s.period else ''),
        mape_guards=_words([fmt(g, 'g') for g in s.mape_guards]), ref23=paper.ref23,
        law_tde=Law.TDE.value, law_aux=Law.AUX.value, law_model=Law.MODEL.value,
        friction=friction, q0=_list(f.q0), theta0=_list(f.theta0),
        command=info.command, wall_time=fmt(info.wall_time, '.0f'),
        n_batches=str(len(timings)),
        longest_batch=fmt(max((t.wall for t in timings), default=float('nan')), '.0f'),
        cpu_time=fmt(sum(t.cpu for t in timings), '.0f'),
        machine=info.machine, cpu_count=str(info.cpu_count), python=info.python,
        numpy=info.numpy, system=info.system, load=fmt(info.load, '.1f'),
        backend=info.backend)
