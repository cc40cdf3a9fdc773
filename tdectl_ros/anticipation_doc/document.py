"""
``docs/anticipation.md``: the template ``template.md`` filled with the numbers of a study.

All the prose is in the template's blocks; every number is a ``${field}``
filled here from the :class:`~.study.Study` (its records, settings and run
information).  The method section is the law's module docstring
(:mod:`tdectl_ros.core.laws.anticipating`) converted to markdown by
:func:`method_markdown`: one source for the method.  :func:`render_doc` is a
pure function of the study, so a study whose numbers are all NaN renders a
document whose only digits are the allowed ones
(``test/anticipation_doc/test_anticipation_document.py``).
"""

from importlib import resources
import inspect
import math
import re
from typing import Dict, List, Mapping, Sequence, Tuple

import numpy as np

from .study import CaseRecord, LAW, MonteCarloRecord, Study, WINDOW_NAMES
from ..bound.summary import WINDOWS
from ..core.config import param_table
from ..core.laws import anticipating as _law_module
from ..core.laws import get_law
from ..docgen import Filler, read_blocks
from ..reproduce.tables import fmt, markdown_table

__all__ = ['TEMPLATE', 'BLOCKS', 'template_blocks', 'method_markdown', 'render_doc', 'Check',
           'verdict', 'rmse_rows', 'RMSE_HEAD', 'worse_groups', 'combined', 'material_draws',
           'worst_vs_proposed', 'REASONS', 'rst_to_markdown']

#: The template file, shipped inside the package.
TEMPLATE = 'template.md'

#: The blocks the template must define.
BLOCKS = ('document', 'quick_note', 'check', 'summary', 'passive', 'worse_cases_none',
          'worse_cases', 'active_range', 'active_none', 'draw_spec',
          'shooting_none', 'shooting_some',
          'figures', 'no_figures', 'mc_bound_section', 'not_converged', 'mc_figure',
          'worse_none', 'worse_intro', 'worse_lemma1', 'worse_joint2', 'worse_nonperiodic',
          'worse_other')

_LABEL = {w.name: w.label for w in WINDOWS}

#: The commit that froze the law's design before the fresh cases were added.
FROZEN_COMMIT = '0534537'

#: The windows in the order of the tables' columns.
TABLE_WINDOWS = ('from_2s', 'from_4s', 'whole')


def template_blocks(text: str = '') -> Dict[str, str]:
    """Split the template (default: the shipped one) into its blocks; see :mod:`..docgen`."""
    if not text:
        text = resources.files(__package__).joinpath(TEMPLATE).read_text(encoding='utf-8')
    return read_blocks(text, BLOCKS, TEMPLATE)


# --------------------------------------------------------------------------- the method

_ROLE = re.compile(r':(?:class|mod|func|meth|attr|data|obj):`(~?)([^`]+)`')
_FENCE = '```'


def _role(m: 're.Match') -> str:
    target = m.group(2).lstrip('.')
    if m.group(1) and not m.group(0).startswith(':mod:'):
        target = target.rsplit('.', 1)[-1]
    return f'`{target}`'


def _inline(text: str) -> str:
    return _ROLE.sub(_role, text).replace('``', '`')


def rst_to_markdown(text: str) -> str:
    """
    Convert the reStructuredText of a numpydoc docstring to markdown.

    Section underlines are dropped (the document has its own headings), a
    paragraph ending in ``::`` introduces a fenced block with the indented
    lines after it, Sphinx roles become code spans (``:class:`~a.B``` ->
    ``B``), double backquotes single ones.  Enough for the law's docstring,
    not a general converter.
    """
    lines = inspect.cleandoc(text).split('\n')
    out: List[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.strip() and i + 1 < len(lines) and re.fullmatch(r'=+|-+', lines[i + 1]):
            i += 2
            continue
        if line.rstrip().endswith('::'):
            indent = len(line) - len(line.lstrip())
            head = line.rstrip()[:-2].rstrip()
            out.append(_inline(head) + ':' if head.strip() else '')
            i += 1
            while i < len(lines) and not lines[i].strip():
                i += 1
            inner = len(lines[i]) - len(lines[i].lstrip()) if i < len(lines) else 0
            block = []
            if inner > indent:      # the literal block: lines indented at least as its first
                while i < len(lines) and (not lines[i].strip()
                                          or len(lines[i]) - len(lines[i].lstrip()) >= inner):
                    block.append(lines[i])
                    i += 1
            while block and not block[-1].strip():
                block.pop()
            pad = ' ' * indent
            out += ['', pad + _FENCE + 'text']
            out += [pad + b[inner:] if b.strip() else '' for b in block]
            out += [pad + _FENCE, '']
            continue
        out.append(_inline(line))
        i += 1
    return re.sub(r'\n{3,}', '\n\n', '\n'.join(out)).strip('\n')


def method_markdown() -> str:
    """Return the method of law ``anticipating`` (its module docstring after the title)."""
    doc = _law_module.__doc__ or ''
    body = doc.split('\n', 2)[-1] if doc.lstrip().startswith('A model-free') else doc
    return rst_to_markdown(body.split('\n', 1)[-1] if body.startswith('\n') else body)


# --------------------------------------------------------------------------- formatting


def _g(x: float, spec: str = '.4g') -> str:
    return fmt(x, spec)


def _ratio(a: float, b: float) -> str:
    """Return ``a / b`` as printed in the tables (three significant digits)."""
    return fmt(a / b, '.3g') if b != 0.0 else 'nan'


def _cell(value: float, bound: float) -> str:
    return f'{_g(value)} ({_ratio(value, bound)}x)'


def _pair(values: np.ndarray, spec: str) -> str:
    return ', '.join(fmt(v, spec) for v in values)


def _pct(x: float, spec: str = '.0f') -> str:
    return fmt(100.0 * x, spec)


def _span(values: Sequence[float], spec: str = '.3g') -> str:
    vals = [v for v in values if np.isfinite(v)]
    if not vals:
        return 'nan'
    lo, hi = min(vals), max(vals)
    return fmt(lo, spec) if fmt(lo, spec) == fmt(hi, spec) else f'{fmt(lo, spec)}-{fmt(hi, spec)}'


def _value(v: object) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, (tuple, list)):
        return '[' + ', '.join(_value(x) for x in v) + ']'
    if isinstance(v, float):
        return fmt(v, 'g')
    return str(v)


def combined(rmse: np.ndarray) -> float:
    """Return the root of the summed mean squares over the joints (what the bound minimises)."""
    return float(np.sqrt(np.sum(np.asarray(rmse, dtype=float) ** 2)))


def _label(law: str) -> str:
    label = get_law(law).label
    return f'{label} (`{law}`)' if label != law else f'`{law}`'


# --------------------------------------------------------------------------- verdict

class Check:
    """One target: the claim, whether it holds, and the numbers that decide it."""

    def __init__(self, claim: str, holds: bool, evidence: str):
        self.claim = claim
        self.holds = bool(holds)
        self.evidence = evidence


def _worst_vs_proposed(cases: Sequence[CaseRecord]) -> Tuple[float, str]:
    worst, where = -math.inf, ''
    for c in cases:
        law, base = c.laws[LAW], c.laws['proposed']
        for w in TABLE_WINDOWS:
            r = law.rmse[w] / base.rmse[w]
            for j, v in enumerate(r):
                if np.isfinite(v) and v > worst:
                    worst, where = float(v), f'{c.case.name}, joint {j + 1}, {_LABEL[w]}'
    return worst, where


def verdict(study: Study) -> List[Check]:
    """Return the checks of the targets (paper case, every case, the bound itself)."""
    s = study.settings
    p = study.case('paper')
    law, b = p.laws[LAW], p.bound
    out = []
    for w, target in (('from_2s', s.target_after2), ('from_4s', s.target_late)):
        v, bv = law.rmse[w][0], b.rmse[w][0]
        out.append(Check(f'paper case, joint 1, {_LABEL[w]}: RMSE at most {fmt(target, "g")} '
                         'times the bound', v <= target * bv,
                         f'{_g(v)} rad = {_ratio(v, bv)} times the bound ({_g(bv)} rad; '
                         f'the target is {_g(target * bv)} rad)'))
    j2 = [law.rmse[w][1] for w in ('from_2s', 'from_4s')]
    out.append(Check(f'paper case, joint 2: RMSE at most {fmt(s.joint2_max, "g")} rad over '
                     f'{_LABEL["from_2s"]} and {_LABEL["from_4s"]}',
                     all(v <= s.joint2_max for v in j2),
                     f'{_g(j2[0])} and {_g(j2[1])} rad'))
    chat, ideal = law.chattering, p.ideal_chattering
    out.append(Check(f'paper case: chattering index at most {fmt(s.chatter_max, "g")} times '
                     'that of the clipped inverse-dynamics torque',
                     bool(np.all(chat <= s.chatter_max * ideal)),
                     f'{_pair(chat, ".0f")} N m/s against {_pair(ideal, ".0f")} N m/s '
                     f'({_pair(chat / ideal, ".2f")} times)'))
    bad = [c.case.name for c in study.cases if not c.laws[LAW].within_limits]
    out.append(Check('every case: every applied torque of the law within the limits', not bad,
                     'all within' if not bad else 'outside on ' + ', '.join(bad)))
    worst, where = _worst_vs_proposed(study.cases)
    out.append(Check(f'every case: never more than {_pct(s.worse_tolerance)} % worse than '
                     '`proposed` on any joint and window',
                     worst <= 1.0 + s.worse_tolerance,
                     f'the largest ratio to `proposed` is {fmt(worst, ".3f")} ({where})'))
    for w, label, target, stat in (('from_2s', 'median', s.median_after2, np.median),
                                   ('from_2s', 'largest', s.worst_after2, np.max),
                                   ('from_4s', 'median', s.median_late, np.median)):
        ratios = _bound_ratios(study, w)
        value = float(stat(ratios)) if ratios.size else math.nan
        where = ''
        if label == 'largest' and ratios.size:
            where = f' ({study.cases[int(np.argmax(ratios))].case.name})'
        out.append(Check(f'every case, joint 1, {_LABEL[w]}: the {label} RMSE at most '
                         f'{fmt(target, "g")} times the case\'s bound', value <= target,
                         f'{fmt(value, ".3g")} times{where}'))
    hard = [c for c in study.cases if c.case.name in s.hard_cases]
    if hard:
        failed, parts = [], []
        for c in hard:
            law, base = c.laws[LAW].rmse['from_2s'][0], c.laws['proposed'].rmse['from_2s'][0]
            bound = c.bound.rmse['from_2s'][0]
            ok = law <= (1.0 - s.hard_gain) * base or law <= s.hard_bound * bound
            parts.append(f'{c.case.name} {fmt(law / base, ".3f")} of `proposed`, '
                         f'{_ratio(law, bound)} times the bound')
            if not ok:
                failed.append(c.case.name)
        out.append(Check(f'the cases where the previous law stayed reactive, joint 1, '
                         f'{_LABEL["from_2s"]}: at least {_pct(s.hard_gain)} % below '
                         f'`proposed` or within {fmt(s.hard_bound, "g")} times the bound',
                         not failed, '; '.join(parts)
                         + (f' (missed: {", ".join(failed)})' if failed else '')))
    mc = study.monte_carlo
    sel = material_draws(mc, s.material_bound)
    if sel.any():
        med = float(np.median(mc.law['from_2s'][sel, 0] / mc.bound['from_2s'][sel, 0]))
        out.append(Check(f'Monte Carlo, joint 1, {_LABEL["from_2s"]}: the median RMSE as a '
                         "multiple of the draw's bound below the previous version of the law's "
                         'on the same draws', med < s.previous_mc_median,
                         f'{fmt(med, ".3g")} times against {fmt(s.previous_mc_median, ".3g")}'
                         f' over {fmt(int(sel.sum()), ".0f")} draws'))
    low, at = _lowest_combined(study)
    claim = ('the bound is never beaten: every law on every case and draw has a whole-run '
             "RMSE of both joints at least the bound's")
    out.append(Check(claim, low >= 1.0,
                     f'the lowest ratio is {fmt(low, ".4f")} ({at})'))
    return out


def _bound_ratios(study: Study, window: str) -> np.ndarray:
    """Return joint 1's RMSE of the law as a multiple of its case's bound, per case."""
    out = [c.laws[LAW].rmse[window][0] / c.bound.rmse[window][0] for c in study.cases]
    arr = np.array(out, dtype=float)
    return arr[np.isfinite(arr)]


def _lowest_combined(study: Study) -> Tuple[float, str]:
    low, at = math.inf, ''
    for c in study.cases:
        bw = combined(c.bound.rmse['whole'])
        for name, rec in c.laws.items():
            r = combined(rec.rmse['whole']) / bw
            if np.isfinite(r) and r < low:
                low, at = r, f'{c.case.name}, `{name}`'
    mc = study.monte_carlo
    bw = np.sqrt(np.sum(mc.bound['whole'] ** 2, axis=1))
    for who, arr in (('anticipating', mc.law['whole']), ('proposed', mc.base['whole'])):
        ratio = np.where(mc.bound_converged, np.sqrt(np.sum(arr ** 2, axis=1)) / bw, np.nan)
        if np.isfinite(ratio).any():
            i = int(np.nanargmin(ratio))
            if ratio[i] < low:
                low, at = float(ratio[i]), f'draw {i}, `{who}`'
    return low, at


# --------------------------------------------------------------------------- tables

def _settings_rows(study: Study) -> List[List[str]]:
    specs = {s.name: s for s in param_table()}
    rows = []
    for name, value in study.base.items():
        spec = specs.get(name)
        rows.append([f'`{name}`', _value(value), spec.unit if spec else '',
                     spec.description if spec else ''])
    return rows


def _overrides(overrides: Mapping[str, object]) -> str:
    if not overrides:
        return 'none'
    return '; '.join(f'`{k}`: {_value(v)}' for k, v in overrides.items())


#: Columns of the case-by-case RMSE table (the laws follow the bound per window).
RMSE_HEAD = ('case', 'joint')


def rmse_rows(study: Study) -> Tuple[List[str], List[List[str]]]:
    """Return the head and rows of the RMSE table: bound and every law, two windows."""
    laws = list(study.settings.reactive) + [LAW]
    head = list(RMSE_HEAD)
    for w in ('from_2s', 'from_4s'):
        head += [f'bound {_LABEL[w]}'] + [f'{get_law(law).label} {_LABEL[w]}' for law in laws]
    rows = []
    for c in study.cases:
        for j in range(len(c.bound.on_limit)):
            row = [f'{c.case.name} ({c.case.role})', f'joint {j + 1}']
            for w in ('from_2s', 'from_4s'):
                bv = c.bound.rmse[w][j]
                row.append(_g(bv))
                row += [_cell(c.laws[law].rmse[w][j], bv) for law in laws]
            rows.append(row)
    return head, rows


def _law_rows(study: Study) -> List[List[str]]:
    rows = []
    for c in study.cases:
        law, base = c.laws[LAW], c.laws['proposed']
        rows.append([
            f'{c.case.name} ({c.case.role})',
            *(_pair(law.rmse[w] / base.rmse[w], '.3f') for w in TABLE_WINDOWS),
            _pair(law.chattering, '.0f'), _pair(base.chattering, '.0f'),
            _pair(c.ideal_chattering, '.0f'), 'yes' if law.within_limits else '**NO**',
            _pair(c.active_share, '.2f'), fmt(c.first_saturation, '.2f'),
            fmt(c.first_active, '.2f'), fmt(c.first_plan, '.2f'), fmt(c.plans, '.0f'),
            f'{fmt(c.plan_ms_mean, ".1f")}, {fmt(c.plan_ms_max, ".1f")}',
            fmt(c.late_plans, '.0f'), fmt(c.lemma1_radius, '.2f')])
    return rows


_LAW_HEAD = ('case', f'/ proposed {_LABEL["from_2s"]}', f'/ proposed {_LABEL["from_4s"]}',
             f'/ proposed {_LABEL["whole"]}', 'chattering [N m/s]', 'proposed',
             'clipped ideal', 'in limits', 'active share', 'first saturation [s]',
             'first credible [s]', 'first plan [s]', 'plans', 'plan ms (mean, max)', 'late',
             'Lemma 1 rho')


def _ablation_rows(study: Study) -> List[List[str]]:
    rows = []
    for c in study.ablation:
        law, base, b = c.laws[LAW], c.laws['proposed'], c.bound
        rows.append([f'`{c.case.name}`', c.case.bound_case or 'paper', c.case.description,
                     _overrides(c.case.overrides),
                     _cell(law.rmse['from_2s'][0], b.rmse['from_2s'][0]),
                     _cell(law.rmse['from_4s'][0], b.rmse['from_4s'][0]),
                     _g(law.rmse['from_2s'][1]),
                     _pair(law.rmse['from_2s'] / base.rmse['from_2s'], '.3f'),
                     _pair(law.chattering, '.0f'), _pair(c.active_share, '.2f'),
                     fmt(c.late_plans, '.0f')])
    return rows


_ABLATION_HEAD = ('ablation', 'case', 'what', 'overrides', f'joint 1 {_LABEL["from_2s"]}',
                  f'joint 1 {_LABEL["from_4s"]}', f'joint 2 {_LABEL["from_2s"]}',
                  f'/ proposed {_LABEL["from_2s"]}', 'chattering [N m/s]', 'active share',
                  'late plans')


# --------------------------------------------------------------------------- Monte Carlo

def material_draws(mc: MonteCarloRecord, threshold: float) -> np.ndarray:
    """Return the draws whose bound converged and costs joint 1 at least ``threshold`` rad."""
    return mc.bound_converged & (mc.bound['from_2s'][:, 0] >= threshold)


def _stats(values: np.ndarray) -> str:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return 'nan, nan, nan'
    return ', '.join(fmt(x, '.3g') for x in (np.median(v), np.percentile(v, 90), v.max()))


def _median(values: np.ndarray, spec: str = '.0f') -> str:
    return fmt(np.median(values), spec) if values.size else 'nan'


def assumptions_hold(mc: MonteCarloRecord) -> np.ndarray:
    """Return the draws where Lemma 1 holds and the disturbance is periodic with the reference."""
    return (mc.lemma1_radius < 1.0) & mc.periodic


def _mc_bound_rows(mc: MonteCarloRecord, sel: np.ndarray) -> List[List[str]]:
    rows = []
    for group, mask in (('all', sel), ('assumptions hold', sel & assumptions_hold(mc))):
        for w in TABLE_WINDOWS:
            b = mc.bound[w][mask]
            bc = np.sqrt(np.sum(b ** 2, axis=1))
            for name, arr in (('proposed', mc.base[w][mask]), (LAW, mc.law[w][mask])):
                rows.append([group, fmt(int(mask.sum()), '.0f'), _LABEL[w], f'`{name}`',
                             _stats(arr[:, 0] / b[:, 0]),
                             _stats(np.sqrt(np.sum(arr ** 2, axis=1)) / bc)])
    return rows


_MC_BOUND_HEAD = ('draws', 'n', 'window', 'law', 'joint 1: median, p90, worst',
                  'both joints: median, p90, worst')


def worst_vs_proposed(mc: MonteCarloRecord) -> np.ndarray:
    """Return the per-draw, per-joint worst ratio to ``proposed`` over the windows, (D, n)."""
    r = np.stack([mc.law[w] / mc.base[w] for w in WINDOW_NAMES])
    return np.nanmax(np.where(np.isfinite(r), r, -np.inf), axis=0)


def _vs_proposed_rows(mc: MonteCarloRecord, tolerance: float) -> List[List[str]]:
    ok = mc.lemma1_radius < 1.0
    groups = (('all', np.ones_like(ok)), ('Lemma 1 holds, disturbance periodic', ok & mc.periodic),
              ('Lemma 1 holds, disturbance not periodic', ok & ~mc.periodic),
              ('Lemma 1 violated', ~ok))
    rows = []
    for label, sel in groups:
        if not sel.any():
            continue
        for w in TABLE_WINDOWS:
            r = mc.law[w][sel] / mc.base[w][sel]
            if not np.isfinite(r).any():
                continue
            q = np.nanpercentile(r[:, 0], [10, 50, 90])
            rows.append([label, fmt(int(sel.sum()), '.0f'), _LABEL[w],
                         ', '.join(fmt(v, '.3f') for v in (*q, np.nanmax(r[:, 0]))),
                         f'{fmt(np.nanmedian(r[:, 1]), ".3f")}, {fmt(np.nanmax(r[:, 1]), ".3f")}',
                         fmt(int(np.sum(np.nanmax(r, axis=1) > 1.0 + tolerance)), '.0f')])
    return rows


_VS_HEAD = ('draws', 'n', 'window', 'joint 1: p10, median, p90, max', 'joint 2: median, max',
            'draws worse on a joint')

#: Reasons a draw can be worse than ``proposed``, in the order they are tested.
REASONS = ('lemma1', 'joint2', 'nonperiodic', 'other')


def worse_groups(mc: MonteCarloRecord, tolerance: float) -> Dict[str, np.ndarray]:
    """
    Return the indices of the draws worse than ``proposed``, by reason (:data:`REASONS`).

    A draw is worse when its law RMSE exceeds ``(1 + tolerance)`` times
    ``proposed``'s on a joint in a window; it goes to the first reason that
    holds: Lemma 1 violated, joint 2's inverse-dynamics torque outside its
    limits at some time, the disturbance not periodic with the reference,
    other.
    """
    worse = np.max(worst_vs_proposed(mc), axis=1) > 1.0 + tolerance
    lemma = mc.lemma1_radius >= 1.0
    j2 = (mc.demand_outside[:, 1] > 0.0) & ~lemma
    nonper = ~mc.periodic & ~lemma & ~j2
    other = ~lemma & ~j2 & ~nonper
    return {name: np.flatnonzero(worse & sel) for name, sel in
            zip(REASONS, (lemma, j2, nonper, other))}


def _draw_rows(mc: MonteCarloRecord, idx: np.ndarray) -> List[List[str]]:
    worst = worst_vs_proposed(mc)
    rows = []
    for i in idx:
        rows.append([
            fmt(int(i), '.0f'), _pair(mc.masses[i], '.3f'), _pair(mc.lengths[i], '.3f'),
            fmt(mc.disturbance_scale[i], '.2f'), _pair(mc.amplitude[i], '.3f'),
            fmt(mc.omega[i] / math.pi, '.3f'), _pair(mc.effort_max[i], 'g'),
            fmt(mc.lemma1_radius[i], '.2f'), _pair(100.0 * mc.demand_outside[i], '.1f'),
            _pair(worst[i], '.3f'),
            _pair(mc.law['from_4s'][i], '.4f'), _pair(mc.base['from_4s'][i], '.4f'),
            _pair(mc.bound['from_4s'][i], '.4f'),
            _pair(100.0 * mc.law_saturated[i], '.1f'), _pair(100.0 * mc.base_saturated[i], '.1f'),
            _pair(mc.law_chattering[i], '.0f'), _pair(mc.base_chattering[i], '.0f')])
    return rows


_DRAW_HEAD = ('draw', 'masses [kg]', 'lengths [m]', 'dist. scale', 'amplitude [rad]',
              'omega / pi', 'effort_max [N m]', 'Lemma 1 rho', 'demand outside [%]',
              'worst / proposed', f'law {_LABEL["from_4s"]}', f'proposed {_LABEL["from_4s"]}',
              f'bound {_LABEL["from_4s"]}', 'law clipped [%]', 'proposed clipped [%]',
              'law chattering', 'proposed chattering')


def _worse(study: Study, fill: Filler) -> str:
    mc, s = study.monte_carlo, study.settings
    groups = worse_groups(mc, s.worse_tolerance)
    tol = _pct(s.worse_tolerance)
    n_worse = sum(len(v) for v in groups.values())
    if n_worse == 0:
        return fill('worse_none', tolerance=tol)
    parts = [fill('worse_intro', n_worse=fmt(n_worse, '.0f'), n_draws=fmt(mc.n_draws, '.0f'),
                  tolerance=tol)]
    for name in REASONS:
        idx = groups[name]
        if idx.size == 0:
            continue
        table = markdown_table(_draw_rows(mc, idx), _DRAW_HEAD)
        n = fmt(idx.size, '.0f')
        if name == 'lemma1':
            excited = mc.law_chattering[idx, 0] > s.excited_factor * mc.base_chattering[idx, 0]
            ex = idx[excited]
            parts.append(fill('worse_lemma1', n=n, rho_range=_span(mc.lemma1_radius[idx], '.2f'),
                              n_excited=fmt(int(excited.sum()), '.0f'),
                              factor=fmt(s.excited_factor, 'g'),
                              law_chat=_median(mc.law_chattering[ex, 0]),
                              base_chat=_median(mc.base_chattering[ex, 0]),
                              n_alike=fmt(int((~excited).sum()), '.0f'), table=table))
        elif name == 'joint2':
            longer = mc.law_saturated[idx, 1] > mc.base_saturated[idx, 1]
            j1 = mc.law['from_4s'][idx, 0] / mc.base['from_4s'][idx, 0]
            j1_all = mc.law['whole'][idx, 0] / mc.base['whole'][idx, 0]
            gain = np.where(np.isfinite(j1), j1, j1_all) < 1.0
            parts.append(fill('worse_joint2', n=n,
                              outside_range=_span(100.0 * mc.demand_outside[idx, 1], '.1f'),
                              n_longer=fmt(int(longer.sum()), '.0f'),
                              law_sat=fmt(100.0 * np.median(mc.law_saturated[idx, 1]), '.1f'),
                              base_sat=fmt(100.0 * np.median(mc.base_saturated[idx, 1]), '.1f'),
                              n_gain=fmt(int(gain.sum()), '.0f'), j1_range=_span(j1, '.3f'),
                              table=table))
        elif name == 'nonperiodic':
            whole = np.max(mc.law['whole'][idx] / mc.base['whole'][idx], axis=1)
            after2 = np.max(mc.law['from_2s'][idx] / mc.base['from_2s'][idx], axis=1)
            parts.append(fill('worse_nonperiodic', n=n, whole_range=_span(whole, '.3f'),
                              after2_range=_span(after2, '.3f'), table=table))
        else:
            parts.append(fill('worse_other', n=n, table=table))
    return '\n\n'.join(parts)


def _mc_bound_section(study: Study, fill: Filler) -> str:
    mc, s = study.monte_carlo, study.settings
    sel = material_draws(mc, s.material_bound)
    feas = mc.bound_converged & ~sel
    bad = ~mc.bound_converged
    nc = ''
    if bad.any():
        nc = fill('not_converged', n_not_converged=fmt(int(bad.sum()), '.0f'),
                  statuses=', '.join(sorted({st for st, b in zip(mc.bound_statuses, bad)
                                             if b})))

    def top(arr, j):
        v = arr[feas, j]
        return _g(np.max(v), '.3g') if v.size else 'nan'

    return fill('mc_bound_section', n_material=fmt(int(sel.sum()), '.0f'),
                n_assumed=fmt(int((sel & assumptions_hold(mc)).sum()), '.0f'),
                material_bound=fmt(s.material_bound, 'g'),
                mc_bound_table=markdown_table(_mc_bound_rows(mc, sel), _MC_BOUND_HEAD),
                n_feasible=fmt(int(feas.sum()), '.0f'),
                feasible_bound_max=top(mc.bound['from_2s'], 0),
                feasible_law_max=top(mc.law['from_2s'], 0),
                feasible_base_max=top(mc.base['from_2s'], 0),
                feasible_law_max2=top(mc.law['from_2s'], 1),
                feasible_base_max2=top(mc.base['from_2s'], 1), not_converged=nc)


def _draw_spec(study: Study, fill: Filler) -> str:
    d = study.settings.draw_spec

    def rng(pair):
        return f'U({fmt(pair[0], "g")}, {fmt(pair[1], "g")})'

    return fill('draw_spec', mass=rng(d.mass_scale), length=rng(d.length_scale),
                disturbance=rng(d.disturbance_scale), amplitude=rng(d.amplitude_scale),
                share=fmt(d.base_frequency_share, 'g'), frequency=rng(d.frequency_scale),
                effort_max=', '.join(fmt(v, 'g') for v in d.effort_max),
                effort_min=_value(study.base['limits.effort_min']))


# --------------------------------------------------------------------------- summary

def _summary(study: Study, fill: Filler) -> str:
    s = study.settings
    p = study.case('paper')
    law, base, b = p.laws[LAW], p.laws['proposed'], p.bound
    active = [c for c in study.cases if c.active_share[0] >= s.active_min]
    passive = [c for c in study.cases if c.active_share[0] < s.active_min]
    if active:
        block = fill('active_range',
                     law_range=_span([c.laws[LAW].rmse['from_4s'][0] / c.bound.rmse['from_4s'][0]
                                      for c in active]),
                     base_range=_span([c.laws['proposed'].rmse['from_4s'][0]
                                       / c.bound.rmse['from_4s'][0] for c in active]))
    else:
        block = fill('active_none')
    ratios = [float(v) for c in passive for w in TABLE_WINDOWS
              for v in c.laws[LAW].rmse[w] / c.laws['proposed'].rmse[w]]
    passive_text = fill('passive', n_passive=fmt(len(passive), '.0f'),
                        passive_names=', '.join(c.case.name for c in passive),
                        passive_range=_span(ratios, '.3f')) if passive else ''
    return fill(
        'summary',
        paper_after2=_g(law.rmse['from_2s'][0]),
        paper_after2_ratio=_ratio(law.rmse['from_2s'][0], b.rmse['from_2s'][0]),
        paper_bound_after2=_g(b.rmse['from_2s'][0]),
        paper_base_after2=_g(base.rmse['from_2s'][0]),
        paper_base_after2_ratio=_ratio(base.rmse['from_2s'][0], b.rmse['from_2s'][0]),
        paper_late=_g(law.rmse['from_4s'][0]),
        paper_late_ratio=_ratio(law.rmse['from_4s'][0], b.rmse['from_4s'][0]),
        paper_bound_late=_g(b.rmse['from_4s'][0]),
        paper_base_late_ratio=_ratio(base.rmse['from_4s'][0], b.rmse['from_4s'][0]),
        n_cases=fmt(len(study.cases), '.0f'), active_min=_pct(s.active_min),
        n_active=fmt(len(active), '.0f'), active_range=block, passive=passive_text,
        worse_cases=_worse_cases(study, fill))


def _worse_cases(study: Study, fill) -> str:
    """Return the cases where the law is worse than ``proposed``, and what the bound does."""
    s = study.settings
    tol = _pct(s.worse_tolerance)
    items = []
    for c in study.cases:
        law, base = c.laws[LAW], c.laws['proposed']
        worst, where = -math.inf, ''
        for w in TABLE_WINDOWS:
            r = law.rmse[w] / base.rmse[w]
            for j, v in enumerate(r):
                if np.isfinite(v) and v > worst:
                    worst, where = float(v), f'joint {j + 1}, {_LABEL[w]}'
        if not worst > 1.0 + s.worse_tolerance:
            continue
        helper = c.bound.rmse['from_2s'][1] / base.rmse['from_2s'][1]
        reasons = [label for label, holds in (
            ('joint 2 must saturate', c.demand_outside[1] > 0.0),
            ('the bound moves joint 2', helper >= s.helper_factor)) if holds]
        items.append(f'{c.case.name} ({fmt(worst, ".3f")} times on {where}; '
                     f'{" and ".join(reasons) or "none of these"}: joint 2 outside its limits '
                     f'{fmt(100.0 * c.demand_outside[1], ".1f")} % of the time, the bound\'s '
                     f"joint 2 {fmt(helper, '.3g')} times `proposed`'s)")
    if not items:
        return fill('worse_cases_none', tolerance=tol)
    return fill('worse_cases', n=fmt(len(items), '.0f'), tolerance=tol, items='; '.join(items),
                factor=fmt(s.helper_factor, 'g'))


# --------------------------------------------------------------------------- the document

def render_doc(study: Study, *, figures_rel: str = 'anticipation') -> str:
    """
    Render ``docs/anticipation.md`` from ``study``.

    ``figures_rel`` is the figures' directory relative to the document.
    """
    fill = Filler(template_blocks(), TEMPLATE)
    s, info, mc = study.settings, study.info, study.monte_carlo
    checks = verdict(study)
    check_lines = '\n'.join(fill('check', claim=c.claim,
                                 verdict='holds' if c.holds else '**does not hold**',
                                 evidence=c.evidence) for c in checks)
    head, rows = rmse_rows(study)
    laws = list(s.reactive) + [LAW]
    if info.figures:
        names = [x.name for x in study.series]
        links = ', '.join(f'[{n}]({figures_rel}/{n}.png)' for n in names)
        images = '\n\n'.join(f'![case {n}]({figures_rel}/{n}.png)' for n in names)
        figures = fill('figures', figure_links=links, figure_images=images)
        mc_figure = fill('mc_figure', figures_rel=figures_rel)
    else:
        figures = fill('no_figures')
        mc_figure = ''
    bounds = [c.bound for c in study.cases]
    low, at = _lowest_combined(study)
    shooting = [c for c in study.cases if c.bound.source == 'shooting']
    n_shoot = int(np.sum(mc.bound_shooting))
    if shooting or n_shoot:
        diffs = [float(np.max(np.abs(c.bound.rmse['whole'] - c.bound.optimiser_rmse)))
                 for c in shooting]
        sel = mc.bound_shooting
        if sel.any():
            diffs.append(float(np.max(np.abs(mc.bound['whole'][sel]
                                             - mc.bound_optimiser_whole[sel]))))
        cases = ', '.join(f'case {c.case.name} (gap {fmt(c.bound.verification_gap, ".2g")} rad)'
                          for c in shooting)
        shoot = fill('shooting_some', gap_max=fmt(s.bound_gap_max, 'g'),
                     constr_viol_tol=fmt(info.constr_viol_tol, 'g'), cases=cases or 'no case',
                     n_draws=fmt(n_shoot, '.0f'),
                     agreement=fmt(max(diffs, default=math.nan), '.1g'))
    else:
        shoot = fill('shooting_none', gap_max=fmt(s.bound_gap_max, 'g'))
    return fill(
        'document',
        period_ms=fmt(float(study.base['control_period']) * 1e3, 'g'),
        duration=fmt(s.duration, 'g'),
        quick_note=('\n' + fill('quick_note', duration=fmt(s.duration, 'g')) + '\n'
                    if s.quick else ''),
        n_held=fmt(sum(c.holds for c in checks), '.0f'), n_checks=fmt(len(checks), '.0f'),
        checks=check_lines, summary=_summary(study, fill), method=method_markdown(),
        settings_table=markdown_table(_settings_rows(study),
                                      ('parameter', 'value', 'unit', 'description')),
        grid_ms=fmt(s.grid * 1e3, 'g'), lowest=fmt(low, '.4f'), lowest_at=at,
        build_seconds=fmt(info.bound_build_seconds, '.1f'),
        n_converged=fmt(sum(b.converged for b in bounds), '.0f'),
        n_bounds=fmt(len(bounds), '.0f'),
        iterations=_span([float(b.iterations) for b in bounds], '.0f'), shooting=shoot,
        solve_times=_span([b.solve_time for b in bounds], '.1f'),
        frozen=FROZEN_COMMIT,
        ablation_cases=', '.join(sorted({c.case.bound_case for c in study.ablation
                                         if c.case.bound_case})) or 'none in this run',
        cases_table=markdown_table(
            [[f'`{c.case.name}`', c.case.role, c.case.description, _overrides(c.case.overrides)]
             for c in study.cases], ('case', 'role', 'what', 'overrides')),
        law_labels='Laws: ' + ', '.join(_label(law) for law in laws) + '.',
        rmse_table=markdown_table(rows, head),
        law_table=markdown_table(_law_rows(study), _LAW_HEAD), figures=figures,
        ablation_table=markdown_table(_ablation_rows(study), _ABLATION_HEAD),
        mc_draws=fmt(mc.n_draws, '.0f'), mc_seed=fmt(mc.seed, '.0f'),
        draw_spec=_draw_spec(study, fill), mc_bound_section=_mc_bound_section(study, fill),
        mc_vs_proposed=markdown_table(_vs_proposed_rows(mc, s.worse_tolerance), _VS_HEAD),
        mc_figure=mc_figure, worse=_worse(study, fill),
        command=info.command, wall_time=fmt(info.wall_time, '.0f'),
        cases_seconds=fmt(info.cases_seconds, '.0f'),
        case_bound_seconds=fmt(info.case_bound_seconds, '.0f'),
        mc_sim_seconds=fmt(mc.sim_seconds, '.0f'), mc_bound_seconds=fmt(mc.bound_seconds, '.0f'),
        jit_note='derivatives compiled with the C compiler' if s.jit else 'no compilation',
        cpu=info.cpu, cpu_count=fmt(info.cpu_count, '.0f'), python=info.python,
        numpy=info.numpy, casadi=info.casadi, system=info.system, load=fmt(info.load, '.1f'))
