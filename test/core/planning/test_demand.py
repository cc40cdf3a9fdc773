"""The learned demand model: exact recovery of a synthetic plant, and its credibility measure."""

import math

import numpy as np

from tdectl_ros.core.planning.demand import fit_demand, fourier_basis, predict_demand

P = 2.0
W = 2.0 * math.pi / P
M_TRUE = np.array([[0.65, 0.15], [0.15, 0.08]])


def _lumped(t):
    """Return a periodic lumped term, harmonics 0..3 (joint 1) and 0..2 (joint 2), N m."""
    return np.stack([8.0 + 5.0 * np.sin(W * t) + 7.0 * np.cos(2 * W * t) - 3.0 * np.sin(3 * W * t),
                     2.0 - 6.0 * np.cos(W * t) + 1.5 * np.sin(2 * W * t)], axis=1)


def _acc(t):
    """Return accelerations with content outside the harmonics of P (a start-up transient)."""
    return np.stack([-W * W * 0.57 * np.sin(W * t + 0.8) + 6.0 * np.exp(-20.0 * t),
                     -W * W * 0.85 * np.sin(W * t + 0.8) - 4.0 * np.exp(-15.0 * t)], axis=1)


def _fit(t, u, acc, **kw):
    return fit_demand(t, u, acc, P, max_harmonics=kw.pop('max_harmonics', 6), lead=0.3,
                      inertia_prior=np.diag([0.25, 0.035]), inertia_weight=0.0, **kw)


def test_fourier_basis_columns():
    t = np.array([0.0, 0.5])
    b = fourier_basis(t, 2.0, 2)
    # w = pi: at t = 0.5, cos(pi/2) = 0, sin(pi/2) = 1, cos(pi) = -1, sin(pi) = 0
    np.testing.assert_allclose(b, [[1, 1, 0, 1, 0], [1, 0, 1, -1, 0]], atol=1e-15)


def test_a_synthetic_plant_is_recovered_exactly():
    t = np.arange(0.005, 3.0, 0.01)
    acc = _acc(t)
    u = acc @ M_TRUE.T + _lumped(t)
    model = _fit(t, u, acc)
    np.testing.assert_allclose(model.inertia, M_TRUE, atol=1e-6)
    assert model.harmonics[0] >= 3 and model.harmonics[1] >= 2
    assert np.all(model.validation_rms < 1e-6)
    # The demand along a reference is M yd_ddot + lumped term, also at unseen times.
    tf = np.linspace(3.0, 5.0, 41)
    ydd = np.stack([np.cos(W * tf), np.sin(W * tf)], axis=1)
    np.testing.assert_allclose(predict_demand(model, tf, ydd), ydd @ M_TRUE.T + _lumped(tf),
                               atol=1e-5)


def test_a_lumped_term_that_does_not_repeat_with_the_period_shows_in_validation():
    # 3 sin(2 t) has period pi s, not a divisor of P = 2 s: over 4 s of data the periodic
    # model cannot carry it and the forward-validation error is of its size.
    t = np.arange(0.005, 4.0, 0.01)
    acc = _acc(t)
    periodic = acc @ M_TRUE.T + _lumped(t)
    extra = np.stack([3.0 * np.sin(2.0 * t), np.zeros_like(t)], axis=1)
    clean = _fit(t, periodic, acc)
    dirty = _fit(t, periodic + extra, acc)
    assert clean.validation_rms[0] < 1e-6
    assert dirty.validation_rms[0] > 0.5
    assert dirty.validation_rms[1] < 1e-6          # joint 2 is unaffected


def test_too_little_data_gives_no_model():
    t = np.arange(0.005, 0.35, 0.01)        # 35 cells, 5 of them before the validation split
    acc = _acc(t)
    model = _fit(t, acc @ M_TRUE.T + _lumped(t), acc)
    assert np.all(model.harmonics == -1) and np.all(np.isinf(model.validation_rms))
    assert np.all(np.isnan(predict_demand(model, t, acc)))


def test_the_inertia_prior_decides_only_unexcited_directions():
    # Tracking a periodic path exactly: the accelerations are themselves periodic, the
    # inertia is not identifiable from the data, and the prior (weight > 0) is returned.
    t = np.arange(0.005, 4.0, 0.01)
    acc = np.stack([np.sin(W * t), np.cos(2 * W * t)], axis=1)
    u = acc @ M_TRUE.T + _lumped(t)
    prior = np.array([[0.6, 0.0], [0.0, 0.1]])
    model = fit_demand(t, u, acc, P, max_harmonics=4, lead=0.3, inertia_prior=prior,
                       inertia_weight=1e-3)
    np.testing.assert_allclose(model.inertia, prior, atol=1e-6)
    # ... while the demand along the path is still right (the Fourier part absorbs it).
    np.testing.assert_allclose(predict_demand(model, t, acc), u, atol=1e-6)


# --------------------------------------------------------------------------- state and time

def _path(t, shift=0.0, scale=1.0):
    """Return a two-frequency path per joint and its analytic derivatives."""
    amp = scale * np.array([[0.5, 0.2], [0.6, 0.15]])
    w = np.array([[3.1, 4.7], [3.7, 5.9]])
    ph = np.array([[0.0, 1.0], [0.5, 0.0]]) + shift
    arg = w[None] * t[:, None, None] + ph[None]
    q = np.sum(amp * np.sin(arg), axis=2)
    qd = np.sum(amp * w * np.cos(arg), axis=2)
    qdd = -np.sum(amp * w * w * np.sin(arg), axis=2)
    return q, qd, qdd


def _arm_data(duration, disturbance, rng, noise=0.0):
    """Cells of an arm moving along a two-frequency path, torque = dynamics - disturbance."""
    from tdectl_ros.core.model import TwoLinkArm
    arm = TwoLinkArm()
    t = np.arange(0.005, duration, 0.01)
    q, qd, qdd = _path(t)
    u = arm.inverse_dynamics(q, qd, qdd) - disturbance(t)
    return arm, t, q, qd, qdd, u + noise * rng.normal(size=u.shape)


def _sec6(t):
    t = np.asarray(t, dtype=float)
    return np.stack([3.0 * np.sin(2.0 * t + 0.785)] * 2, axis=-1)


def test_the_state_and_time_model_separates_the_arm_from_a_disturbance():
    from tdectl_ros.core.planning.demand import (fit_state_demand, predict_state,
                                                 state_inertias, state_rows)
    rng = np.random.default_rng(8)
    arm, t, q, qd, qdd, u = _arm_data(8.0, _sec6, rng, noise=0.02)
    model = fit_state_demand(t, q, qd, qdd, u, base='state', period=None, harmonics=0,
                             max_frequencies=2, max_frequency=20.0, lead=0.3, ridge=1e-6)
    assert model is not None
    assert min(abs(w - 2.0) for w in model.frequencies) < 2e-3
    assert np.all(model.validation_rms < 0.1)
    # a path through the visited region, 1 s after the data: the arm from the state part,
    # the disturbance extrapolated in time
    tf = np.arange(8.0, 9.0, 0.01)
    qf, qdf, qddf = _path(tf, shift=0.3, scale=0.8)
    truth = arm.inverse_dynamics(qf, qdf, qddf) - _sec6(tf)
    rows = state_rows(model, tf, qf, qdf, qddf)
    for i in range(2):
        err = predict_state(model, i, rows) - truth[:, i]
        assert np.sqrt(np.mean(err * err)) < 0.15, i
    np.testing.assert_allclose(state_inertias(model, qf),
                               np.stack([arm.mass_matrix(qf)[:, 0, 0],
                                         arm.mass_matrix(qf)[:, 1, 1]], 1), rtol=0.05)


def test_without_a_time_model_the_disturbance_shows_in_validation():
    from tdectl_ros.core.planning.demand import fit_state_demand
    rng = np.random.default_rng(9)
    _, t, q, qd, qdd, u = _arm_data(6.0, _sec6, rng)
    with_time = fit_state_demand(t, q, qd, qdd, u, base='state', period=None, harmonics=0,
                                 max_frequencies=1, max_frequency=20.0, lead=0.3, ridge=1e-6)
    without = fit_state_demand(t, q, qd, qdd, u, base='state', period=None, harmonics=0,
                               max_frequencies=0, max_frequency=20.0, lead=0.3, ridge=1e-6)
    assert np.all(with_time.validation_rms < 0.05)
    assert np.all(without.validation_rms > 5.0 * with_time.validation_rms)
    assert without.frequencies == ()


def test_given_frequencies_are_used_and_too_few_data_give_no_model():
    from tdectl_ros.core.planning.demand import fit_state_demand
    rng = np.random.default_rng(10)
    _, t, q, qd, qdd, u = _arm_data(4.0, _sec6, rng)
    model = fit_state_demand(t, q, qd, qdd, u, base='acc', period=None, harmonics=0,
                             max_frequencies=2, max_frequency=20.0, lead=0.3, ridge=1e-6,
                             frequencies=(2.0, 7.0, 9.0))
    assert model.frequencies == (2.0, 7.0) and model.base == 'acc'
    assert fit_state_demand(t[:20], q[:20], qd[:20], qdd[:20], u[:20], base='state',
                            period=None, harmonics=0, max_frequencies=1, max_frequency=20.0,
                            lead=0.3, ridge=1e-6) is None
