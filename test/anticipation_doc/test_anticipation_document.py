"""
``docs/anticipation.md``: every field filled, no number the run did not produce, honest tables.

The check of "no typed numbers" renders the document from the quick study
with every number NaN (floats) or a sentinel (integers)
(:func:`tdectl_ros.docgen.nanize`).  Whatever the document then still shows
as a digit was typed into the template or into the code that fills it.  Only
these may remain, each for a stated reason:

* the allow-list below: window names (``t >= 2 s``, ``4 <= t < T``), Lemma 1,
  the paper's case 1 and ref. [23] (the law label of the registry), symbol
  indices and exponents, list items;
* the method section, which is the law's module docstring rendered (its
  digits are those of its equations and mode codes; a test checks it is
  exactly :func:`method_markdown`);
* the names, descriptions and overrides' keys of the cases and ablations
  (they define the inputs: ``amp0.8``, "limits [-13, 17] ..."), and the
  descriptions of the parameter table;
* counts of records (cases, checks held, draws in a group), each checked
  against the study by :func:`_strip_counts`.
"""

from dataclasses import replace
import math
import re

import numpy as np
import pytest

from tdectl_ros.analysis.anticipation import ABLATIONS, CASES
from tdectl_ros.anticipation_doc import document as D
from tdectl_ros.anticipation_doc import render_doc, RunInfo, verdict
from tdectl_ros.anticipation_doc.study import LAW, MonteCarloRecord
from tdectl_ros.core.config import param_table
from tdectl_ros.core.laws import anticipating
from tdectl_ros.docgen import nanize, SENTINEL_INT, template_fields, typed_digits

ALLOWED = [
    r't >= 2 s', r'4 <= t < T', r'0 <= t < T',
    r'Lemma 1', r"paper's case 1", r'\[23\]',
    r'[A-Za-z_]\d+',              # p90, j1, M11, ...
    r'\^-?\d',                    # ^2, ^-1
    r'\b(?:joint|Joint)[ -]\d\b',
    r'(?m)^\d\. ',                # markdown list items
    r'\b1/s\b',                   # the unit
    r'commit [0-9a-f]{7,40}\b',    # the commit that froze the design
]

SENTINEL_INFO = RunInfo(command='COMMAND', wall_time=math.nan, cpu='CPU',
                        cpu_count=SENTINEL_INT, python='PYTHON', numpy='NUMPY', casadi='CASADI',
                        system='SYSTEM')

SECTIONS = ('## Verdict', '## Method', '### Settings of this run', '## The bound', '## Cases',
            '## Bound, reactive laws and this law, case by case', '## Figures',
            "## Ablation of the law's parts", '## Monte-Carlo robustness study',
            '### Where the law is worse than `proposed`', '## How this file was made')


def _nan_study(study):
    return replace(nanize(study), info=SENTINEL_INFO)


def _strip_inputs(doc):
    """Remove the method section, the cases' names and descriptions, the parameter docs."""
    method = D.method_markdown()
    assert doc.count(method) == 1
    doc = doc.replace(method, '_')
    texts = [c.description for c in (*CASES, *ABLATIONS)]
    texts += [c.name for c in (*CASES, *ABLATIONS) if re.search(r'\d', c.name)]
    texts += [s.description for s in param_table()]
    for text in sorted(set(texts), key=len, reverse=True):
        doc = doc.replace(text, '_')
    return doc


def _strip_counts(doc, study):
    """Remove the counts of records, checking each against the study."""
    checks = verdict(study)
    mc = study.monte_carlo
    active = sum(c.active_share[0] >= study.settings.active_min for c in study.cases)
    passive = sum(c.active_share[0] < study.settings.active_min for c in study.cases)
    sel = D.material_draws(mc, study.settings.material_bound)
    expected = [
        (r'\): (\d+) of (\d+) hold\.', [sum(c.holds for c in checks), len(checks)]),
        (r'Of the (\d+) cases', [len(study.cases)]),
        (r'of the time on (\d+);', [active]),
        (r'On the (\d+) others', [passive] if passive else None),
        (r'On (\d+) of the cases the law is more than', None),
        (r'Case bounds: (\d+) of (\d+) converged',
         [sum(c.bound.converged for c in study.cases), len(study.cases)]),
        (r'(\d+) draws \(seed', [mc.n_draws]),
        (r'In (\d+) of the draws the limits', [int(sel.sum())]),
        (r'In the other (\d+) draws', [int((mc.bound_converged & ~sel).sum())]),
        (r'over the (\d+) where the law', [int((sel & D.assumptions_hold(mc)).sum())]),
    ]
    for pattern, values in expected:
        found = re.findall(pattern, doc)
        if values is None:                 # a sentence only some runs have
            assert not found, pattern
            continue
        assert len(found) == 1, pattern
        got = found[0] if isinstance(found[0], tuple) else (found[0],)
        assert [int(v) for v in got] == values, pattern
        doc = re.sub(pattern, '_', doc)
    # the group sizes in the first column of the table against the bound
    groups = {'all': int(sel.sum()), 'assumptions hold': int((sel & D.assumptions_hold(mc)).sum())}
    rows = re.findall(r'^\| (all|assumptions hold) \| (\d+) \| ', doc, re.MULTILINE)
    assert len(rows) == 2 * 3 * 2                   # 2 groups x 3 windows x 2 laws
    assert all(int(n) == groups[g] for g, n in rows)
    return re.sub(r'^\| (all|assumptions hold) \| \d+ \| ', '| _ | _ | ', doc, flags=re.MULTILINE)


def test_template_blocks_and_fields():
    blocks = D.template_blocks()
    assert sorted(blocks) == sorted(D.BLOCKS)
    assert 'period_ms' in template_fields(blocks['document'])
    for name, block in blocks.items():
        assert '$$' not in block
        assert '$' not in re.sub(r'\$\{\w+\}', '', block), name
    with pytest.raises(ValueError, match='expected the blocks'):
        D.template_blocks('%% document\nonly one block\n')


def test_template_prose_types_no_number():
    for name, block in D.template_blocks().items():
        prose = re.sub(r'\$\{\w+\}', '', block)
        assert typed_digits(prose, ALLOWED) == [], name


def test_table_heads_in_the_code_type_no_number():
    # the draw tables render only when a draw is worse than proposed: check their heads here
    for head in (D._DRAW_HEAD, D._LAW_HEAD, D._ABLATION_HEAD, D._MC_BOUND_HEAD, D._VS_HEAD,
                 D.RMSE_HEAD):
        assert typed_digits(' | '.join(head), ALLOWED) == [], head


def test_the_nan_study_renders_with_no_typed_number(quick_study):
    study = _nan_study(quick_study)
    doc = render_doc(study)
    assert '$' not in doc
    for head in SECTIONS:
        assert head in doc
    left = typed_digits(_strip_counts(_strip_inputs(doc), study), ALLOWED)
    assert left == []


def test_the_check_catches_a_typed_number(quick_study):
    # the same check on a document with one number typed into its prose fails
    study = _nan_study(quick_study)
    doc = render_doc(study).replace('## Cases', '## Cases (all 25 of them)')
    left = typed_digits(_strip_counts(_strip_inputs(doc), study), ALLOWED)
    assert len(left) == 1 and 'all 25 of them' in left[0]


def test_render_quick_has_every_section_and_the_study_numbers(quick_study):
    doc = render_doc(quick_study)
    assert doc.startswith('# Anticipating the torque limits')
    for head in SECTIONS:
        assert head in doc
    assert 'QUICK RUN' in doc and '[paper](anticipation/paper.png)' in doc
    assert '![Monte-Carlo distributions](anticipation/monte_carlo.png)' in doc
    paper = quick_study.case('paper')
    b = paper.bound.rmse['from_2s'][0]
    v = paper.laws['proposed'].rmse['from_2s'][0]
    assert f'| paper (tuned) | joint 1 | {b:.4g} |' in doc
    assert f'{v:.4g} ({v / b:.3g}x)' in doc
    assert '| - |' not in doc and 'None' not in doc.replace('**None of the above**', '')


def test_render_without_figures(quick_study):
    doc = render_doc(replace(quick_study, info=replace(quick_study.info, figures=False)))
    assert 'No figures were written' in doc and '.png' not in doc


def _rmse_table(doc):
    lines = doc.split('\n')
    start = next(i for i, ln in enumerate(lines) if ln.startswith('| case | joint | bound'))
    head = [c.strip() for c in lines[start].strip('|').split('|')]
    rows = []
    for ln in lines[start + 2:]:
        if not ln.startswith('|'):
            break
        rows.append([c.strip() for c in ln.strip('|').split('|')])
    return head, rows


CELL = re.compile(r'^(\S+) \((\S+)x\)$')


def _printed_ratio_matches(value, bound, ratio):
    """Return whether ``ratio`` (3 significant digits) is ``value / bound`` (4 each)."""
    r = float(value) / float(bound)
    rp = float(ratio)
    # rounding of ratio: half a unit of its third significant digit; of value and bound:
    # half a unit of their fourth, i.e. at most 5e-4 relative each
    tol = 0.5 * 10.0 ** (math.floor(math.log10(abs(rp))) - 2) + 1.1e-3 * abs(r)
    return abs(rp - r) <= tol


def test_rmse_table_ratios_are_the_ratios_of_its_printed_numbers(quick_study):
    head, rows = _rmse_table(render_doc(quick_study))
    bound_cols = [i for i, h in enumerate(head) if h.startswith('bound ')]
    assert len(bound_cols) == 2 and len(rows) == 2 * len(quick_study.cases)
    checked = 0
    for row in rows:
        for k, b in enumerate(bound_cols):
            end = bound_cols[k + 1] if k + 1 < len(bound_cols) else len(head)
            for cell in row[b + 1:end]:
                m = CELL.match(cell)
                assert m, cell
                if 'nan' in (row[b], m.group(1)):
                    continue              # the quick run has no sample in 4 <= t < T
                assert _printed_ratio_matches(m.group(1), row[b], m.group(2)), (row, cell)
                checked += 1
    assert checked == len(rows) * len(quick_study.settings.reactive + (LAW,))


def test_printed_ratio_check_rejects_a_wrong_ratio():
    assert _printed_ratio_matches('0.192', '0.0245', '7.84')      # 7.8367...
    assert not _printed_ratio_matches('0.192', '0.0245', '7.90')


def _with_paper(study, *, after2, late, bound_after2, bound_late, joint2=0.001):
    """Return ``study`` with the paper case's joint-1 numbers replaced (law and bound)."""
    paper = study.case('paper')
    law = paper.laws[LAW]
    rmse = dict(law.rmse)
    rmse['from_2s'] = np.array([after2, joint2])
    rmse['from_4s'] = np.array([late, joint2])
    brmse = dict(paper.bound.rmse)
    brmse['from_2s'] = np.array([bound_after2, 0.006])
    brmse['from_4s'] = np.array([bound_late, 0.006])
    laws = dict(paper.laws)
    laws[LAW] = replace(law, rmse=rmse)
    new = replace(paper, laws=laws, bound=replace(paper.bound, rmse=brmse))
    return replace(study, cases=tuple(new if c is paper else c for c in study.cases))


def test_verdict_against_hand_numbers(quick_study):
    # targets 1.6x (t >= 2 s) and 1.3x (4 <= t < T) the bound, joint 2 <= 0.003 rad
    ok = _with_paper(quick_study, after2=0.0392, late=0.0318, bound_after2=0.0245,
                     bound_late=0.0245)
    checks = verdict(ok)
    assert [c.holds for c in checks[:3]] == [True, True, True]   # 1.6x, 1.298x, 0.001 rad
    assert '0.0392 rad = 1.6 times the bound (0.0245 rad' in checks[0].evidence
    bad = _with_paper(quick_study, after2=0.0393, late=0.0319, bound_after2=0.0245,
                      bound_late=0.0245, joint2=0.0031)
    assert [c.holds for c in verdict(bad)[:3]] == [False, False, False]   # 1.604x, 1.302x
    # every case: the median and largest ratio to the case's bound (the quick run: paper and
    # step), the largest named
    worst = _with_paper(quick_study, after2=2.0, late=0.0318, bound_after2=0.0245,
                        bound_late=0.0245)
    by_claim = {c.claim: c for c in verdict(worst)}
    largest = next(c for k, c in by_claim.items() if 'the largest RMSE' in k)
    assert not largest.holds and largest.evidence == '81.6 times (paper)'
    hard = next(c for k, c in by_claim.items() if 'stayed reactive' in k)
    assert 'step' in hard.evidence
    doc = render_doc(bad)
    assert doc.count('**does not hold**') >= 3


def _mc(quick_study, n=5):
    """Return a Monte-Carlo record of ``n`` draws built from the quick one (draw 0 repeated)."""
    mc = quick_study.monte_carlo
    take = np.zeros(n, dtype=int)

    def pick(x):
        if isinstance(x, dict):
            return {k: pick(v) for k, v in x.items()}
        return x[take]

    arrays = {f: pick(getattr(mc, f)) for f in (
        'masses', 'lengths', 'disturbance_scale', 'amplitude', 'omega', 'effort_min',
        'effort_max', 'law', 'base', 'bound', 'bound_converged', 'law_chattering',
        'base_chattering', 'law_saturated', 'base_saturated', 'lemma1_radius', 'periodic',
        'demand_outside', 'bound_gap', 'bound_shooting', 'bound_optimiser_whole')}
    return MonteCarloRecord(mc.duration, mc.seed, bound_statuses=('Solve_Succeeded',) * n,
                            sim_seconds=1.0, bound_seconds=1.0, **arrays)


def test_worse_draws_are_grouped_by_the_first_reason(quick_study):
    mc = _mc(quick_study)
    for w in mc.law:
        mc.base[w][:] = 0.1
        mc.law[w][:] = 0.1
    mc.law['whole'][:, 0] = [0.2, 0.2, 0.2, 0.2, 0.104]     # draw 4: 4 % worse, not counted
    mc.lemma1_radius[:] = [1.2, 1.2, 0.8, 0.8, 0.8]         # draws 0, 1: Lemma 1 first
    mc.demand_outside[:] = [[0.3, 0.1], [0.3, 0.0], [0.3, 0.1], [0.3, 0.0], [0.3, 0.1]]
    mc.periodic[:] = [False, True, True, False, True]
    groups = D.worse_groups(mc, 0.05)
    assert {k: list(v) for k, v in groups.items()} == {
        'lemma1': [0, 1], 'joint2': [2], 'nonperiodic': [3], 'other': []}
    mc.periodic[3] = True
    assert list(D.worse_groups(mc, 0.05)['other']) == [3]
    text = D._worse(replace(quick_study, monte_carlo=mc), D.Filler(D.template_blocks(), 'T'))
    assert 'In 4 of the 5 draws' in text
    for head in ('**Lemma 1 violated** (2 draw(s)', '**Joint 2 must saturate too** (1 draw(s)',
                 '**None of the above** (1 draw(s)'):
        assert head in text
    assert '**Disturbance not periodic' not in text


def test_method_is_the_law_docstring():
    md = D.method_markdown()
    doc = anticipating.__doc__
    # every equation of the docstring is in a fenced block of the method section
    fenced = re.findall(r'```text\n(.*?)\n *```', md, re.DOTALL)
    for eq in ('u_i = phi(q, qd, qdd) theta_i + sum_k (a_ik cos(w_k t) + b_ik sin(w_k t))',
               'sum_j Delta_j e_j^2 + rho_a sum_j Delta_j w_j^2',
               'effort_min + m - b <= D(path) + M_ii (w_j - w_bar_j) <= effort_max - m + b'):
        assert eq in doc
        assert any(eq in block for block in fenced), eq
    assert len(fenced) == doc.count('::\n') == 3
    prose = md.replace('```', '')
    for leftover in ('::', ':class:', ':mod:', '``', '======'):
        assert leftover not in prose
    assert 'Assumptions, and when the law falls back' in md
    assert md.startswith('A reactive law')


def test_rst_to_markdown():
    text = ('Title\n=====\n\nSee :class:`~a.b.C` and :mod:`~x.y`, ``z``::\n\n'
            '    e = 1\n\n  * item ::\n\n      f = 2\n\nEnd.\n')
    assert D.rst_to_markdown(text) == (
        'See `C` and `x.y`, `z`:\n\n```text\ne = 1\n```\n\n  * item:\n\n  ```text\n  f = 2\n'
        '  ```\n\nEnd.')
