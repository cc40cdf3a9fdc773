"""The planner: constraints, continuity, trust, fallbacks (pure function of a request)."""

from dataclasses import replace
import math

from anticipation_loop import CONFIG, Loop
import numpy as np
import pytest

from tdectl_ros.core import load_config
from tdectl_ros.core.planning.demand import predict_demand
from tdectl_ros.core.planning.planner import (compute_plan, evaluate_plan, MODE_ACTIVE,
                                              MODE_FALLBACK, MODE_REACTIVE, PlannerSettings,
                                              trust_distance)
from tdectl_ros.core.reference import SinusoidReference


@pytest.fixture(scope='module')
def requests_and_plans():
    """Return every request of 4 s of the paper case, with the plan computed from it."""
    loop = Loop(load_config(CONFIG), inline=False)
    out = []
    for _ in range(4000):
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


def test_planned_torques_stay_within_the_limits_minus_the_margin(requests_and_plans):
    # Without the deadband, every trusted cell must satisfy
    # effort_min + m <= D(t) + M_ii w <= effort_max - m on the planner's sub-samples,
    # and the upper bound must be reached somewhere (the plan is shaped by it).
    checked = binding = 0
    for req, _ in requests_and_plans:
        if req.t_start < 1.0:
            continue
        req = replace(req, settings=replace(req.settings, deadband=0.0))
        plan = compute_plan(req)
        s = req.settings
        margin = s.margin * (req.upper - req.lower)
        N = plan.w.shape[-1]
        for i in range(2):
            model = plan.active[0][i]
            if model is None:
                continue
            tt = req.t_start + np.arange(N * s.sub_samples + 1) * (s.grid / s.sub_samples)
            cell = np.minimum(np.floor((tt - req.t_start) / s.grid + 1e-9).astype(int), N - 1)
            ydd = req.references[0].evaluate(tt)[2]
            d = predict_demand(model, tt, ydd, (i,))[:, i]
            tau = d + plan.inertia[0, i] * plan.w[0, i, cell]
            centre = req.t_start + (cell + 0.5) * s.grid
            trusted = trust_distance(centre, model.t_start, model.t_end,
                                     req.periods[0]) <= s.lead
            hi = req.upper[i] - margin[i]
            lo = req.lower[i] + margin[i]
            assert np.all(tau[trusted] <= hi + 1e-9), (req.t_start, i, tau[trusted].max())
            assert np.all(tau[trusted] >= lo - 1e-9), (req.t_start, i, tau[trusted].min())
            checked += 1
            binding += bool(np.any(tau[trusted] > hi - 1e-6))
    assert checked >= 40 and binding >= 10


def test_a_plan_starts_where_the_plan_in_force_is(requests_and_plans):
    # Continuity: at its start the new plan has the deviation, velocity of the old one.
    for (req, plan), (_, previous) in zip(requests_and_plans[1:], requests_and_plans[:-1]):
        e, ed, _ = evaluate_plan(previous, np.array([req.t_start]))
        np.testing.assert_allclose(plan.e[..., 0], e[..., 0], rtol=0, atol=1e-15)
        np.testing.assert_allclose(plan.ed[..., 0], ed[..., 0], rtol=0, atol=1e-15)
        np.testing.assert_array_equal(req.e0, e[..., 0])


def test_the_same_request_gives_the_same_plan(requests_and_plans):
    req, plan = requests_and_plans[-1]
    again = compute_plan(req)
    for name in ('e', 'ed', 'w', 'tau', 'mode', 'inertia'):
        np.testing.assert_array_equal(getattr(again, name), getattr(plan, name))


def test_without_a_period_the_plan_is_zero_and_reactive(requests_and_plans):
    req = _late_request(requests_and_plans)
    ref = SinusoidReference((0.0, 0.0), (0.4, 0.6), (0.4, 0.6), (math.pi, math.sqrt(2) * math.pi))
    assert ref.period is None
    zero = np.zeros_like(req.e0)
    plan = compute_plan(replace(req, references=(ref,), periods=(None,), e0=zero, ed0=zero,
                                w0=zero, previous=None))
    assert plan.is_zero()
    assert np.all(plan.mode == MODE_REACTIVE)


def test_a_plan_needing_too_large_a_deviation_is_dropped(requests_and_plans):
    req = _late_request(requests_and_plans)
    normal = compute_plan(req)
    assert normal.mode[0, 0] == MODE_ACTIVE
    limit = 0.5 * float(np.max(np.abs(normal.e[0, 0])))
    strict = compute_plan(replace(req, settings=replace(req.settings, max_deviation=limit)))
    assert strict.rejected[0, 0] and strict.mode[0, 0] == MODE_FALLBACK
    # The replacement returns smoothly to the reference: same start, no torque model.
    assert strict.e[0, 0, 0] == req.e0[0, 0] and strict.ed[0, 0, 0] == req.ed0[0, 0]
    assert np.all(np.isnan(strict.tau[0, 0]))
    assert abs(strict.e[0, 0, -1]) < abs(req.e0[0, 0]) + 1e-3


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
    ({'accel_weight': 0.0, 'jerk_weight': 0.0}, 'must be strictly convex'),
])
def test_settings_are_validated(changes, match):
    with pytest.raises(ValueError, match=match):
        PlannerSettings(**changes)
