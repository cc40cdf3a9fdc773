"""Phantom Omni model: conventions, kinematics, force mapping and dynamics properties."""

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from tdectl_ros.core import check_lemma1, load_config, workspace_grid
from tdectl_ros.core.errors import ConfigError
from tdectl_ros.core.omni import (force_from_joint_torque, forward_kinematics, jacobian,
                                  joint_to_raw_angles, joint_torque_from_force,
                                  joint_torque_from_raw_torque, omni_model_from_config,
                                  PhantomOmni, raw_to_joint_angles, raw_torque_from_joint_torque)

LOWER = np.array([-0.98, 0.0, -0.81])   # omni_common URDF joint ranges, rad
UPPER = np.array([0.98, 1.75, 1.25])

angles = st.tuples(*[st.floats(lo, hi) for lo, hi in zip(LOWER, UPPER)])
torques = st.tuples(*[st.floats(-0.3, 0.3)] * 3)


def _grid3(points=9):
    return workspace_grid(LOWER, UPPER, points)


def test_jacobian_matches_finite_differences_of_forward_kinematics():
    q = _grid3(5)
    h = 1e-6
    fd = np.stack([(forward_kinematics(q + h * e) - forward_kinematics(q - h * e)) / (2 * h)
                   for e in np.eye(3)], -1)
    np.testing.assert_allclose(jacobian(q), fd, atol=1e-9)


def test_home_pose_hand_calculation():
    # q = 0: upper arm horizontal towards the user (+z), lower arm hanging down:
    # p = (0, -l2, l1) with l1 = l2 = 0.13335 m.
    np.testing.assert_allclose(forward_kinematics(np.zeros(3)), [0.0, -0.13335, 0.13335],
                               atol=1e-15)


@settings(derandomize=True, max_examples=200, deadline=None)
@given(angles, torques)
def test_jt_f_reproduces_tau_away_from_singularities(q, tau):
    q = np.array(q)
    sigma = np.linalg.svd(jacobian(q), compute_uv=False)[-1]
    res = force_from_joint_torque(q, tau, max_force=1e6)
    if sigma >= 0.02:
        assert not res.limited
        np.testing.assert_allclose(joint_torque_from_force(q, res.force), tau, atol=1e-10)
        np.testing.assert_allclose(res.tau_applied, tau, atol=1e-10)


@pytest.mark.parametrize('q', [[0.3, 0.4, np.pi / 2 - 1e-4],     # arm stretched (cos e = 0)
                               [0.2, 0.5, -0.5 - np.arcsin(np.cos(0.5)) + 1e-5]])  # r = 0
def test_force_is_bounded_and_flagged_near_singularities(q):
    q = np.array(q)
    assert np.linalg.svd(jacobian(q), compute_uv=False)[-1] < 1e-3
    res = force_from_joint_torque(q, [0.2, 0.2, 0.2], max_force=2.0)
    assert res.limited
    assert np.linalg.norm(res.force) <= 2.0 + 1e-12
    assert np.all(np.isfinite(res.force))


def test_max_force_clips_magnitude_but_keeps_direction():
    q = np.array([0.1, 0.6, 0.2])
    free = force_from_joint_torque(q, [0.3, -0.2, 0.3], max_force=1e6)
    clipped = force_from_joint_torque(q, [0.3, -0.2, 0.3], max_force=0.1)
    assert clipped.limited and np.isclose(np.linalg.norm(clipped.force), 0.1)
    np.testing.assert_allclose(clipped.force / 0.1, free.force / np.linalg.norm(free.force))


def test_raw_angle_and_torque_maps_are_inverse_and_satisfy_virtual_work():
    rng = np.random.default_rng(3)
    q = rng.uniform(LOWER, UPPER, (20, 3))
    np.testing.assert_allclose(raw_to_joint_angles(joint_to_raw_angles(q)), q, atol=1e-15)
    tau = rng.normal(size=(20, 3))
    tau_raw = raw_torque_from_joint_torque(tau)
    # OMNI.md: tau_raw = [-tau_w, tau_s - tau_e, tau_e]
    np.testing.assert_allclose(tau_raw, np.stack([-tau[:, 0], tau[:, 1] - tau[:, 2],
                                                  tau[:, 2]], -1))
    np.testing.assert_allclose(joint_torque_from_raw_torque(tau_raw), tau, atol=1e-15)
    # virtual work: tau . dq = tau_raw . dtheta for any small motion dq
    dq = rng.normal(size=(20, 3)) * 1e-3
    dtheta = joint_to_raw_angles(q + dq) - joint_to_raw_angles(q)
    np.testing.assert_allclose(np.sum(tau * dq, -1), np.sum(tau_raw * dtheta, -1), atol=1e-15)


@pytest.mark.parametrize('active,names', [((0, 1, 2), ('waist', 'shoulder', 'elbow')),
                                          ((0, 2), ('waist', 'elbow'))])
def test_mass_matrix_is_spd_and_mdot_minus_2c_is_skew(active, names):
    model = PhantomOmni(active=active, joint_names=names)
    rng = np.random.default_rng(7)
    lo, hi = LOWER[list(active)], UPPER[list(active)]
    q = rng.uniform(lo, hi, (50, len(active)))
    qd = rng.normal(size=q.shape)
    m = model.mass_matrix(q)
    np.testing.assert_allclose(m, np.swapaxes(m, -1, -2), atol=1e-18)
    assert np.all(np.linalg.eigvalsh(m) > 0.0)
    h = 1e-6
    mdot = (model.mass_matrix(q + h * qd) - model.mass_matrix(q - h * qd)) / (2 * h)
    n = mdot - 2.0 * model.coriolis(q, qd)
    np.testing.assert_allclose(n, -np.swapaxes(n, -1, -2), atol=1e-10)


def test_spd_over_the_whole_workspace_grid():
    m = PhantomOmni().mass_matrix(_grid3(9))
    assert np.linalg.eigvalsh(m).min() > 0.0


def test_gravity_is_gradient_of_potential_and_two_joint_model_restricts_three():
    full = PhantomOmni()
    two = PhantomOmni(active=(0, 2), joint_names=('waist', 'elbow'), locked=(0.0, 0.5, 0.0))
    q2 = np.array([0.3, 0.7])
    q3 = np.array([0.3, 0.5, 0.7])
    np.testing.assert_allclose(two.mass_matrix(q2), full.mass_matrix(q3)[np.ix_([0, 2], [0, 2])])
    np.testing.assert_allclose(two.gravity(q2), full.gravity(q3)[[0, 2]])
    h = 1e-6
    grad = [(full.potential_energy(q3 + h * e) - full.potential_energy(q3 - h * e)) / (2 * h)
            for e in np.eye(3)]
    np.testing.assert_allclose(full.gravity(q3), grad, atol=1e-9)


def test_model_from_experiment_config_and_lemma1_verdicts():
    cfg = load_config('config/omni_experiment.yaml')
    model = omni_model_from_config(cfg)
    assert model.active == (0, 2) and model.locked[1] == 0.5
    grid = workspace_grid([-0.98, -0.81], [0.98, 1.25], 21)
    # The paper's Mbar read as g m^2 violates Lemma 1 on the elbow of this model
    # (rho = 1 - 0.9e-3 / 0.392e-3 = -1.30 in magnitude); a smaller elbow Mbar holds.
    paper = check_lemma1(model, [0.0005, 0.0009], grid)
    assert not paper.satisfied and paper.max_spectral_radius == pytest.approx(1.295, abs=0.01)
    assert check_lemma1(model, [0.0005, 0.0005], grid).satisfied


def test_unknown_joint_name_is_rejected():
    cfg = load_config('config/omni_experiment.yaml')
    with pytest.raises(ConfigError, match='not an Omni base joint'):
        omni_model_from_config(cfg.with_params({'joints': ['waist', 'joint2']}))
