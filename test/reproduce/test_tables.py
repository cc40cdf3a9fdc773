"""Table II next to the paper's, the verdict, and the tables that need optional runs."""

import csv
from pathlib import Path

import pytest

from tdectl_ros.reproduce import (Case, Law, MissingRunError, PAPER, PAPER_TABLE2, Reading,
                                  table2_rows, torque_class, Variant, verdict, write_table2)
from tdectl_ros.reproduce.tables import ablation_rows, recommended_rows, sensitivity_rows

PAPER_NAME = 'liu-wang-yang-2023-tde-robot.txt'
REPO = Path(__file__).resolve().parents[2]


def _paper_text():
    """
    Find the paper in ``shared/paper/`` beside the repository.

    CI checks out ``shared/`` next to the clone (``REPO.parent``); a git
    worktree kept one level deeper (``<root>/wt/<name>``) finds it beside an
    ancestor, so every ancestor is tried, nearest first.
    """
    for base in (REPO.parent, *REPO.parent.parents):
        path = base / 'shared' / 'paper' / PAPER_NAME
        if path.is_file():
            return path
    return None


PAPER_TEXT = _paper_text()


def _cell(rows, gain, method, joint, column, law=None):
    hits = [r for r in rows if r['Gain'] == gain and r['Method'] == method
            and r['Joint'] == f'Joint {joint}' and (law is None or r['Law'] == law.value)]
    assert hits, (gain, method, joint)
    return {r[column] for r in hits}


def test_table2_writer_puts_paper_values_in_the_right_cells(quick_study, tmp_path):
    rows = table2_rows(quick_study)
    paths = write_table2(rows, tmp_path)
    with open(paths[1], newline='') as fh:
        back = list(csv.DictReader(fh))
    assert len(back) == 16            # 2 cases x (3 + 1 stand-ins) x 2 joints
    for data in (rows, back):
        # both [37] stand-in rows carry the paper's [37] values
        assert _cell(data, 'Larger gain', '[37]', 1, 'Saturation time paper [s]') == {'2.4472'}
        assert _cell(data, 'Larger gain', '[37]', 1, 'MAPE paper [%]') == {'40.8751'}
        assert _cell(data, 'Larger gain', '[23]', 1, 'MAPE paper [%]') == {'175.0475'}
        assert _cell(data, 'Larger gain', '[23]', 2, 'Saturation time paper [s]') == {'0.0083'}
        assert _cell(data, 'Smaller gain', '[23]', 2, 'MAPE paper [%]') == {'180.7400'}
        assert _cell(data, 'Smaller gain', 'Proposed', 1, 'Saturation time paper [s]') \
            == {'1.7922'}
        assert _cell(data, 'Smaller gain', '[37]', 1, 'Torque (paper)') == {'Smooth'}
        assert _cell(data, 'Larger gain', 'Proposed', 2, 'MAPE paper [%]') == {'4.3447'}
        # the law labels come from the law registry
        assert _cell(data, 'Larger gain', '[37]', 1, 'Our law') == {'[37]-B1', '[37]-B2'}
    # our numbers sit in the same row as the paper's
    ours = _cell(back, 'Larger gain', '[37]', 1, 'MAPE ours [%]', Law.AUX)
    m = quick_study.get(Reading.MAIN, Law.AUX, Case.LARGER_GAIN).final
    assert ours == {f'{m.mape[0]:.4f}'}
    md = paths[0].read_text()
    line = next(ln for ln in md.splitlines() if '2.4472' in ln)
    assert '40.8751' in line and 'Joint 1' in line and 'Small chattering' in line


@pytest.mark.skipif(PAPER_TEXT is None,
                    reason=f'{PAPER_NAME} not found in shared/paper/ beside {REPO} or an '
                    'ancestor')
def test_paper_table_constant_matches_the_paper_text():
    text = PAPER_TEXT.read_text()
    block = text[text.index('Table II. Statistical analysis.'):]
    lines = block.splitlines()
    for cell in PAPER_TABLE2:
        assert f'{cell.torque}\t{cell.saturation_time} s\t{cell.mape}%' in block
        # ... on the line of its joint (and, for joint 1, of its gain and method)
        line = next(ln for ln in lines
                    if f'{cell.torque}\t{cell.saturation_time} s\t{cell.mape}%' in ln)
        assert f'Joint {cell.joint}' in line
        if cell.joint == 1:
            assert cell.method in line
    assert len(PAPER_TABLE2) == 12
    # the printed forms quoted by the document are the paper's
    flat = text.replace(' ', '').replace('\\', '')
    assert '4sin(3Pi)' in flat and '4sin(3Pi)+1.3' in flat
    assert 'r_1^2cos(q_2)g' in flat
    assert '0.02sin(q_1)' in flat


def test_paper_cell_lookup():
    assert PAPER.cell(Case.SMALLER_GAIN, 'Proposed', 1).saturation_time == '1.7922'
    with pytest.raises(LookupError, match='Proposed'):
        PAPER.cell(Case.SMALLER_GAIN, 'Proposed', 3)


def test_torque_class_thresholds():
    assert torque_class(100.0, 100.0) == 'Smooth'
    assert torque_class(200.0, 100.0) == 'Smooth'          # ratio 2: the bound is inclusive
    assert torque_class(500.0, 100.0) == 'Small chattering'
    assert torque_class(5000.0, 100.0) == 'Severe chattering'
    assert torque_class(float('nan'), 100.0) == 'diverged'
    assert torque_class(3.0, 1.0, ((5.0, 'a'), (float('inf'), 'b'))) == 'a'


def test_verdict_structure(quick_study):
    checks = verdict(quick_study)
    # 5 claims x 2 cases
    assert len(checks) == 10
    assert [c.case for c in checks] == [Case.LARGER_GAIN] * 5 + [Case.SMALLER_GAIN] * 5
    # at L = 1 ms with the paper's gains the proposed law chatters: no smooth torque
    smooth = [c for c in checks if c.claim == 'smooth torque (proposed)']
    assert len(smooth) == 2 and not any(c.holds for c in smooth)
    assert 'Severe chattering' in smooth[0].evidence
    # the Lemma 1 variant takes B2 as it is (it has no Mbar), the others change
    alt = verdict(quick_study, variant=Variant.MBAR_LEMMA1)
    rmse = [c for c in alt if c.claim.startswith('smaller tracking error (RMSE')][0]
    b2 = quick_study.get(Reading.MAIN, Law.MODEL, Case.LARGER_GAIN).final
    assert f'[37]-B2 {b2.rmse[0]:.4g}' in rmse.evidence
    assert rmse.evidence != [c for c in checks if c.claim == rmse.claim][0].evidence


@pytest.mark.parametrize('build', [sensitivity_rows, ablation_rows, recommended_rows])
def test_tables_of_optional_runs_raise_on_a_quick_study(quick_study, build):
    # the quick study has no gravity, ablation or coarse runs: the tables that
    # need them raise (the document then leaves them out with a sentence)
    with pytest.raises(MissingRunError):
        build(quick_study)
