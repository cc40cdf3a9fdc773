"""The study behind docs/anticipation.md: its settings, the bound's numbers, the records."""

import numpy as np
import pytest

from tdectl_ros.analysis.anticipation import CONFIG
from tdectl_ros.anticipation_doc.study import (_bound_record, LAW, Settings, shooting_positions,
                                               WINDOW_NAMES)
from tdectl_ros.core import load_config


def test_settings_reject_what_the_study_cannot_run():
    with pytest.raises(ValueError, match='paper case first'):
        Settings(cases=('amp0.8', 'paper'))
    with pytest.raises(ValueError, match='expected one of'):
        Settings(cases=('paper', 'nonsense'))
    with pytest.raises(ValueError, match='figure_cases'):
        Settings(cases=('paper',), figure_cases=('paper', 'amp0.8'))
    with pytest.raises(ValueError, match='proposed last'):
        Settings(reactive=('proposed', 'tdc'))
    with pytest.raises(ValueError, match='ablations'):
        Settings(ablations=('full', 'nonsense'))
    q = Settings.quick_settings(draws=5)
    assert q.quick and q.draws == 5 and q.cases[0] == 'paper'


@pytest.fixture(scope='module')
def short_bound():
    pytest.importorskip('casadi')
    from tdectl_ros.bound import compute_bound
    cfg = load_config(CONFIG)
    return cfg, compute_bound(cfg, duration=1.0)


def test_shooting_positions_are_the_optimisers_trajectory(short_bound):
    cfg, result = short_bound
    q = shooting_positions(cfg, result)
    assert q.shape == result.q.shape
    # at the shooting nodes it is the optimiser's state, and its cost is the optimiser's
    np.testing.assert_array_equal(q[::10], result.x_nodes[:-1, :2])
    rmse = np.sqrt(np.mean((q - result.yd) ** 2, axis=0))
    np.testing.assert_allclose(rmse, result.optimiser_rmse, rtol=1e-9)
    # on this stable 1 s case the open-loop replay stays as close as the solver's gap says
    assert np.max(np.abs(q - result.q)) <= result.verification_gap + 1e-9


def test_bound_record_uses_the_replay_unless_its_gap_is_too_large(short_bound):
    cfg, result = short_bound
    verified, q = _bound_record(cfg, result, gap_max=np.inf)
    assert verified.source == 'verified' and q is result.q
    for w in WINDOW_NAMES:
        np.testing.assert_array_equal(verified.rmse[w], result.rmse[w])
    shooting, q2 = _bound_record(cfg, result, gap_max=0.0)
    assert shooting.source == 'shooting' and shooting.verification_gap == result.verification_gap
    np.testing.assert_allclose(shooting.rmse['whole'], result.optimiser_rmse, rtol=1e-9)
    np.testing.assert_allclose(shooting.rmse['from_2s'], np.nan)      # T = 1 s: empty window


def test_quick_study_records(quick_study):
    s = quick_study.settings
    assert [c.case.name for c in quick_study.cases] == list(s.cases)
    assert [c.case.name for c in quick_study.ablation] == list(s.ablations)
    for c in quick_study.cases:
        assert set(c.laws) == set(s.reactive) | {LAW}
        assert c.bound.converged
        for w in WINDOW_NAMES:
            assert c.bound.rmse[w].shape == (2,)
    # the ablation 'full' is the paper case itself, run again: the same numbers
    full = quick_study.ablation[0]
    assert full.case.name == 'full'
    np.testing.assert_array_equal(full.laws[LAW].rmse['from_2s'],
                                  quick_study.case('paper').laws[LAW].rmse['from_2s'])
    assert full.bound is quick_study.case('paper').bound
    mc = quick_study.monte_carlo
    assert mc.n_draws == s.draws and mc.bound['whole'].shape == (s.draws, 2)
    assert mc.bound_converged.all() and len(mc.bound_statuses) == s.draws
    # the figure cases carry their time series, the bound's torque inside the limits
    assert [x.name for x in quick_study.series] == list(s.figure_cases)
    for x in quick_study.series:
        assert np.all((x.u_bound >= x.lower) & (x.u_bound <= x.upper))
