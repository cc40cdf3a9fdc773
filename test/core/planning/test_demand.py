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
