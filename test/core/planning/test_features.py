"""The state features span the two-link arm's dynamics: exact recovery of its torques."""

import numpy as np

from tdectl_ros.core.model import TwoLinkArm
from tdectl_ros.core.planning.features import (feature_blocks, feature_count, inertia_rows,
                                               inertia_trig, state_features)


def _states(rng, k):
    q = rng.uniform(-1.2, 1.2, (k, 2))
    qd = rng.uniform(-3.0, 3.0, (k, 2))
    qdd = rng.uniform(-20.0, 20.0, (k, 2))
    return q, qd, qdd


def test_sizes_of_the_blocks():
    # gravity 1 + 2 (q1, q2) + 4 (q1 +- q2) = 9, inertia 2 x 3 (1, cos q2, sin q2), velocity
    # products 3 x 3, friction 2 x 2
    assert feature_blocks(2) == (9, 6, 9, 4)
    assert feature_count(2) == 28
    assert feature_count(3) == sum(feature_blocks(3))
    X = state_features(np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((4, 3)))
    assert X.shape == (4, feature_count(3))


def test_the_two_link_arm_is_in_the_span_and_its_inertia_follows():
    # Torques of the plant (rigid body, gravity, position friction as printed) regressed on
    # the features of random states: the coefficients reproduce the torque at new states
    # to rounding, and d torque / d qdd from them is the mass matrix.
    rng = np.random.default_rng(3)
    arm = TwoLinkArm(m1=2.3, m2=0.7, r1=0.41, r2=0.29, friction_coeff=0.05)
    q, qd, qdd = _states(rng, 400)
    tau = arm.inverse_dynamics(q, qd, qdd)
    X = state_features(q, qd, qdd)
    theta, *_ = np.linalg.lstsq(X, tau, rcond=None)
    q2, qd2, qdd2 = _states(rng, 50)
    np.testing.assert_allclose(state_features(q2, qd2, qdd2) @ theta,
                               arm.inverse_dynamics(q2, qd2, qdd2), atol=1e-9)
    M = arm.mass_matrix(q2)
    for j in range(2):
        for i in range(2):
            np.testing.assert_allclose(inertia_rows(q2, j) @ theta[:, i], M[:, i, j],
                                       atol=1e-9)


def test_inertia_rows_are_the_derivative_of_the_features():
    rng = np.random.default_rng(4)
    q, qd, qdd = _states(rng, 10)
    for j in range(2):
        bumped = qdd.copy()
        bumped[:, j] += 1.0
        np.testing.assert_allclose(state_features(q, qd, bumped) - state_features(q, qd, qdd),
                                   inertia_rows(q, j), atol=1e-12)
    T = inertia_trig(q)
    np.testing.assert_allclose(T, np.stack([np.ones(10), np.cos(q[:, 1]), np.sin(q[:, 1])], 1))


def test_features_do_not_depend_on_the_first_angle_in_the_inertia_block():
    # turning the whole arm about the first axis changes no kinetic-energy term
    rng = np.random.default_rng(5)
    q, qd, qdd = _states(rng, 6)
    shifted = q.copy()
    shifted[:, 0] += 0.7
    g, inert, vel, _ = feature_blocks(2)
    a = state_features(q, qd, qdd)[:, g:g + inert + vel]
    b = state_features(shifted, qd, qdd)[:, g:g + inert + vel]
    np.testing.assert_allclose(a, b, atol=1e-12)
