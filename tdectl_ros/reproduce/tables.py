"""
The tables of the reproduction.

Table II next to the paper's, the verdict, and the sensitivity, MAPE-guard,
ablation and recommended-setting tables.

Every function reads a :class:`~.study.Study` and asks it for the runs it
needs by :class:`~.study.RunKey`; a run the study does not have raises
:class:`~.study.MissingRunError` (the document then leaves the table out and
says why).  Law labels come from the law registry (:attr:`.study.Law.label`).
"""

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Mapping, Sequence, Tuple, Union

import numpy as np

from .paper import Case, PAPER, Paper
from .study import (ABLATIONS, CASES, GRAVITY_PRINTED_LAWS, Law, Reading, RunRecord, Settings,
                    Study, Variant)
from ..core import Metrics

__all__ = ['TABLE2_METHODS', 'TABLE2_COLUMNS', 'METRIC_HEAD', 'Check', 'fmt', 'to_ms',
           'torque_class', 'table2_rows', 'table2_markdown', 'write_table2', 'verdict',
           'markdown_table', 'metric_row', 'sensitivity_rows', 'guard_head', 'guard_rows',
           'ablation_rows', 'recommended_rows']

#: Table II method of the paper -> our law; [37] has two stand-ins.
TABLE2_METHODS: Tuple[Tuple[str, Law], ...] = (
    ('[23]', Law.TDE), ('[37]', Law.AUX), ('[37]', Law.MODEL), ('Proposed', Law.PROPOSED))

TABLE2_COLUMNS = ('Gain', 'Method', 'Our law', 'Joint', 'Torque (paper)', 'Torque (ours)',
                  'Saturation time paper [s]', 'Saturation time ours [s]', 'MAPE paper [%]',
                  'MAPE ours [%]', 'MAPE excluded samples', 'RMSE [rad]', 'max abs(e) [rad]',
                  'Chattering index [N m/s]')

METRIC_HEAD = ('run', 'L / T', 'sat. time j1, j2 [s]', 'MAPE j1, j2 [%]', 'RMSE j1, j2 [rad]',
               'max abs(e) j1, j2 [rad]', 'chattering j1, j2 [N m/s]')


def fmt(x: Union[float, np.floating], spec: str = '.4f') -> str:
    """Format a number; ``'nan'`` for anything not finite."""
    return format(float(x), spec) if np.isfinite(x) else 'nan'


def _join(values: np.ndarray, spec: str) -> str:
    return ', '.join(fmt(v, spec) for v in values)


def to_ms(seconds: float) -> str:
    """Convert a period in seconds to a string in milliseconds (``'0.1'`` for 1e-4 s)."""
    return fmt(seconds * 1e3, 'g')


def torque_class(chattering: float, reference: float,
                 classes: Sequence[Tuple[float, str]] = Settings.torque_classes) -> str:
    """
    Return the Table II torque label of a chattering index.

    The ratio ``chattering / reference`` (``reference``: the index of the
    clipped ideal torque) is compared with the upper bounds of ``classes``
    (default :attr:`Settings.torque_classes`); ``'diverged'`` for a
    non-finite index.
    """
    if not np.isfinite(chattering):
        return 'diverged'
    ratio = chattering / reference
    for bound, label in classes:
        if ratio <= bound:
            return label
    return classes[-1][1]


# --------------------------------------------------------------------------- Table II


def table2_rows(study: Study, paper: Paper = PAPER) -> List[Dict[str, str]]:
    """
    Build Table II: the paper's cells next to ours, one row per (case, law, joint).

    Both [37] stand-ins carry the paper's [37] values.
    """
    ref = study.evidence.demand.chattering_ref
    rows = []
    for case in CASES:
        for method, law in TABLE2_METHODS:
            m = study.get(Reading.MAIN, law, case).final
            for j in (1, 2):
                cell = paper.cell(case, method, j)
                chat = float(m.chattering[j - 1])
                rows.append({
                    'Gain': case.gain, 'Method': method, 'Our law': law.label, 'Law': law.value,
                    'Joint': f'Joint {j}', 'Torque (paper)': cell.torque,
                    'Torque (ours)': torque_class(chat, ref[j - 1], study.settings.torque_classes),
                    'Saturation time paper [s]': cell.saturation_time,
                    'Saturation time ours [s]': fmt(m.saturation_time[j - 1]),
                    'MAPE paper [%]': cell.mape, 'MAPE ours [%]': fmt(m.mape[j - 1]),
                    'MAPE excluded samples': fmt(m.mape_excluded[j - 1], '.0f'),
                    'RMSE [rad]': fmt(m.rmse[j - 1]),
                    'max abs(e) [rad]': fmt(m.max_abs_error[j - 1]),
                    'Chattering index [N m/s]': fmt(chat, '.1f'),
                })
    return rows


def markdown_table(rows: Sequence[Sequence[str]], head: Sequence[str]) -> str:
    """Render ``rows`` (one cell per column of ``head``) as a markdown table."""
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    lines += ['| ' + ' | '.join(str(c) for c in r) + ' |' for r in rows]
    return '\n'.join(lines)


def table2_markdown(rows: Sequence[Mapping[str, str]]) -> str:
    """Render Table II rows as markdown (repeated Gain / Method / law cells left blank)."""
    shown = []
    prev: Tuple[str, str] = ('', '')
    for r in rows:
        r2 = dict(r)
        key = (r['Gain'], r['Our law'])
        if key == prev:
            r2['Gain'] = r2['Method'] = r2['Our law'] = ''
        elif r['Gain'] == prev[0]:
            r2['Gain'] = ''
        prev = key
        shown.append([r2[c] for c in TABLE2_COLUMNS])
    return markdown_table(shown, TABLE2_COLUMNS)


def write_table2(rows: Sequence[Mapping[str, str]], out_dir: Union[str, Path], *,
                 note: str = '') -> List[Path]:
    """Write ``table2.md`` and ``table2.csv`` into ``out_dir``; return the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = out / 'table2.md'
    md.write_text('# Table II: paper vs this reproduction\n\n' + (note + '\n\n' if note else '')
                  + table2_markdown(rows) + '\n')
    path_csv = out / 'table2.csv'
    cols = list(rows[0].keys()) if rows else list(TABLE2_COLUMNS)
    with open(path_csv, 'w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    return [md, path_csv]


# --------------------------------------------------------------------------- verdict


@dataclass(frozen=True)
class Check:
    """One claim of the paper checked on our numbers, in one case."""

    claim: str
    case: Case
    holds: bool
    evidence: str


def _variant_of(law: Law, variant: Variant) -> Variant:
    """Return the member of ``law`` that stands for ``variant`` (no Mbar variant without Mbar)."""
    if variant is Variant.MBAR_LEMMA1 and not law.uses_mbar:
        return Variant.PAPER
    return variant


def verdict(study: Study, variant: Variant = Variant.PAPER) -> List[Check]:
    """
    Check the paper's claims on the main runs; one :class:`Check` per claim and case.

    ``variant`` selects the members (e.g. :attr:`Variant.MBAR_LEMMA1`); the
    model-based stand-in has no Mbar and is then taken as it is.
    """
    s = study.settings
    ref = study.evidence.demand.chattering_ref
    theta0 = float(np.max(np.abs(study.evidence.facts.theta0)))
    others = (Law.TDE, Law.AUX, Law.MODEL)
    out = []
    for case in CASES:
        rec = {law: study.get(Reading.MAIN, law, case, _variant_of(law, variant))
               for _, law in TABLE2_METHODS}
        m = {law: r.final for law, r in rec.items()}
        p = m[Law.PROPOSED]
        for name, attr in (('MAPE', 'mape'), ('RMSE', 'rmse')):
            ok = all(np.all(getattr(p, attr) < getattr(m[o], attr)) for o in others)
            ev = '; '.join(f'{law.label} {_join(getattr(m[law], attr), ".4g")}' for law in m)
            out.append(Check(f'smaller tracking error ({name}, both joints) than [23] and [37]',
                             case, bool(ok), ev))
        ok = all(p.saturation_time[0] < m[o].saturation_time[0] for o in others)
        ev = '; '.join(f'{law.label} {fmt(m[law].saturation_time[0])} s' for law in m)
        out.append(Check('shorter joint-1 saturation time than [23] and [37]', case, bool(ok),
                         ev))
        labels = [torque_class(float(p.chattering[j]), ref[j], s.torque_classes) for j in range(2)]
        ok = all(lab == s.torque_classes[0][1] for lab in labels)
        ev = (f'chattering index {_join(p.chattering, ".0f")} N m/s vs {_join(ref, ".0f")} '
              f'for the clipped ideal torque ({labels[0]}, {labels[1]})')
        out.append(Check('smooth torque (proposed)', case, bool(ok), ev))
        r = rec[Law.PROPOSED]
        ok = bool(r.theta_lambda_span[1] < s.theta_constant_tol * theta0)
        ends = float(r.theta_final[0])
        ev = (f'joint-2 saturation time {fmt(p.saturation_time[1])} s; theta_hat_2 deviates '
              f'from pure leakage by at most {fmt(r.theta_lambda_span[1], ".3g")} (total span '
              f'{fmt(r.theta_span[1], ".3g")}, theta_hat_1 span {fmt(r.theta_span[0], ".3g")}'
              + (f', theta_hat_1 ends at {fmt(ends, ".3g")}: with Eq. (37) as printed (signed '
                 'lambda2) the "bound" goes negative' if ends < 0.0 else '') + ')')
        out.append(Check('theta_hat of joint 2 constant (changes by less than '
                         f'{fmt(100.0 * s.theta_constant_tol, "g")} % of theta(0) beyond the '
                         'leakage decay)', case, ok, ev))
    return out


# --------------------------------------------------------------------------- metric tables


def metric_row(label: str, rec: RunRecord, horizon: float) -> List[str]:
    """One row of :data:`METRIC_HEAD`: ``rec`` over ``[0, horizon)``."""
    m: Metrics = rec.at(horizon)
    cells = [label, f'{to_ms(rec.period)} ms / {fmt(horizon, "g")} s']
    for name, spec in (('saturation_time', '.4f'), ('mape', '.2f'), ('rmse', '.4f'),
                       ('max_abs_error', '.3f'), ('chattering', '.0f')):
        cells.append(_join(getattr(m, name), spec))
    return cells


def _diag(values: Sequence[float]) -> str:
    return 'diag(' + ', '.join(fmt(v, 'g') for v in values) + ')'


def sensitivity_rows(study: Study, paper: Paper = PAPER) -> List[List[str]]:
    """Rows of the sensitivity table: each open reading, ours first, then the other."""
    s = study.settings
    rows: List[List[str]] = []
    for case in CASES:
        c = f'case{int(case)}'
        for law in Law:
            base = study.get(Reading.MAIN, law, case)
            tag = f'{c} {law.label}'
            rows.append(metric_row(f'{tag}: default reading', base, s.duration))
            rows.append(metric_row(f'{tag}: L = {to_ms(s.coarse_period)} ms',
                                   study.get(Reading.COARSE, law, case), s.duration))
            for h in s.horizons:
                if h < s.duration:
                    rows.append(metric_row(f'{tag}: T = {fmt(h, "g")} s', base, h))
            if law in GRAVITY_PRINTED_LAWS:
                rows.append(metric_row(f'{tag}: gravity as printed',
                                       study.get(Reading.GRAVITY_PRINTED, law, case),
                                       s.short_duration))
            rows.append(metric_row(f'{tag}: disturbance as printed ({paper.disturbance_printed})',
                                   study.get(Reading.MAIN, law, case, Variant.DIST_PRINTED),
                                   s.duration))
        p = study.get(Reading.MAIN, Law.PROPOSED, case)
        rows.append(metric_row(f'{c} proposed: compensation paper (default)', p,
                               s.short_duration))
        for reading, what in ((Reading.COMPENSATION_DERIVED, 'derived'),
                              (Reading.COMPENSATION_NONE, 'none')):
            rows.append(metric_row(f'{c} proposed: compensation {what}',
                                   study.get(reading, Law.PROPOSED, case), s.short_duration))
    return rows


def guard_head(study: Study) -> List[str]:
    """Header of the MAPE-guard table."""
    return ['run'] + [f'guard {fmt(g, "g")} rad' for g in study.settings.mape_guards]


def guard_rows(study: Study) -> List[List[str]]:
    """Rows of the MAPE-guard table: MAPE and excluded samples per guard (main runs)."""
    rows = []
    for case in CASES:
        for _, law in TABLE2_METHODS:
            r = study.get(Reading.MAIN, law, case)
            cells = [f'case{int(case)} {law.label}']
            for g in study.settings.mape_guards:
                cells.append(_join(r.mape_by_guard[g], '.3g') + ' ('
                             + _join(r.excluded_by_guard[g], '.0f') + ')')
            rows.append(cells)
    return rows


_ABLATION_LABELS: Mapping[Reading, str] = {
    Reading.NO_OBSERVER: 'without observer',
    Reading.AUX_OFF: 'aux_system off',
    Reading.AUX_NO_NORM_TERM: 'aux_system no_norm_term',
    Reading.NO_ADAPTIVE: 'without adaptive bound',
    Reading.COMPENSATION_DERIVED: 'Eq. (44) derived sign',
    Reading.COMPENSATION_NONE: 'no compensation term',
}


def ablation_rows(study: Study) -> List[List[str]]:
    """Rows of the ablation table of the proposed law."""
    s = study.settings
    Ts = s.short_duration
    mb = f'Mbar = {_diag(s.mbar_lemma1)} (Lemma 1)'
    j = f'J = {fmt(s.j_alt, "g")}'
    P = Law.PROPOSED
    rows = []
    for case in CASES:
        c = f'case{int(case)}'
        rows.append(metric_row(f'{c} full (paper setting)', study.get(Reading.MAIN, P, case), Ts))
        for reading in ABLATIONS:
            rows.append(metric_row(f'{c} {_ABLATION_LABELS[reading]}',
                                   study.get(reading, P, case), Ts))
        rows.append(metric_row(f'{c} {mb}',
                               study.get(Reading.MAIN, P, case, Variant.MBAR_LEMMA1), Ts))
        rows.append(metric_row(f'{c} {mb} + derived sign',
                               study.get(Reading.COMPENSATION_DERIVED, P, case,
                                         Variant.MBAR_LEMMA1), Ts))
        if case is Case.LARGER_GAIN:
            rows.append(metric_row(f'{c} {j}', study.get(Reading.MAIN, P, case, Variant.J_ALT),
                                   Ts))
            rows.append(metric_row(f'{c} {mb} + {j}',
                                   study.get(Reading.MAIN, P, case, Variant.MBAR_LEMMA1_J_ALT),
                                   Ts))
    c1 = Case.LARGER_GAIN
    for variant, label in ((Variant.PAPER, 'paper setting'), (Variant.J_ALT, j),
                           (Variant.MBAR_LEMMA1, mb), (Variant.MBAR_LEMMA1_J_ALT, f'{mb} + {j}')):
        rows.append(metric_row(f'case{int(c1)} {label}, L = {to_ms(s.coarse_period)} ms',
                               study.get(Reading.COARSE, P, c1, variant), s.duration))
    return rows


def recommended_rows(study: Study) -> List[List[str]]:
    """Rows comparing ``recommended.yaml`` with the baselines at the same L and Mbar."""
    s = study.settings
    k2 = study.evidence.facts.k2
    mb = _diag(s.mbar_lemma1)
    rows = []
    for case in CASES:
        c = f'case{int(case)}'
        rows.append(metric_row(f'{c} proposed, recommended.yaml with K2 = '
                               f'{fmt(k2[case][0], "g")}',
                               study.get(Reading.RECOMMENDED, Law.PROPOSED, case,
                                         Variant.RECOMMENDED), s.duration))
        for law in (Law.TDE, Law.AUX):
            rows.append(metric_row(f'{c} {law.label}, Mbar = {mb}',
                                   study.get(Reading.COARSE, law, case, Variant.MBAR_LEMMA1),
                                   s.duration))
        rows.append(metric_row(f'{c} {Law.MODEL.label} (model-based, no Mbar)',
                               study.get(Reading.COARSE, Law.MODEL, case), s.duration))
    return rows
