"""The planner: constraints, continuity, determinism, fallbacks, steps (pure function)."""

from dataclasses import replace
import math
import pickle

from anticipation_loop import CONFIG, Loop
import numpy as np
import pytest

from tdectl_ros.core import load_config
from tdectl_ros.core.planning import planner as P
from tdectl_ros.core.planning.planner import (compute_plan, evaluate_plan, jump_offsets,
                                              MODE_ACTIVE, MODE_FALLBACK, MODE_LEARNING,
                                              PlannerConstants, PlannerSettings, trust_distance)
from tdectl_ros.core.reference import StepReference


@pytest.fixture(scope='module')
def requests_and_plans():
    """Return every request of 5 s of the paper case, with the plan computed from it."""
    loop = Loop(load_config(CONFIG), inline=False)
    out = []
    for _ in range(5000):
        req = loop.step()
        if req is not None:
            plan = compute_plan(req)
            loop.law.planning.offer(plan)
            out.append((req, plan))
    return out


def _late_request(requests_and_plans, t_min=3.0):
    """Return a request after one period with a credible joint-1 model."""
    for req, plan in requests_and_plans:
        if req.t_start >= t_min and plan.mode[0, 0] == MODE_ACTIVE:
            return req
    raise AssertionError('no active plan after t_min')


def _demands(req):
    """Return the per-joint demand the planner bounds (its internals, recomputed)."""
    plan = compute_plan(req)
    models = plan.models[0]
    path = P._Path(req, 0)
    rows = P._StateRows(models.state, path) if models.state is not None else None
    out = []
    for i in range(req.lower.size):
        opts = []
        if models.fourier is not None:
            opts.append(P._fourier_demand(req, 0, i, models.fourier, path, req.periods[0]))
        if models.state is not None:
            opts.append(P._state_demand(req, 0, i, models.state, path, rows, req.periods[0]))
        out.append(P._merge([o for o in opts if o is not None and o.trusted.any()]))
    return plan, out


def test_planned_torques_stay_within_the_limits_minus_the_margin(requests_and_plans):
    # Without the deadband, the torque each plan expects in a cell its model trusts is within
    # effort_min + m + spread .. effort_max - m - spread (the spread: how far the sampled
    # demand of the cell goes beyond its centre), and the upper bound is reached somewhere.
    checked = binding = 0
    for req, _ in requests_and_plans:
        if req.t_start < 2.0:
            continue
        req = replace(req, settings=replace(req.settings, deadband=0.0))
        plan, demands = _demands(req)
        margin = req.settings.margin * (req.upper - req.lower)
        for i, d in enumerate(demands):
            if d is None or plan.mode[0, i] != MODE_ACTIVE:
                continue
            tau = plan.tau[0, i][d.trusted]
            hi = req.upper[i] - margin[i] - d.spread_hi[d.trusted]
            lo = req.lower[i] + margin[i] + d.spread_lo[d.trusted]
            assert np.all(tau <= hi + 1e-9), (req.t_start, i, np.max(tau - hi))
            assert np.all(tau >= lo - 1e-9), (req.t_start, i, np.min(tau - lo))
            checked += 1
            binding += bool(np.any(tau > hi - 1e-6))
    assert checked >= 40 and binding >= 10


def test_a_plan_starts_where_the_plan_in_force_is(requests_and_plans):
    # Continuity: at its start the new plan has the deviation and velocity of the old one.
    for (req, plan), (_, previous) in zip(requests_and_plans[1:], requests_and_plans[:-1]):
        e, ed, _ = evaluate_plan(previous, np.array([req.t_start]))
        np.testing.assert_allclose(plan.e[..., 0], e[..., 0], rtol=0, atol=1e-15)
        np.testing.assert_allclose(plan.ed[..., 0], ed[..., 0], rtol=0, atol=1e-15)
        np.testing.assert_array_equal(req.e0, e[..., 0])


def _same(a, b):
    for name in ('e', 'ed', 'w', 'tau', 'demand', 'mode', 'inertia', 'kind', 'model_error'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.jumps == b.jumps


def test_the_same_request_gives_the_same_plan_inline_and_pickled(requests_and_plans):
    # A planner process receives the request pickled: the plan it computes is bit for bit
    # the inline one, for a request that refits a model and for one that reuses them.
    for req, plan in requests_and_plans[-2:]:
        _same(compute_plan(req), plan)
        again = pickle.loads(pickle.dumps(req))
        _same(compute_plan(again), plan)
        _same(pickle.loads(pickle.dumps(plan)), plan)


def test_without_data_the_plan_is_zero_and_learning(requests_and_plans):
    req, plan = requests_and_plans[0]
    assert req.t_start < req.settings.min_data + 0.1
    assert plan.is_zero() and np.all(plan.mode == MODE_LEARNING)


def test_models_are_refitted_one_per_plan_and_kept_between(requests_and_plans):
    times = [(p.models[0].fourier_time, p.models[0].state_time) for _, p in requests_and_plans
             if p.models[0].state is not None and p.models[0].fourier is not None]
    assert len(times) > 20
    for (f0, s0), (f1, s1) in zip(times[:-1], times[1:]):
        assert (f1 != f0) + (s1 != s0) <= 1          # at most one refit per request
    s = requests_and_plans[0][0].settings
    late = [t for t in times if t[0] > 3.0]
    for (f0, s0), (f1, s1) in zip(late[:-2], late[2:]):
        assert f1 - f0 <= s.refit_period + 2 * s.replan_period + 1e-9
        assert s1 - s0 <= s.refit_period + 2 * s.replan_period + 1e-9


def test_a_plan_needing_too_large_a_deviation_is_dropped(requests_and_plans):
    req = _late_request(requests_and_plans)
    normal = compute_plan(req)
    assert normal.mode[0, 0] == MODE_ACTIVE and np.max(np.abs(normal.e[0, 0])) > 1e-3
    limit = 0.5 * float(np.max(np.abs(normal.e[0, 0])))
    strict = compute_plan(replace(req, settings=replace(req.settings, max_deviation=limit)))
    assert strict.rejected[0, 0] and strict.mode[0, 0] == MODE_FALLBACK
    assert strict.e[0, 0, 0] == req.e0[0, 0] and strict.ed[0, 0, 0] == req.ed0[0, 0]
    assert np.all(np.isnan(strict.tau[0, 0]))


def test_without_a_credible_model_a_plan_returns_with_a_capped_acceleration(requests_and_plans):
    # Every model refused (max_model_error 0): from a deviation of 0.2 rad the plan returns
    # to the reference asking at most return_torque of the range at the last inertia.
    req = _late_request(requests_and_plans)
    s = replace(req.settings, max_model_error=0.0)
    e0 = np.array(req.e0)
    e0[0, 0] = 0.2
    plan = compute_plan(replace(req, settings=s, e0=e0))
    assert plan.mode[0, 0] == MODE_FALLBACK
    inertia = max(req.previous.prior[0, 0, 0], req.mbar[0, 0])
    cap = s.return_torque * (req.upper[0] - req.lower[0]) / inertia
    assert np.max(np.abs(plan.w[0, 0])) <= cap * (1 + 1e-12)
    assert np.max(np.abs(plan.w[0, 0])) > 0.5 * cap        # the cap is what limits it
    assert abs(plan.e[0, 0, -1]) < 0.2


def test_a_step_of_the_reference_is_planned_within_the_limits(requests_and_plans):
    # A step of joint 1 by 0.1 rad in the middle of a plan whose models are trusted
    # everywhere (max_model_error 1): r stays continuous across it, the jump is carried by
    # the plan, and the torque it expects stays within the limits minus the margin.
    req = _late_request(requests_and_plans)
    y0, _, _ = req.references[0].evaluate(req.t_start)
    t_step = req.t_start + 0.3
    ref = StepReference(tuple(float(v) for v in y0), (0.1, 0.0), t_step)
    s = replace(req.settings, max_model_error=1.0, deadband=0.0)
    step = replace(req, references=(ref,), periods=(None,), settings=s)
    plan = compute_plan(step)
    assert plan.jumps[0][0] == ((t_step, 0.1, 0.0),) and plan.jumps[0][1] == ()
    t = np.array([t_step - 1e-6, t_step])
    e, _, _ = evaluate_plan(plan, t)
    y, _, _ = ref.evaluate(t)
    r = y[:, 0] + e[0, 0]
    assert abs(r[1] - r[0]) < 1e-4                              # continuous where yd jumps
    margin = s.margin * (req.upper[0] - req.lower[0])
    assert np.nanmax(plan.tau[0, 0]) <= req.upper[0] - margin + 1e-9
    assert np.nanmin(plan.tau[0, 0]) >= req.lower[0] + margin - 1e-9
    # after the step the plan converges to the new value
    e_end, _, _ = evaluate_plan(plan, np.array([req.t_start + 1.0]))
    assert abs(e_end[0, 0, 0]) < 0.05


def test_jump_offsets_by_hand():
    J, Jd = jump_offsets(((1.0, 0.5, 0.0), (2.0, 0.0, 0.3)), np.array([0.5, 1.0, 1.5, 2.5]))
    np.testing.assert_allclose(J, [0.0, 0.5, 0.5, 0.5 + 0.15])
    np.testing.assert_allclose(Jd, [0.0, 0.0, 0.0, 0.3])


def test_cells_are_fine_then_coarse_and_the_matrices_integrate_them():
    s = PlannerSettings(grid=0.01, horizon=1.2, coarse_after=0.4, coarse_grid=0.02)
    lengths = s.cell_lengths
    assert s.cells == 80 and np.all(lengths[:40] == 0.01) and np.all(lengths[40:] == 0.02)
    c = PlannerConstants(s)
    assert c.edges[-1] == pytest.approx(1.2)
    rng = np.random.default_rng(0)
    w = rng.normal(size=80)
    e0, ed0 = 0.1, -0.4
    # integrate the piecewise-constant acceleration exactly, cell by cell
    e, ed = [e0], [ed0]
    for dl, a in zip(lengths, w):
        e.append(e[-1] + ed[-1] * dl + 0.5 * a * dl * dl)
        ed.append(ed[-1] + a * dl)
    np.testing.assert_allclose(e0 + c.steps * ed0 + c.Ge @ w, e[1:], atol=1e-12)
    np.testing.assert_allclose(ed0 + c.Gv @ w, ed[1:], atol=1e-12)
    uniform = PlannerConstants(PlannerSettings(horizon=0.8, coarse_after=0.8))
    j = np.arange(1, 81)[:, None]
    i = np.arange(80)[None, :]
    np.testing.assert_allclose(uniform.Ge, np.where(i < j, 1e-4 * (j - i - 0.5), 0.0),
                               atol=1e-15)


def test_trust_distance_by_hand():
    # Data over [0, 1.5] s of a 2 s period: phases in (1.5, 2) are unseen; t = 1.8 is 0.3 s
    # after the data end and 0.2 s before t = 2.0, which has the phase of t = 0.
    t = np.array([1.0, 1.6, 1.8, 2.1, 3.4])
    np.testing.assert_allclose(trust_distance(t, 0.0, 1.5, 2.0), [0.0, 0.1, 0.2, 0.0, 0.0])
    np.testing.assert_array_equal(trust_distance(t, 0.0, 2.5, 2.0), 0.0)


@pytest.mark.parametrize('changes, match', [
    ({'grid': 0.0}, 'anticipation.grid: expected a finite value > 0'),
    ({'margin': 0.6}, 'anticipation.margin: expected 0 <= margin < 0.5'),
    ({'horizon': 0.01}, 'anticipation.horizon: expected at least two cells'),
    ({'accel_weight': 0.0, 'jerk_weight': 0.0, 'terminal_weight': 0.0},
     'must be strictly convex'),
    ({'coarse_grid': 0.005}, 'anticipation.coarse_grid: expected at least grid'),
    ({'max_frequencies': -1}, 'state_harmonics/max_frequencies: expected >= 0'),
    ({'refit_period': 0.0}, 'anticipation.refit_period: expected a finite value > 0'),
])
def test_settings_are_validated(changes, match):
    with pytest.raises(ValueError, match=match):
        PlannerSettings(**changes)


def test_a_periodic_reference_is_not_needed():
    # The planner plans any reference: one with incommensurate joints has no period, yet the
    # state-and-time model makes the law anticipate (mode active on joint 1) within 4 s.
    cfg = load_config(CONFIG).with_params({'reference.omega': [math.pi, math.sqrt(2) * math.pi]})
    loop = Loop(cfg, inline=False)
    modes = []
    for _ in range(4000):
        req = loop.step()
        if req is not None:
            assert req.periods == (None,)
            plan = compute_plan(req)
            loop.law.planning.offer(plan)
            modes.append(plan.mode[0, 0])
    assert MODE_ACTIVE in modes
