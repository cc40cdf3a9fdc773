"""The evaluation of law ``anticipating`` on cases it was not tuned on."""

import numpy as np
import pytest

from tdectl_ros.analysis.anticipation import CASES, evaluate_case, format_results, main

BY_NAME = {c.name: c for c in CASES}


@pytest.mark.parametrize('name', ['w1.1', 'len1.1'])
def test_never_more_than_5_percent_worse_than_proposed(name):
    # A reference whose period the disturbance does not share (the law identifies the
    # disturbance's own frequencies) and a longer-armed plant: it anticipates on both, and
    # no joint loses more than 5 % over t >= 2 s or the whole run.
    case = BY_NAME[name]
    r = evaluate_case(case)
    assert np.all(r.rmse_after2 <= 1.05 * r.base_after2), (r.rmse_after2, r.base_after2)
    assert np.all(r.rmse_all <= 1.05 * r.base_all), (r.rmse_all, r.base_all)
    assert r.within_limits and r.late == 0
    assert r.rmse_late[0] < 0.75 * r.base_late[0]
    assert r.active_share[0] > 0.5


def test_the_table_has_one_row_per_case(capsys):
    assert main(['--cases', 'incommensurate', '--duration', '2.5']) == 0
    out = capsys.readouterr().out
    rows = [ln for ln in out.splitlines() if ln.startswith('| incommensurate')]
    assert len(rows) == 1 and '| yes |' in rows[0]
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
    # T = 2.5 s: no sample in 4 <= t < T; the torque statistics are per draw and joint
    assert np.isnan(mc.law_late).all() and np.isnan(mc.base_late).all()
    for arr in (mc.law_chattering, mc.base_chattering):
        assert arr.shape == (4, 2) and np.all(arr > 0.0)
    for arr in (mc.law_saturated, mc.base_saturated, mc.demand_outside):
        assert arr.shape == (4, 2) and np.all((arr >= 0.0) & (arr <= 1.0))
    assert mc.duration == 2.5 and mc.seed == 3


def test_draws_follow_their_spec():
    from tdectl_ros.analysis.anticipation import CONFIG, draws, DrawSpec
    from tdectl_ros.core import load_config
    base = load_config(CONFIG)
    spec = DrawSpec(mass_scale=(0.9, 1.1), effort_max=(13.0, 17.0))
    out = draws(400, 7, base, spec)
    m = np.array([c.plant.masses for c in out]) / np.array(base.plant.masses)
    ln = np.array([c.plant.lengths for c in out]) / np.array(base.plant.lengths)
    a = np.array([c.reference.sin_amplitude for c in out]) / np.array(base.reference.sin_amplitude)
    w = np.array([c.reference.omega for c in out]) / np.array(base.reference.omega)
    d = np.array([c.disturbance.scale for c in out])
    assert m.min() >= 0.9 and m.max() <= 1.1 and m.max() - m.min() > 0.15
    assert ln.min() >= 0.8 and ln.max() <= 1.2
    assert d.min() >= 0.0 and d.max() <= 1.5
    # one amplitude factor and one frequency factor for both joints, cos like sin
    np.testing.assert_allclose(a[:, 0], a[:, 1])
    np.testing.assert_allclose(w[:, 0], w[:, 1])
    assert all(c.reference.cos_amplitude == c.reference.sin_amplitude for c in out)
    kept = w[:, 0] == 1.0
    assert 0.4 < kept.mean() < 0.6                  # base_frequency_share 0.5 of 400 draws
    assert w[~kept, 0].min() >= 0.8 and w[~kept, 0].max() <= 1.2
    assert {c.limits.effort_max for c in out} == {(13.0, 13.0), (17.0, 17.0)}
    assert {c.limits.effort_min for c in out} == {base.limits.effort_min}
    again = draws(400, 7, base, spec)
    assert [c.plant.masses for c in again] == [c.plant.masses for c in out]


def test_demand_outside_is_the_share_beyond_the_limits():
    from tdectl_ros.analysis.anticipation import CONFIG, demand_outside, ideal_torque
    from tdectl_ros.core import load_config
    t = np.arange(0.0, 2.0, 1e-3)
    wide = load_config(CONFIG).with_params({'limits.effort_min': [-1e3, -1e3],
                                            'limits.effort_max': [1e3, 1e3]})
    assert np.all(demand_outside(wide, t) == 0.0)
    # limits at the torque's own median: half of the samples above the upper one
    u = ideal_torque(wide, t)
    med = [float(v) for v in np.median(u, axis=0)]
    at_median = wide.with_params({'limits.effort_min': [-1e3, -1e3], 'limits.effort_max': med})
    np.testing.assert_allclose(demand_outside(at_median, t), [0.5, 0.5], atol=1e-3)
