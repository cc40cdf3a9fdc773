"""tdectl study: draws, distribution tables, files, and the bound ratios."""

import csv
import io
from pathlib import Path

import numpy as np
import pytest

from tdectl_ros.core import load_config
from tdectl_ros.tuning.backends import InProcessRunner
from tdectl_ros.tuning.study import (format_summary, run_study, study, StudySettings,
                                     summary_rows, write_study)

CONFIG_DIR = Path(__file__).resolve().parents[2] / 'config'
SMALL = StudySettings(draws=12, vary='all', seed=3, settle=0.5, duration=1.5, chunk_size=5)


@pytest.fixture(scope='module')
def small():
    """Run a 12-draw study of recommended.yaml (1.5 s runs), shared by the table tests."""
    return study(load_config(CONFIG_DIR / 'recommended.yaml'), SMALL, runner=InProcessRunner())


def test_every_draw_has_its_metrics_and_limits_form_batches(small):
    D, n = 12, 2
    for name in ('rmse', 'rmse_settled', 'max_abs_error', 'saturation_time', 'chattering',
                 'chattering_ratio'):
        assert small.metrics[name].shape == (D, n) and np.all(np.isfinite(small.metrics[name]))
    assert small.metrics['lemma1_rho'].shape == (D,)
    levels = {d.factors['limits'][0] for d in small.draws}
    assert len(levels) > 1
    # chunks of at most 5 members, one set of limits each
    assert small.chunks >= len(levels) and small.chunks >= 3
    np.testing.assert_allclose(small.metrics['chattering_ratio'],
                               small.metrics['chattering'] / small.metrics['chattering_ideal'])


def test_table_is_median_p90_and_worst_of_the_draws(small):
    rows = {(r.metric, r.joint): r for r in summary_rows(small)}
    v = small.metrics['rmse_settled'][:, 1]
    r = rows[('rmse_settled', 'joint2')]
    # 12 values: the median is the mean of the 6th and 7th smallest; p90 interpolates
    # between the 10th and 11th (position 0.9 * 11 = 9.9, zero-based)
    s = np.sort(v)
    assert r.median == pytest.approx(0.5 * (s[5] + s[6]))
    assert r.p90 == pytest.approx(s[9] + 0.9 * (s[10] - s[9]))
    assert r.worst == s[-1] and r.count == 12 and r.diverged == 0
    assert rows[('lemma1_rho', '-')].worst == small.metrics['lemma1_rho'].max()
    text = format_summary(small)
    assert '| metric | unit | joint | median | p90 | worst | draws | diverged |' in text
    assert 'masses x U(0.8, 1.2)' in text and 'limits x one of (0.9, 1, 1.1)' in text


def test_same_seed_same_draws_and_numbers(small):
    again = study(load_config(CONFIG_DIR / 'recommended.yaml'),
                  StudySettings(**{**SMALL.__dict__, 'chunk_size': 3}), runner=InProcessRunner())
    assert [d.factors for d in again.draws] == [d.factors for d in small.draws]
    for name, values in small.metrics.items():
        assert np.array_equal(values, again.metrics[name], equal_nan=True), name


def test_files(small, tmp_path):
    files = write_study(small, tmp_path, figure=True)
    assert set(files) == {'draws', 'summary', 'markdown', 'figure'}
    with open(files['draws']) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 12
    assert float(rows[4]['masses_1']) == small.draws[4].factors['masses'][0]
    assert float(rows[4]['rmse_joint1']) == small.metrics['rmse'][4, 0]
    with open(files['summary']) as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 6 * 2 + 1 and table[0]['metric'] == 'rmse'
    assert files['figure'].stat().st_size > 10_000
    assert files['markdown'].read_text().startswith('Monte-Carlo study of law proposed')


def test_bound_ratios_reuse_one_solver(tmp_path):
    pytest.importorskip('casadi')
    from tdectl_ros.bound import compute_bound
    base = load_config(CONFIG_DIR / 'recommended.yaml')
    settings = StudySettings(draws=2, vary='plant,limits', seed=1, settle=0.1, duration=0.3,
                             bound=True)
    res = study(base, settings, runner=InProcessRunner())
    assert res.bound_converged == (True, True)
    assert {k for k in res.metrics if k.startswith('bound_')} == {
        'bound_rmse_whole', 'bound_ratio_whole'}        # 0.3 s reaches no later window
    np.testing.assert_allclose(res.metrics['bound_ratio_whole'],
                               res.metrics['rmse_whole'] / res.metrics['bound_rmse_whole'])
    # the reused solver gives the bound a fresh one gives
    cfg = base.with_params(dict(res.draws[1].overrides))
    fresh = compute_bound(cfg, grid=0.01, duration=0.3)
    np.testing.assert_allclose(res.metrics['bound_rmse_whole'][1], fresh.rmse['whole'],
                               rtol=1e-6)
    assert 'Bound: solved for every draw' in format_summary(res)


def test_command_prints_the_table_and_writes_the_files(tmp_path):
    out = io.StringIO()
    code = run_study(str(CONFIG_DIR / 'recommended.yaml'), settings=SMALL,
                     output=str(tmp_path / 'st'), figure=False, quiet=True, out=out,
                     err=io.StringIO())
    assert code == 0
    assert '| rmse_settled | rad | joint1 |' in out.getvalue()
    assert sorted(p.name for p in (tmp_path / 'st').iterdir()) == [
        'draws.csv', 'summary.csv', 'summary.md']
