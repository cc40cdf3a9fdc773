"""Control laws: hand calculations, analytic closed loops, limits, windup, stiffness."""

import dataclasses
import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from tdectl_ros.core import build_controller, Config, simulate, simulate_batch, TorqueLimits
from tdectl_ros.core.errors import ShapeError
from tdectl_ros.core.laws import law_names, law_params
from tdectl_ros.wire import DIAGNOSTIC_SIGNALS

LAWS = law_names()

PI = math.pi


def test_first_step_of_the_proposed_law_by_hand(recommended):
    # Reset at t = 0 with q = 0.55, qd = 0, u_prev = 0: x2 = 0, acc = 0, z = 0, D_hat = 0,
    # lambda = 0, theta = 0.01.  Paper trajectory at t = 0: yd = (0.4, 0.6),
    # yd_dot = (0.4 pi, 0.6 pi), yd_ddot = -(0.4, 0.6) pi^2.  K1 = 2, K2 = 20,
    # Mbar = (0.25, 0.035).
    # Joint 1: e1 = 0.15;  alpha = -2 (0.15) + 0.4 pi = 0.956637;  e2 = -0.956637
    #          alpha_dot = -0.4 pi^2 + 2 (0.4 pi) = -1.434568
    #          tau = 0.25 (20 (0.956637) - 0.15 - 1.434568) = 0.25 (17.548172) = 4.387043
    # Joint 2: e1 = -0.05; alpha = 0.1 + 0.6 pi = 1.984956; e2 = -1.984956
    #          alpha_dot = -0.6 pi^2 + 1.2 pi = -2.151852
    #          tau = 0.035 (39.699112 + 0.05 - 2.151852) = 0.035 (37.597260) = 1.315904
    ctrl = build_controller(recommended)
    ctrl.reset(0.0, [0.55, 0.55])
    res = ctrl.step(0.0, [0.55, 0.55])
    np.testing.assert_allclose(res.tau_cmd, [4.387043, 1.315904], atol=2e-6)
    np.testing.assert_array_equal(res.u, res.tau_cmd)           # inside [-16, 15]
    np.testing.assert_allclose(res.diagnostics['e2'], [-0.956637, -1.984956], atol=1e-6)
    assert set(res.diagnostics) == set(DIAGNOSTIC_SIGNALS)


def test_saturated_step_updates_the_auxiliary_system_exactly(recommended):
    # Same first step with limits [-1, 1]: u = (1, 1), dtau = u - tau = (-3.387043, -0.315904).
    # lambda2' = (1 - exp(-a L)) / a * dtau / Mbar with a = p2 / Mbar + |Mbar^-1|^2 |dtau|^2,
    # |Mbar^-1|^2 = (1 / 0.035)^2.  lambda1' = (1 - exp(-p1 L)) / p1 * lambda2 = 0 (lambda2 = 0).
    cfg = recommended.with_params({'limits.effort_min': [-1.0, -1.0],
                                   'limits.effort_max': [1.0, 1.0]})
    ctrl = build_controller(cfg)
    ctrl.reset(0.0, [0.55, 0.55])
    res = ctrl.step(0.0, [0.55, 0.55])
    tau = np.array([4.387043, 1.315904])
    dtau = 1.0 - tau
    a = np.array([260 / 0.25, 260 / 0.035]) + (1 / 0.035) ** 2 * np.sum(dtau ** 2)
    expected = (1 - np.exp(-a * 1e-3)) / a * dtau / np.array([0.25, 0.035])
    np.testing.assert_array_equal(res.u, [1.0, 1.0])
    state = ctrl.snapshot()
    np.testing.assert_allclose(state['lam2'], expected, rtol=1e-5)
    np.testing.assert_array_equal(state['lam1'], 0.0)
    np.testing.assert_array_equal(state['uprev'], [1.0, 1.0])    # the applied torque


def _linear_case(plant_cls, law, period, **params):
    cfg = Config().with_params({
        'law': law, 'control_period': period, 'reference.type': 'constant',
        'reference.offset': [0.0, 0.0], 'disturbance.type': 'none',
        'simulation.q0': [0.1, -0.05], 'simulation.duration': 1.5,
        'limits.effort_min': [-1e6, -1e6], 'limits.effort_max': [1e6, 1e6],
        'gains.mbar': [0.3, 0.05], **params})
    return simulate(cfg, model=plant_cls([0.3, 0.05]))


def test_tdc_on_a_linear_plant_follows_the_analytic_error_dynamics(linear_plant):
    # Mbar = M: the TDE is exact up to one sample, so e'' + Kd e' + Kp e = 0.  With
    # Kp = 100, Kd = 20 (double pole at -10) and e(0) = e0, e'(0) = 0:
    #   e(t) = e0 (1 + 10 t) exp(-10 t).
    errs = []
    for period in (1e-3, 1e-4):
        r = _linear_case(linear_plant, 'tdc', period,
                         **{'gains.kp': [100.0, 100.0], 'gains.kd': [20.0, 20.0]})
        analytic = np.outer((1 + 10 * r.t) * np.exp(-10 * r.t), [0.1, -0.05])
        errs.append(np.max(np.abs(r.error - analytic)))
    assert errs[1] < 2e-4            # 0.2 % of the initial error at L = 0.1 ms
    assert errs[0] / errs[1] > 5     # and the discrepancy is O(L)


def test_proposed_on_a_linear_plant_follows_the_backstepping_error_dynamics(linear_plant):
    # Without saturation lambda = 0 and, with D_hat ~ D, the law gives
    #   [e1; e2]' = [[-K1, 1], [-1, -K2]] [e1; e2],  e1 = q - yd,  e2(0) = K1 e1(0).
    k1, k2 = 2.0, 20.0
    r = _linear_case(linear_plant, 'proposed', 1e-4,
                     **{'gains.k1': [k1, k1], 'gains.k2': [k2, k2]})
    a = np.array([[-k1, 1.0], [-1.0, -k2]])
    w, v = np.linalg.eig(a)
    for j, e0 in enumerate((0.1, -0.05)):
        x0 = np.array([e0, k1 * e0])
        coeff = np.linalg.solve(v, x0)
        e1 = np.real((v[0] * coeff) @ np.exp(np.outer(w, r.t)))
        assert np.max(np.abs(r.error[:, j] - e1)) < 2e-3 * abs(e0)
    assert np.all(r.saturated == 0)


@pytest.mark.parametrize('law', LAWS)
@settings(max_examples=25, deadline=None, derandomize=True)
@given(data=st.data())
def test_applied_torque_never_leaves_the_limits(law, data):
    lo = np.array(data.draw(st.lists(st.floats(-50, -0.01), min_size=2, max_size=2)))
    hi = np.array(data.draw(st.lists(st.floats(0.01, 50), min_size=2, max_size=2)))
    gain = data.draw(st.floats(0.6, 1e4))
    cfg = Config().with_params({'law': law, 'limits.effort_min': lo.tolist(),
                                'limits.effort_max': hi.tolist()})
    ctrl = build_controller(cfg)
    # Gains beyond what the parameter table accepts (K L < 1): the clip must hold
    # whatever parameters reach the law.
    tracked = ctrl.params.tracker if law == 'anticipating' else ctrl.params
    big = {name: np.full(2, gain) for name in ('k2', 'kp', 'j')
           if hasattr(tracked, name)}
    tracked = dataclasses.replace(tracked, **big)
    ctrl.set_params(dataclasses.replace(ctrl.params, tracker=tracked)
                    if law == 'anticipating' else tracked)
    q = np.array(data.draw(st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=2)))
    ctrl.reset(0.0, q)
    for k in range(20):
        q = np.array(data.draw(st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=2)))
        res = ctrl.step(k * 1e-3, q)
        assert np.all(res.u >= lo) and np.all(res.u <= hi), (res.tau_cmd, res.u)
        assert np.all(np.isfinite(res.u))


def test_storing_the_commanded_torque_winds_up():
    # Limits of +-5 N m cannot hold the arm level (G1(0, 0) = 13.2 N m).  With the applied
    # torque in the delay line, TDE's own anti-windup keeps the command near the limit
    # plus the feedback; storing the command adds the unmet demand every period.
    cfg = Config().with_params({'law': 'tdc', 'reference.type': 'constant',
                                'limits.effort_min': [-5.0, -5.0],
                                'limits.effort_max': [5.0, 5.0], 'disturbance.type': 'none',
                                'simulation.q0': [0.0, 0.0], 'simulation.duration': 5.0})
    applied = simulate(cfg)
    commanded = simulate(cfg.with_params({'options.u_prev': 'commanded'}))
    peak_applied = np.max(np.abs(applied.tau_cmd[-1000:]))
    peak_commanded = np.max(np.abs(commanded.tau_cmd[-1000:]))
    assert peak_applied < 100.0
    assert peak_commanded > 100 * peak_applied
    # the command keeps growing: larger in the last second than in the second before
    late, earlier = commanded.tau_cmd[-1000:], commanded.tau_cmd[-2000:-1000]
    assert np.max(np.abs(late)) > np.max(np.abs(earlier))


@pytest.mark.filterwarnings('ignore::RuntimeWarning')
def test_explicit_euler_diverges_where_the_exact_step_stays_bounded(case1):
    # lambda2' = -a lambda2 + ...: a L = 1.04 + 0.4 |dtau|^2 > 2 once |dtau| > 1.5 N m.
    cfg = case1.with_params({'control_period': 1e-3})
    exact = simulate(cfg, duration=3.0)
    euler = simulate(cfg.with_params({'options.integration': 'euler'}), duration=3.0)
    lam_euler = np.abs(euler.diagnostics['lambda2'])
    assert not np.all(np.isfinite(lam_euler)) or np.nanmax(lam_euler) > 1e6
    assert np.nanmax(np.abs(euler.error)) > 10.0                       # the arm spins away
    assert np.all(np.isfinite(exact.diagnostics['lambda2']))
    assert np.max(np.abs(exact.diagnostics['lambda2'])) < 1.0
    assert np.max(np.abs(exact.error)) < 1.5


def test_step_validates_its_inputs(recommended):
    ctrl = build_controller(recommended)
    with pytest.raises(RuntimeError, match='before reset'):
        ctrl.step(0.0, [0.0, 0.0])
    ctrl.reset(0.0, [0.0, 0.0])
    before = ctrl.snapshot()
    with pytest.raises(ShapeError, match=r'q: expected shape \(2,\), got \(3,\)'):
        ctrl.step(0.0, [0.0, 0.0, 0.0])
    with pytest.raises(ShapeError, match='q: expected finite values'):
        ctrl.step(0.0, [0.0, float('nan')])
    after = ctrl.snapshot()
    np.testing.assert_array_equal(before['q1'], after['q1'])     # nothing was fed in


def test_reset_with_the_current_torque_is_bumpless(recommended):
    ctrl = build_controller(recommended)
    ctrl.reset(0.0, [0.55, 0.55])
    for k in range(200):
        res = ctrl.step(k * 1e-3, [0.55 + 1e-4 * k, 0.55])
    last = res.u
    ctrl.reset(0.2, [0.55 + 0.02, 0.55], u_prev=last)
    nxt = ctrl.step(0.2, [0.55 + 0.02, 0.55])
    # The TDE starts from the held torque: the first command differs from it only by
    # the feedback term, not by the whole torque.
    cold = build_controller(recommended)
    cold.reset(0.2, [0.55 + 0.02, 0.55])
    cold_res = cold.step(0.2, [0.55 + 0.02, 0.55])
    cold_u, cold_tau = cold_res.u, cold_res.tau_cmd
    assert np.max(np.abs(nxt.u - last)) < np.max(np.abs(cold_u - last))
    # u_prev enters Eq. (44) additively: the warm command is the cold one plus u_prev.
    np.testing.assert_allclose(nxt.tau_cmd - cold_tau, last, atol=1e-12)


def test_set_params_swaps_gains_and_keeps_the_state(recommended):
    ctrl = build_controller(recommended)
    ctrl.reset(0.0, [0.5, 0.5])
    ctrl.step(0.0, [0.5, 0.5])
    state = ctrl.snapshot()
    ctrl.set_params(law_params(recommended.with_params({'gains.k2': [30.0, 30.0]})))
    np.testing.assert_array_equal(ctrl.snapshot()['q1'], state['q1'])
    np.testing.assert_array_equal(ctrl.params.k2, [30.0, 30.0])
    with pytest.raises(ValueError, match='expected BacksteppingParams'):
        ctrl.set_params(law_params(recommended.with_params({'law': 'tdc'})))


def test_batch_equals_single_runs(recommended):
    configs = [recommended.with_params({'gains.k2': [k, k], 'gains.j': [j, j],
                                        'simulation.q0': [q0, 0.5]})
               for k, j, q0 in ((20.0, 50.0, 0.55), (10.0, 100.0, 0.4), (30.0, 25.0, 0.6))]
    configs.append(recommended.with_params({'plant.masses': [2.2, 0.8],
                                            'disturbance.type': 'none'}))
    batch = simulate_batch(configs, duration=1.0)
    assert batch.q.shape == (1000, 4, 2)
    for b, cfg in enumerate(configs):
        single = simulate(cfg, duration=1.0)
        np.testing.assert_allclose(batch.q[:, b], single.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.u[:, b], single.u, rtol=0, atol=1e-9)


def test_batch_rejects_mixed_laws(recommended):
    with pytest.raises(ValueError, match='law: must be equal across a batch'):
        simulate_batch([recommended, recommended.with_params({'law': 'tdc'})], duration=0.01)


def test_every_law_tracks_a_small_reference():
    cfg = Config().with_params({'disturbance.type': 'none', 'simulation.duration': 3.0,
                                'reference.sin_amplitude': [0.1, 0.1],
                                'reference.cos_amplitude': [0.1, 0.1],
                                'simulation.q0': [0.1, 0.1],
                                'options.gravity_compensation': True})
    for law in LAWS:
        r = simulate(cfg.with_params({'law': law}))
        m = r.metrics()
        # Only the start-up transient may saturate (the TDE starts from u_prev = 0 while
        # gravity needs ~13 N m).
        assert not r.saturated[r.t > 0.2].any(), law
        assert np.all(m.rmse_settled < 0.02), (law, m.rmse_settled)


def test_limits_object_matches_config(recommended):
    assert build_controller(recommended).limits == TorqueLimits((-16.0, -16.0), (15.0, 15.0))


def test_acceleration_filter_is_applied_to_u_prev_identically(recommended):
    # First-order low-pass, a = 1 - exp(-2 pi fc L).  With the same filter on acc and
    # u_prev, the TDE term u_f - Mbar acc_f stays the filtered version of u_prev - Mbar acc.
    fc, L = 50.0, 1e-3
    a = 1 - math.exp(-2 * PI * fc * L)
    cfg = recommended.with_params({'options.accel_filter_hz': fc, 'law': 'tdc'})
    ctrl = build_controller(cfg)
    ctrl.reset(0.0, [0.5, 0.5], u_prev=[2.0, 1.0])
    # The first step is at the reset's measurement: acc = 0, u_f = u_prev = (2, 1).
    u0 = ctrl.step(0.0, [0.5, 0.5]).u
    np.testing.assert_allclose(ctrl.snapshot()['uf'], [2.0, 1.0], rtol=1e-12)
    q1 = np.array([0.5 + 1e-4, 0.5 - 2e-4])        # acc = (q1 - 2 q0 + q0) / L^2 = dq / L^2
    ctrl.step(L, q1)
    s = ctrl.snapshot()
    np.testing.assert_allclose(s['accf'], a * (q1 - 0.5) / L ** 2, rtol=1e-9)
    # u_prev of this step is the torque applied after the first one: u_f moves towards it
    np.testing.assert_allclose(s['uf'], [2.0, 1.0] + a * (u0 - [2.0, 1.0]), rtol=1e-12)


@pytest.mark.parametrize('kwargs, match', [
    ({'mbar': [0.1, -1.0]}, r'gains.mbar: expected finite values > 0, got \[0.1, -1.0\]'),
    ({'j': [float('nan'), 1.0]}, r'gains.j: expected finite values >= 0'),
    ({'accel_filter_hz': -1.0}, r'options.accel_filter_hz: expected finite values >= 0'),
    ({'mu': 1.0}, r'gains.mu: expected 0 < mu < 1'),
    ({'compensation': 'both'}, r"options.compensation: expected one of \['derived'"),
])
def test_law_parameters_are_validated_on_their_own(kwargs, match):
    from tdectl_ros.core.laws.backstepping import BacksteppingParams
    base = {'mbar': [0.25, 0.035], 'k1': 2.0, 'k2': 20.0, 'p1': 2.0, 'p2': 260.0, 'j': 50.0}
    with pytest.raises(ValueError, match=match):
        BacksteppingParams(**{**base, **kwargs})
