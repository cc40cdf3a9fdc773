"""The evaluation of law ``anticipating`` on cases it was not tuned on."""

import numpy as np
import pytest

from tdectl_ros.analysis.anticipation import CASES, evaluate_case, format_results, main

BY_NAME = {c.name: c for c in CASES}


@pytest.mark.parametrize('name', ['w1.1', 'len1.1'])
def test_never_more_than_5_percent_worse_than_proposed(name):
    # Two cases added after the law's settings were frozen: a reference whose period the
    # disturbance does not share (the law must fall back) and a longer-armed plant (it
    # must anticipate).  Every joint, over t >= 2 s and over the whole run.
    case = BY_NAME[name]
    assert case.role == 'fresh'
    r = evaluate_case(case)
    assert np.all(r.rmse_after2 <= 1.05 * r.base_after2), (r.rmse_after2, r.base_after2)
    assert np.all(r.rmse_all <= 1.05 * r.base_all), (r.rmse_all, r.base_all)
    assert r.within_limits and r.late == 0
    if name == 'len1.1':
        assert r.rmse_late[0] < 0.5 * r.base_late[0]     # it does anticipate there
        assert r.active_share[0] > 0.5
    else:
        assert r.active_share.max() < 0.2


def test_the_table_has_one_row_per_case(capsys):
    assert main(['--cases', 'incommensurate', '--duration', '2.5']) == 0
    out = capsys.readouterr().out
    rows = [ln for ln in out.splitlines() if ln.startswith('| incommensurate')]
    assert len(rows) == 1 and '| 1.000, 1.000 |' in rows[0]      # reactive: ratio exactly 1
    assert main(['--cases', 'nonsense']) == 2


def test_format_results_marks_limit_violations():
    r = evaluate_case(BY_NAME['step'], duration=2.0)
    assert '| yes |' in format_results([r])
    assert '| NO |' in format_results([r.__class__(**{**r.__dict__, 'within_limits': False})])


def test_monte_carlo_runs_both_laws_on_every_draw():
    from tdectl_ros.analysis.anticipation import format_monte_carlo, monte_carlo
    mc = monte_carlo(4, seed=3, duration=2.5)
    assert len(mc.configs) == 4 and mc.law_after2.shape == (4, 2)
    for arr in (mc.law_after2, mc.base_after2, mc.law_all, mc.base_all):
        assert np.all(np.isfinite(arr)) and np.all(arr > 0.0)
    # Draws differ (the seed is used) and the same seed gives the same draws.
    assert len({c.plant.masses for c in mc.configs}) == 4
    again = monte_carlo(4, seed=3, duration=2.5)
    np.testing.assert_array_equal(again.law_all, mc.law_all)
    table = format_monte_carlo(mc)
    assert table.count('| all | 4 |') == 2
