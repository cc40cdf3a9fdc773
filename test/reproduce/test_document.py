"""
The generated document: every field filled, and no number in it that the study did not produce.

The honest check of "no typed numbers" renders the document from a study in
which every number is NaN (floats) or a sentinel (integers), with a paper whose
printed numbers are NaN too.  Whatever the document then still shows as a
digit was typed into the template or into the code that fills it; only an
explicit allow-list of equation, section, figure and citation numbers, symbol
indices (m1, q2, K2, case1/...) and the structural counts of the verdict
(checked against the verdict itself) may remain.
"""

from dataclasses import fields, replace
import math
import re

import numpy as np
import pytest

from tdectl_ros.docgen import nanize, SENTINEL_INT, typed_digits
from tdectl_ros.reproduce import (Case, Law, PAPER, Paper, Reading, RunInfo, RunKey, Settings,
                                  study_groups, Variant, verdict)
from tdectl_ros.reproduce.document import BLOCKS, render_doc, template_blocks, template_fields
from tdectl_ros.reproduce.study import GroupTiming, Study

NAN = float('nan')

# Digits the template may type: section, equation, figure and citation numbers
# of the paper, Lemma 1, and indices (symbol subscripts and exponents, case and
# joint numbers, initial values q(0)).
ALLOWED = [
    r'Sec\. 5', r'Figs\. 3-10', r'Eq\. \((?:37|44|45)\)', r'\((?:18|37|44)\)', r'\[(?:23|37)\]',
    r'Lemma 1',
    r'[A-Za-z_]\d+',              # m1, q2, K2, G1, B1, RK4, case1, j1, theta_hat_2, ...
    r'\^-?\d',                    # ^2, ^-1
    r'\b(?:case|joint|Joint)[ -]\d\b',
    r'\w\(0\)',                   # q(0), theta(0)
    r'(?m)^\d\. ',                 # markdown list items
    r'\b1/s\b',                   # the unit
]


def nan_paper() -> Paper:
    """Return the paper with its printed numbers NaN and its formulas placeholders."""
    out = {}
    for f in fields(Paper):
        value = getattr(PAPER, f.name)
        if f.name == 'table2':
            out[f.name] = tuple(c._replace(saturation_time='nan', mape='nan', joint=c.joint)
                                for c in value)
        elif isinstance(value, str):
            out[f.name] = f'PAPER_{f.name.upper()}'
        else:
            raise TypeError(f'nan_paper: no rule for Paper.{f.name}')
    return Paper(**out)


SENTINEL_INFO = RunInfo(command='COMMAND', wall_time=NAN, figures=True, machine='MACHINE',
                        cpu_count=SENTINEL_INT, python='PYTHON', numpy='NUMPY', system='SYSTEM')


def full_sentinel_study(quick_study) -> Study:
    """Return a study with every run of the full plan, all numbers NaN (no simulation)."""
    template = quick_study.get(*_main_proposed_case1())
    records = {}
    groups = study_groups(Settings())
    for g in groups:
        for m in g.members:
            records[RunKey(g.key, m)] = replace(template, key=RunKey(g.key, m))
    study = Study(Settings(), records, {g.key: GroupTiming(1.0, 1.0) for g in groups},
                  quick_study.evidence)
    return replace(nanize(study), info=SENTINEL_INFO)


def _main_proposed_case1():
    return Reading.MAIN, Law.PROPOSED, Case.LARGER_GAIN


def _strip_counts(doc, study):
    """Remove the verdict's counts and the number of batches, checking them."""
    checks = verdict(study)
    alt = verdict(study, Variant.MBAR_LEMMA1)
    held = sum(c.holds for c in checks)
    expected = [
        (r'Of the (\d+) checks', [len(checks)]),
        (r'(\d+) hold and (\d+) do not', [held, len(checks) - held]),
        (r'(\d+) of (\d+) checks hold', [sum(c.holds for c in alt), len(alt)]),
        (r'for (\d+) batched simulations', [len(study.timings)]),
    ]
    for pattern, values in expected:
        found = re.findall(pattern, doc)
        assert len(found) == 1, pattern
        got = found[0] if isinstance(found[0], tuple) else (found[0],)
        assert [int(v) for v in got] == values, pattern
        doc = re.sub(pattern, '', doc)
    return doc


def _typed_digits(text):
    """Return each digit left once the allowed ones are gone, with 20 characters around it."""
    return typed_digits(text, ALLOWED)


def test_template_blocks_and_fields():
    blocks = template_blocks()
    assert sorted(blocks) == sorted(BLOCKS)
    assert 'period_ms' in template_fields(blocks['document'])
    # $$ would be an escaped dollar: the template has none, and no stray $
    for name, block in blocks.items():
        assert '$$' not in block
        stripped = re.sub(r'\$\{\w+\}', '', block)
        assert '$' not in stripped, name
    with pytest.raises(ValueError, match='expected the blocks'):
        template_blocks('%% document\nonly one block\n')


def test_template_prose_types_no_number():
    # the template's own text (its fields removed) has only allowed digits
    for name, block in template_blocks().items():
        prose = re.sub(r'\$\{\w+\}', '', block)
        assert _typed_digits(prose) == [], name


def test_the_nan_full_study_renders_with_no_typed_number(quick_study):
    study = full_sentinel_study(quick_study)
    doc = render_doc(study, paper=nan_paper())
    assert '$' not in doc
    # every section is there: nothing was left out for a missing run
    for head in ('## Verdict', '## Table II', '## Sensitivity to the readings',
                 '## Ablation of the proposed law', '## Recommended setting',
                 '## Interpretations chosen', '## How this file was made'):
        assert head in doc
    assert 'left out' not in doc
    assert _typed_digits(_strip_counts(doc, study)) == []


def test_the_nan_quick_study_renders_with_no_typed_number(quick_study):
    study = replace(nanize(quick_study), info=SENTINEL_INFO)
    doc = render_doc(study, paper=nan_paper())
    assert '$' not in doc
    assert _typed_digits(_strip_counts(doc, study)) == []


def test_the_check_catches_a_typed_number(quick_study):
    # the same check on a document with one number typed into its prose fails
    study = full_sentinel_study(quick_study)
    doc = render_doc(study, paper=nan_paper())
    doc = doc.replace('## Ablation of the proposed law', '## Ablation (within 5 minutes)')
    left = _typed_digits(_strip_counts(doc, study))
    assert len(left) == 1 and 'within 5 minutes' in left[0]


def test_render_doc_quick(quick_study):
    doc = render_doc(quick_study)
    assert doc.startswith('# Reproducing')
    assert '## Verdict' in doc and 'QUICK RUN' in doc
    assert '2.4472' in doc and 'does not hold' in doc
    # the tables that need the optional runs are left out with a sentence, not dashes
    assert 'These tables are left out: this run has no run' in doc and '`--quick`' in doc
    assert '| - |' not in doc and '## Ablation of the proposed law' not in doc
    # numbers of the run, of the configuration and of the paper's table
    assert '1.7922-3.0202 s' in doc                          # Table II, joint 1
    assert '743-5200 1/s' in doc and 'below L = 0.38 ms' in doc   # p2 / Mbar, 2 / 5200
    assert 'friction 0.02 sin(q) as printed' in doc
    assert 't = 0.75 and 1.75 s of every 2 s period' in doc
    m = quick_study.get(*_main_proposed_case1()).final
    assert f'proposed with the paper Mbar: RMSE {m.rmse[0]:.4f}' in doc


def test_render_doc_without_figures(quick_study):
    doc = render_doc(replace(quick_study, info=RunInfo(figures=False)))
    assert 'No figures were written' in doc and 'torques.png)' not in doc


def test_nanize_is_complete(quick_study):
    # nothing numeric survives the transformation (a new field type would raise)
    study = nanize(quick_study)
    rec = study.get(*_main_proposed_case1())
    assert math.isnan(rec.duration) and np.isnan(rec.final.rmse).all()
    assert np.isnan(study.evidence.demand.u_id).all()
    assert math.isnan(study.settings.period)
