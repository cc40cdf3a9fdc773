"""
The bound solver against hand-checkable optima, and on the paper's case.

The double integrator ``m qdd = u`` (both joints decoupled, no gravity,
friction or disturbance) makes the bound a convex problem whose optimum can
be written down: with torques ``u_j`` constant on ``[a_j, b_j) = [j G, (j+1) G)``
and rest at ``t = 0``,

    q(t_k) = sum_j (u_j / m) [ (t_k - a_j)_+^2 - (t_k - b_j)_+^2 ] / 2 = (Phi u)_k,

RK4 integrates this exactly (a polynomial of degree 2 in t), and the cost is
``|Phi u - yd|^2``, a convex quadratic under box constraints: a torque
sequence that satisfies the KKT sign conditions is the global optimum.
"""

import gc
import math
from pathlib import Path
import shutil
import tempfile

import numpy as np
import pytest

from tdectl_ros.bound import BoundSolver, compute_bound, SolverOptions
from tdectl_ros.core import load_config
from tdectl_ros.core.errors import ConfigError

pytest.importorskip('casadi')

CONFIG = Path(__file__).resolve().parents[2] / 'config'


def _phi(t, grid, intervals, m):
    """``dq(t_k) / du_j`` of the double integrator at rest (module docstring)."""
    a = np.arange(intervals) * grid
    b = a + grid
    tk = t[:, None]
    return (np.maximum(tk - a, 0.0) ** 2 - np.maximum(tk - b, 0.0) ** 2) / (2.0 * m)


def _solve(cfg, model, **kwargs):
    return compute_bound(cfg, grid=0.1, **model, **kwargs)


def test_target_out_of_reach_means_full_torque_all_the_time(double_integrator, small_config):
    # yd = (1, -2) rad, from rest, T = 1 s, L = 10 ms (K = 100 samples), m = (1, 2) kg m^2,
    # limits a: [-1, 1], b: [-3, 2] N m.  Full torque towards the target gives
    # q_a = t^2 / 2 <= 0.5 < 1 and q_b = -0.75 t^2 >= -0.75 > -2: never reached.  q_k is
    # increasing in every u_j (dq_k/du_j >= 0), so no admissible sequence gets any sample
    # closer: u = (1, -3) throughout is the optimum.  Its cost, with c = (u/m) L^2 / 2 and
    # sums over k = 0..99 (S2 = sum k^2 = 328350, S4 = sum k^4 = 1950333330):
    #   sum_k (Y - c k^2)^2 = K Y^2 - 2 Y c S2 + c^2 S4
    #   a: c = 5e-5:    100 - 32.835 + 4.875833...   = 72.040833325  -> RMSE 0.84876872
    #   b: c = -7.5e-5: 400 - 98.505 + 10.970625...  = 312.465624981 -> RMSE 1.76766972
    cfg = small_config(**{'reference.type': 'constant', 'reference.offset': [1.0, -2.0],
                          'limits.effort_min': [-1.0, -3.0], 'limits.effort_max': [1.0, 2.0]})
    r = _solve(cfg, double_integrator((1.0, 2.0)))
    assert r.converged, r.status
    np.testing.assert_allclose(r.u_grid, np.tile([1.0, -3.0], (10, 1)), rtol=0, atol=1e-6)
    np.testing.assert_allclose(r.rmse['whole'], [0.8487687159939391, 1.7676697230570253],
                               rtol=1e-9)
    assert r.objective == pytest.approx(72.040833325 + 312.46562498125, rel=1e-9)
    assert r.samples == {'whole': 100, 'from_2s': 0, 'from_4s': 0}
    assert np.isnan(r.rmse['from_2s']).all() and np.isnan(r.rmse['from_4s']).all()
    np.testing.assert_allclose(r.on_limit_fraction, [1.0, 1.0])


def test_bang_bang_switch_where_the_hand_calculation_puts_it(double_integrator, small_config):
    # yd = +Y for t < ts, -Y after (Y = 100 rad, far beyond reach), T = 1 s.  For Y >> |q|
    # the cost |q - yd|^2 ~ const - 2 sum_k yd_k q_k is linear in u; with
    # q(t) = int_0^t (t - tau) u(tau) dtau / m the coefficient of u(tau) is, for tau < ts,
    #   c(tau) = int_tau^ts (t - tau) dt - int_ts^T (t - tau) dt = (ts - tau)^2 - (T - tau)^2 / 2,
    # zero at tau* = (sqrt(2) ts - T) / (sqrt(2) - 1); c < 0 for every tau > tau*.
    # ts = 0.795 s (between the samples 0.79 and 0.80) gives tau* = 0.30009 s: full upper
    # torque on the grid intervals [0, 0.3) s, full lower torque on [0.3, 1) s, whatever the
    # (asymmetric) limits and inertias.
    ts, T, G = 0.795, 1.0, 0.1
    tau_star = (math.sqrt(2.0) * ts - T) / (math.sqrt(2.0) - 1.0)
    assert tau_star == pytest.approx(0.30009, abs=1e-5)
    switch = int(round(tau_star / G))                       # 3 intervals up, 7 down
    lower, upper = np.array([-2.0, -1.0]), np.array([1.0, 3.0])
    m = np.array([1.0, 2.0])
    cfg = small_config(**{'reference.type': 'step', 'reference.offset': [100.0, 100.0],
                          'reference.step_height': [-200.0, -200.0], 'reference.step_time': ts,
                          'limits.effort_min': lower.tolist(),
                          'limits.effort_max': upper.tolist()})
    expected = np.where(np.arange(10)[:, None] < switch, upper, lower)   # (10, 2)
    # The same candidate checked exactly on the sampled problem: q = Phi u, the gradient
    # 2 Phi^T (Phi u - yd) is < 0 (push up) before the switch and > 0 after (KKT of the box).
    t = np.arange(100) * 0.01
    yd = np.where(t < ts, 100.0, -100.0)
    for j in range(2):
        phi = _phi(t, G, 10, m[j])
        grad = 2.0 * phi.T @ (phi @ expected[:, j] - yd)
        assert np.all(grad[:switch] < 0.0) and np.all(grad[switch:] > 0.0)
    r = _solve(cfg, double_integrator(m))
    assert r.converged, r.status
    np.testing.assert_allclose(r.u_grid, expected, rtol=0, atol=1e-6)
    # The verified trajectory is the exact one of the torques found (RK4 is exact here) ...
    q_found = np.stack([_phi(t, G, 10, m[j]) @ r.u_grid[:, j] for j in range(2)], axis=1)
    np.testing.assert_allclose(r.q, q_found, rtol=0, atol=1e-12)
    # ... and the cost is the hand candidate's.
    q_hand = np.stack([_phi(t, G, 10, m[j]) @ expected[:, j] for j in range(2)], axis=1)
    cost = np.sum((q_hand - yd[:, None]) ** 2)
    assert r.objective == pytest.approx(cost, rel=1e-9)
    assert np.sum(r.error ** 2) == pytest.approx(cost, rel=1e-9)


def test_verified_rmse_equals_the_optimisers(double_integrator, small_config):
    # A case with an interior (unsaturated) optimum as well: a sinusoid the limits can
    # almost follow.
    cfg = small_config(**{'reference.type': 'sinusoid', 'reference.offset': [0.0, 0.0],
                          'reference.sin_amplitude': [0.3, 0.2],
                          'reference.cos_amplitude': [0.0, 0.1],
                          'reference.omega': [6.0, 4.0], 'limits.effort_min': [-8.0, -3.0],
                          'limits.effort_max': [8.0, 3.0], 'simulation.duration': 2.0})
    r = _solve(cfg, double_integrator((1.0, 1.5)))
    assert r.converged
    np.testing.assert_allclose(r.rmse['whole'], r.optimiser_rmse, rtol=1e-8)
    assert r.objective == pytest.approx(np.sum(r.error ** 2), rel=1e-8)
    assert np.all(r.u >= r.limits.lower_array) and np.all(r.u <= r.limits.upper_array)
    assert 0.0 < r.on_limit_fraction[0] < 1.0
    assert r.verification_gap < 1e-9


def test_a_built_solver_serves_other_numbers_of_the_same_structure(double_integrator,
                                                                   small_config):
    cfg1 = small_config(**{'reference.type': 'constant', 'reference.offset': [0.5, -0.5],
                           'limits.effort_min': [-1.0, -1.0], 'limits.effort_max': [1.0, 1.0]})
    cfg2 = cfg1.with_params({'limits.effort_max': [2.0, 0.5], 'reference.offset': [0.2, 0.1]})
    m = (1.0, 2.0)
    kw = double_integrator(m)
    solver = BoundSolver.for_config(cfg1, grid=0.1, **kw)
    first = compute_bound(cfg1, solver=solver, **kw)
    reused = compute_bound(cfg2, solver=solver, **kw)
    fresh = compute_bound(cfg2, grid=0.1, **kw)
    assert reused.status.build_time == 0.0 and fresh.status.build_time > 0.0
    np.testing.assert_allclose(reused.u_grid, fresh.u_grid, rtol=0, atol=1e-9)
    assert not np.allclose(first.u_grid, reused.u_grid)
    warm = compute_bound(cfg2, solver=solver, initial=reused, **kw)
    # From another start IPOPT stops at another point within its tolerance: torques that
    # hug a limit differ by ~1e-5 N m, the objective by less than IPOPT's tol (1e-8).
    assert warm.objective == pytest.approx(fresh.objective, rel=1e-8)
    np.testing.assert_allclose(warm.u_grid, fresh.u_grid, rtol=0, atol=1e-4)
    with pytest.raises(ConfigError, match='solver was built for 0.1 s, got 0.2 s'):
        compute_bound(cfg2, solver=solver, grid=0.2, **kw)
    with pytest.raises(ConfigError, match=r"built for \('double_integrator',\), the "
                                          r"configuration has \('two_link'"):
        compute_bound(cfg2, solver=solver)     # the two-link arm of cfg2.plant


@pytest.mark.parametrize('grid, duration, message', [
    (0.015, None, r'grid: expected a whole multiple of the control period L = 0.01 s, got '
                  r'0.015 s \(= 1.5 L\)'),
    (0.0, None, 'grid: expected a finite value > 0'),
    (0.3, None, 'duration: expected a whole multiple of the grid 0.3 s, got 1 s'),
    (0.01, 0.02, 'at least 3 control periods'),
])
def test_bad_grid_or_duration_is_refused(grid, duration, message, small_config):
    cfg = small_config()
    with pytest.raises(ConfigError, match=message):
        compute_bound(cfg, grid=grid, duration=duration)


def test_options_are_validated():
    with pytest.raises(ConfigError, match='hessian: expected exact or limited-memory'):
        SolverOptions(hessian='bfgs')
    with pytest.raises(ConfigError, match='tol: expected a finite value > 0'):
        SolverOptions(tol=0.0)


def test_paper_case_short_solve():
    # 1 s of config/paper_case1.yaml (L = 0.1 ms: 100 RK4 steps per 10 ms interval).
    cfg = load_config(CONFIG / 'paper_case1.yaml')
    r = compute_bound(cfg, duration=1.0)
    assert r.converged, r.status
    assert r.t.size == 10000 and r.u_grid.shape == (100, 2)
    assert np.all(r.u >= -16.0) and np.all(r.u <= 15.0)
    # The optimiser's integration (CasADi) and the core Plant agree.
    np.testing.assert_allclose(r.rmse['whole'], r.optimiser_rmse, rtol=1e-6)
    assert r.verification_gap < 1e-6
    assert np.isnan(r.rmse['from_2s']).all()
    # The error starts at q0 - yd(0) = (0.15, -0.05) rad and the bound brings it down.
    assert np.abs(r.error[-1000:]).max() < np.abs(r.error[0]).max()


def test_omni_short_solve():
    # The Phantom Omni of config/omni_experiment.yaml (C from automatic differentiation).
    cfg = load_config(CONFIG / 'omni_experiment.yaml')
    r = compute_bound(cfg, duration=0.3)
    assert r.converged, r.status
    assert r.joints == ('waist', 'elbow')
    assert np.all(r.u >= cfg.torque_limits.lower_array)
    assert np.all(r.u <= cfg.torque_limits.upper_array)
    np.testing.assert_allclose(r.rmse['whole'], r.optimiser_rmse, rtol=1e-6)


@pytest.mark.slow
def test_paper_case_known_value():
    # ANTICIPATION.md: RMSE over t >= 2 s at a 10 ms grid is 0.0245 / 0.0062 rad (3 %).
    cfg = load_config(CONFIG / 'paper_case1.yaml')
    r = compute_bound(cfg, grid=0.01)
    assert r.converged, r.status
    np.testing.assert_allclose(r.rmse['from_2s'], [0.0245, 0.0062], rtol=0.03)
    # Over 10 s the open-loop replay amplifies the shooting defects (<= 1e-12) and the
    # rounding differences of the two integrations to ~1e-5 rad (measured: 6e-5 at the
    # nodes).  |RMSE(a) - RMSE(b)| <= max |a - b|, so 1e-4 rad bounds the RMSE difference.
    assert r.verification_gap < 1e-4
    np.testing.assert_allclose(r.rmse['whole'], r.optimiser_rmse, rtol=0, atol=1e-4)


@pytest.mark.skipif(shutil.which('gcc') is None, reason='jit needs a C compiler (gcc)')
def test_jit_gives_the_same_bound_and_leaves_no_files(double_integrator, small_config,
                                                      tmp_path, monkeypatch):
    work, temp = tmp_path / 'work', tmp_path / 'temp'
    work.mkdir()
    temp.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setattr(tempfile, 'tempdir', str(temp))
    cfg = small_config(**{'control_period': 0.001, 'simulation.duration': 0.1,
                          'reference.type': 'constant', 'reference.offset': [0.01, -0.02]})
    plain = compute_bound(cfg, grid=0.002, **double_integrator((1.0, 2.0)))
    solver = BoundSolver.for_config(cfg, grid=0.002, options=SolverOptions(jit=True),
                                    **double_integrator((1.0, 2.0)))
    assert [p.name[:17] for p in temp.iterdir()] == ['tdectl_bound_jit_']   # in use
    jit = compute_bound(cfg, solver=solver, **double_integrator((1.0, 2.0)))
    assert jit.converged
    np.testing.assert_allclose(jit.u_grid, plain.u_grid, rtol=0, atol=1e-9)
    del solver
    gc.collect()
    assert list(work.iterdir()) == [] and list(temp.iterdir()) == []
