"""Lemma 1 checker on the paper's arm."""

import numpy as np
import pytest

from tdectl_ros.core import check_lemma1, TwoLinkArm, workspace_grid
from tdectl_ros.core.stability import lemma1_matrix, spectral_radius

GRID = workspace_grid([-np.pi, -np.pi], [np.pi, np.pi], 37)


def test_paper_mbar_violates_lemma1_and_recommended_satisfies_it():
    paper = check_lemma1(TwoLinkArm(), [0.35, 0.05], GRID)
    assert not paper.satisfied
    # worst at q2 = 0 (arm stretched, largest inertia): rho = 1.3685
    assert 1.36 < paper.max_spectral_radius < 1.38
    assert abs(paper.worst_q_radius[1]) < 1e-9
    rec = check_lemma1(TwoLinkArm(), [0.25, 0.035], GRID)
    assert rec.satisfied and rec.max_spectral_radius < 0.8
    # the printed 2-norm form is stricter: violated even by the recommended Mbar
    assert check_lemma1(TwoLinkArm(), [0.25, 0.035], GRID, criterion='norm').max_norm > 1


def test_checker_agrees_with_a_direct_inverse():
    arm = TwoLinkArm()
    q = np.array([[0.3, 1.1]])
    a = np.eye(2) - np.linalg.inv(arm.mass_matrix(q[0])) @ np.diag([0.3, 0.04])
    rep = check_lemma1(arm, [0.3, 0.04], q)
    assert abs(rep.max_spectral_radius - np.max(np.abs(np.linalg.eigvals(a)))) < 1e-12
    assert abs(rep.max_norm - np.linalg.norm(a, 2)) < 1e-12
    assert 'Lemma 1' in rep.summary() and 'q = [+0.300, +1.100]' in rep.summary()


def test_spectral_radius_is_the_radius_check_lemma1_reports():
    arm = TwoLinkArm()
    q = np.array([[0.0, 0.0], [0.3, 1.1], [1.0, -2.0]])
    rho = spectral_radius(arm, [0.35, 0.05], q)
    assert rho.shape == (3,)
    rep = check_lemma1(arm, [0.35, 0.05], q)
    assert rep.max_spectral_radius == rho.max()
    assert rep.worst_q_radius == tuple(q[int(np.argmax(rho))])
    # A = I - M^-1 Mbar, row by row, against a direct inverse
    a = lemma1_matrix(arm, [0.35, 0.05], q)
    for k in range(3):
        direct = np.eye(2) - np.linalg.inv(arm.mass_matrix(q[k])) @ np.diag([0.35, 0.05])
        np.testing.assert_allclose(a[k], direct, atol=1e-12)
        assert rho[k] == pytest.approx(np.max(np.abs(np.linalg.eigvals(direct))), abs=1e-12)
