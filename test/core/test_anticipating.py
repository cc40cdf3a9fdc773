"""
Law ``anticipating``: the targets on config/anticipating.yaml, its fallbacks, the batch.

The optimal-control bound of the paper case (torques within the limits, perfect knowledge,
10 ms grid) is 0.0244 / 0.0062 rad over t >= 2 s; the targets are 1.6x and 1.3x of it on
joint 1 and 0.003 rad on joint 2.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from tdectl_ros.core import load_config, simulate, simulate_batch
from tdectl_ros.core.build import build_controller, build_disturbance, build_model, \
    build_reference
from tdectl_ros.core.config import param_table
from tdectl_ros.core.laws import law_names, law_params
from tdectl_ros.core.planning.planner import MODE_ACTIVE, MODE_LEARNING
from tdectl_ros.core.reference import SinusoidReference
from tdectl_ros.core.simulate import Plant
from tdectl_ros.core.stability import check_lemma1
from tdectl_ros.wire import DIAGNOSTIC_SIGNALS

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'anticipating.yaml'
PI = math.pi


def _rmse(res, t0, t1=math.inf):
    m = (res.t >= t0 - 1e-9) & (res.t < t1 - 1e-9)
    return np.sqrt(np.mean(res.error[m] ** 2, axis=0))


@pytest.fixture(scope='module')
def paper_run():
    cfg = load_config(CONFIG)
    ctrl = build_controller(cfg)
    return cfg, ctrl, simulate(cfg, controller=ctrl)


def test_the_targets_on_the_paper_case(paper_run):
    cfg, ctrl, res = paper_run
    after2 = _rmse(res, 2.0)
    late = _rmse(res, 4.0, 10.0)
    assert after2[0] <= 0.039, after2            # 1.6 x the bound 0.0244 rad
    assert late[0] <= 0.0316, late               # 1.3 x the bound 0.0243 rad
    assert after2[1] <= 0.003 and late[1] <= 0.003
    lim = cfg.torque_limits
    assert np.all(res.u >= lim.lower_array) and np.all(res.u <= lim.upper_array)
    # Chattering index (total variation of the applied torque per second) at most twice
    # that of the inverse-dynamics torque along the reference, clipped to the limits
    # (computed from the plant model here only; the law never sees it).
    model = build_model(cfg)
    yd, yd_dot, yd_ddot = build_reference(cfg).evaluate(res.t)
    ideal = np.clip(model.inverse_dynamics(yd, yd_dot, yd_ddot, build_disturbance(cfg)(res.t)),
                    lim.lower_array, lim.upper_array)
    span = res.t[-1] - res.t[0]
    chat = np.abs(np.diff(res.u, axis=0)).sum(axis=0) / span
    chat_ideal = np.abs(np.diff(ideal, axis=0)).sum(axis=0) / span
    assert np.all(chat <= 2.0 * chat_ideal), (chat, chat_ideal)
    assert ctrl.stats.late == 0 and ctrl.stats.installed == ctrl.stats.requests >= 150


def test_it_acts_in_the_first_period(paper_run):
    # The first saturation episode (t ~ 1.7 - 2.3 s) is anticipated from the first
    # period's data: the plan already deviates from yd before t = 2 s, and the error over
    # 1.5 <= t < 2.5 s is well below the reactive law's.
    cfg, _, res = paper_run
    reactive = simulate(cfg.with_params({'law': 'proposed'}), duration=2.5)
    first = (res.t >= 1.0) & (res.t < 2.0)
    assert np.max(np.abs(res.diagnostics['plan_offset'][first, 0])) > 0.05
    assert np.any(res.diagnostics['anticipation_mode'][first, 0] == MODE_ACTIVE)
    assert _rmse(res, 1.5, 2.5)[0] < 0.6 * _rmse(reactive, 1.5, 2.5)[0]


def test_the_diagnostics_say_what_was_learned(paper_run):
    _, _, res = paper_run
    d = res.diagnostics
    assert set(d) == set(DIAGNOSTIC_SIGNALS)
    np.testing.assert_array_equal(d['error'], res.q - d['yd'])
    mode = d['anticipation_mode']
    assert np.all(mode[res.t < 0.5] == MODE_LEARNING)             # before any plan
    active = mode[:, 0] == MODE_ACTIVE
    assert active[res.t >= 4.0].mean() > 0.9
    assert np.all(np.isfinite(d['inertia_hat'][active, 0]))
    assert np.all(np.isfinite(d['model_error'][active, 0]))
    # The learned inertia of joint 1 is near M11 along the path (0.63 - 0.69 kg m^2),
    # not the TDE's Mbar = 0.25.
    assert 0.55 < np.median(d['inertia_hat'][res.t >= 4.0, 0]) < 0.75
    # tau_plan is what the plan expected; the applied torque follows it.
    later = res.t >= 4.0
    assert np.sqrt(np.nanmean((d['tau_plan'][later, 0] - res.u[later, 0]) ** 2)) < 1.0


def _first_plan_step(res):
    """Return the first sample at which a plan acts (its acceleration one sample earlier)."""
    off = np.any(res.diagnostics['plan_offset'] != 0.0, axis=1)
    return int(np.argmax(off)) - 1 if off.any() else res.t.size


def test_a_non_periodic_reference_is_anticipated():
    # Joint 2 at sqrt(2) pi rad/s: no period.  Until its first plan deviates the law is the
    # reactive one bit for bit; then the state-and-time model plans, joint 1 gains and no
    # joint loses more than 5 %.
    cfg = load_config(CONFIG).with_params({'reference.omega': [PI, math.sqrt(2.0) * PI]})
    res = simulate(cfg)
    ref = simulate(cfg.with_params({'law': 'proposed'}))
    k = _first_plan_step(res)
    assert 1000 < k < res.t.size
    np.testing.assert_array_equal(res.u[:k], ref.u[:k])
    assert np.any(res.diagnostics['anticipation_mode'][:, 0] == MODE_ACTIVE)
    assert _rmse(res, 2.0)[0] < 0.9 * _rmse(ref, 2.0)[0]
    for t0 in (0.0, 2.0):
        assert np.all(_rmse(res, t0) <= 1.05 * _rmse(ref, t0))


def test_a_step_reference_is_the_reactive_law_until_its_first_plan():
    cfg = load_config(CONFIG).with_params({
        'reference.type': 'step', 'reference.offset': [0.3, 0.6],
        'reference.step_height': [0.5, -0.5], 'reference.step_time': 1.0,
        'simulation.q0': [0.3, 0.6], 'simulation.duration': 6.0})
    res = simulate(cfg)
    ref = simulate(cfg.with_params({'law': 'proposed'}))
    k = _first_plan_step(res)
    assert k > 1500                               # after the step: its region was unknown
    np.testing.assert_array_equal(res.u[:k], ref.u[:k])
    assert np.all(res.diagnostics['anticipation_mode'][res.t < 0.5] == MODE_LEARNING)
    assert _rmse(res, 4.0)[0] < 0.5 * _rmse(ref, 4.0)[0]


def test_a_disturbance_not_periodic_with_the_reference_is_identified():
    # Reference at 1.2 pi rad/s (P = 5/3 s); the disturbance's periods (1, 2/3, 0.4 s) do not
    # divide P: today's Fourier model cannot carry it, the state-and-time model identifies
    # its frequencies, and the law anticipates (joint 1 at least 25 % below proposed over
    # t >= 2 s, no joint more than 5 % worse).
    cfg = load_config(CONFIG).with_params({'reference.omega': [1.2 * PI, 1.2 * PI]})
    res = simulate(cfg)
    ref = simulate(cfg.with_params({'law': 'proposed'}))
    mode = res.diagnostics['anticipation_mode'][res.t >= 2.0]
    assert np.mean(mode[:, 0] == MODE_ACTIVE) > 0.4
    assert _rmse(res, 2.0)[0] <= 0.75 * _rmse(ref, 2.0)[0]
    for t0 in (0.0, 2.0):
        assert np.all(_rmse(res, t0) <= 1.05 * _rmse(ref, t0))


def test_batch_equals_single_runs():
    base = load_config(CONFIG).with_params({'simulation.duration': 2.5})
    configs = [base,
               base.with_params({'plant.masses': [2.2, 0.8], 'disturbance.scale': 0.5}),
               base.with_params({'reference.omega': [PI, math.sqrt(2.0) * PI]})]
    batch = simulate_batch(configs)
    for b, cfg in enumerate(configs):
        single = simulate(cfg)
        np.testing.assert_allclose(batch.q[:, b], single.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.u[:, b], single.u, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(batch.diagnostics['anticipation_mode'][:, b],
                                      single.diagnostics['anticipation_mode'])


def test_changing_the_reference_forgets_what_was_learned():
    # A node may swap the reference at run time: the law drops what it learned (it
    # belongs to the old path), resizes its log for the new period, joins the new
    # reference from the plan in force and learns again.
    cfg = load_config(CONFIG)
    ctrl = build_controller(cfg)
    plant = Plant(build_model(cfg), cfg.torque_limits, build_disturbance(cfg),
                  cfg.control_period)
    L = cfg.control_period
    q, qd = np.array([0.55, 0.55]), np.zeros(2)
    ctrl.reset(0.0, q)
    applied = np.zeros(2)
    for k in range(6000):
        if k == 3000:
            assert ctrl.state.log_len > 0 and ctrl.state.plan is not None
            ctrl.reference = SinusoidReference((0.0, 0.0), (0.3, 0.4), (0.3, 0.4),
                                               (PI / 2, PI / 2))
            assert ctrl.periods == (4.0,)
            assert ctrl.state.log_len == 0 and ctrl.state.forget
            assert ctrl.state.log_t.size == ctrl._capacity > 3000 * L / 0.01
        res = ctrl.step(k * L, q, None, applied)
        q, qd = plant.step(k * L, q, qd, res.u)
        applied = res.u
    assert ctrl.state.log_len > 100 and not ctrl.state.forget
    assert np.all(np.isfinite(q)) and ctrl.stats.late == 0
    ctrl.reference = SinusoidReference((0.0, 0.0), (0.3, 0.3), (0.0, 0.0), (1.0, math.e))
    assert ctrl.periods == (None,)


def test_set_params_swaps_tracker_gains_and_planner_settings():
    cfg = load_config(CONFIG)
    ctrl = build_controller(cfg)
    ctrl.reset(0.0, [0.55, 0.55])
    new = cfg.with_params({'gains.k2': [30.0, 30.0], 'anticipation.horizon': 0.5})
    ctrl.set_params(law_params(new))
    np.testing.assert_array_equal(ctrl.tracker.params.k2, [30.0, 30.0])
    assert ctrl.params.planner.horizon == 0.5
    with pytest.raises(ValueError, match='expected AnticipatingParams'):
        ctrl.set_params(law_params(cfg.with_params({'law': 'proposed'})))
    with pytest.raises(ValueError, match='replan_period: expected more than install_delay'):
        build_controller(cfg.with_params({'anticipation.replan_period': 0.02}))


def test_config_and_gains():
    assert 'anticipating' in law_names()
    names = {s.name for s in param_table()}
    assert {'anticipation.grid', 'anticipation.deadband', 'anticipation.max_deviation',
            'anticipation.state_model', 'anticipation.max_frequencies',
            'anticipation.state_memory', 'anticipation.coarse_grid'} <= names
    cfg = load_config(CONFIG)
    assert cfg.law == 'anticipating' and cfg.control_period == 0.001
    assert cfg.simulation.duration == 10.0
    assert cfg.limits.effort_min == (-16.0, -16.0) and cfg.limits.effort_max == (15.0, 15.0)
    yd = build_reference(cfg).evaluate(np.arange(0.0, 2.0, 1e-3))[0]
    assert check_lemma1(build_model(cfg), cfg.gains.mbar, yd).satisfied
