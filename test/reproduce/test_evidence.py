"""Evidence of the reproduction: torque demand, Lemma 1, the chattering split, config facts."""

import numpy as np
import pytest

from tdectl_ros.core import build_model, load_config
from tdectl_ros.core.stability import check_lemma1, spectral_radius
from tdectl_ros.reproduce import Case, chatter_split, Law
from tdectl_ros.reproduce.evidence import reference_period, reference_zeros, theta_spans
from tdectl_ros.resources import config_path


@pytest.fixture
def case1():
    return load_config(config_path('paper_case1'))


def test_torque_demand_exceeds_limit(quick_study):
    # Computed from the model alone (inverse dynamics along the reference, with
    # the disturbance): about 19 % of the time above +15 N m on joint 1, never
    # outside the limits on joint 2.
    dem = quick_study.evidence.demand
    assert 0.17 < dem.above[0] < 0.21
    assert dem.above[1] == 0.0 and dem.below[1] == 0.0
    # one 2 s period of the reference at the study's L = 1 ms
    assert dem.t.shape == (2000,) and dem.u_id.shape == (2000, 2)
    # with the gravity as printed the demand is much lower (PAPER-NOTES: ~3 %)
    assert quick_study.evidence.demand_as_printed.above[0] < 0.05


def test_lemma1_evidence(quick_study):
    lem = quick_study.evidence.lemma1
    # PAPER-NOTES: the paper's Mbar reaches ~1.37; the scaled one satisfies it.
    assert lem.paper.workspace.max_spectral_radius == pytest.approx(1.37, abs=0.01)
    assert lem.alternative.workspace.max_spectral_radius < 1.0
    assert lem.paper.mbar == (0.35, 0.05) and lem.alternative.mbar == (0.25, 0.035)
    # the series along the reference is the core's spectral radius, and its
    # maximum is the trajectory report's (which also includes q(0))
    assert lem.paper.rho_t.shape == lem.t.shape
    assert lem.paper.rho_t.max() <= lem.paper.trajectory.max_spectral_radius + 1e-15
    assert lem.paper.rho_t.max() == pytest.approx(lem.paper.trajectory.max_spectral_radius,
                                                  abs=1e-3)


def test_spectral_radius_is_the_one_check_lemma1_uses(case1):
    model = build_model(case1)
    q = np.array([[0.1, 0.0], [0.2, 1.0], [-0.4, 2.5]])
    rho = spectral_radius(model, [0.35, 0.05], q)
    assert rho.shape == (3,)
    assert check_lemma1(model, [0.35, 0.05], q).max_spectral_radius == rho.max()
    # hand check at one point with a direct inverse
    a = np.eye(2) - np.linalg.inv(model.mass_matrix(q[1])) @ np.diag([0.35, 0.05])
    assert rho[1] == pytest.approx(np.max(np.abs(np.linalg.eigvals(a))), abs=1e-12)


def test_chatter_split_hand_calculation():
    # 5 samples at 1 s; rho above 1 at samples 0-2, below at 3-4.
    t = np.arange(5.0)
    rho = np.array([2.0, 2.0, 2.0, 0.5, 0.5])
    u = np.array([[0.0], [1.0], [3.0], [3.0], [7.0]])
    split = chatter_split(t, u, rho)
    assert split.fraction == pytest.approx(3 / 5)
    # inside: steps 0->1 and 1->2, |1| + |2| over 2 steps of 1 s = 1.5 N m/s;
    # outside: step 3->4, |4| over 1 s; the mixed step 2->3 counts in neither.
    np.testing.assert_allclose(split.inside, [1.5])
    np.testing.assert_allclose(split.outside, [4.0])
    none = chatter_split(t, u, np.zeros(5))
    assert np.isnan(none.inside).all() and none.fraction == 0.0


def test_chatter_split_of_the_quick_study(quick_study):
    ev = quick_study.evidence
    assert set(ev.chatter) == {Law.TDE, Law.AUX, Law.PROPOSED}
    # the reference spends ~half its time where the paper's Mbar violates Lemma 1
    assert 0.3 < ev.chatter[Law.PROPOSED].fraction < 0.6


def test_reference_period_and_zeros(case1):
    # yd = 0.4 sin(pi t) + 0.4 cos(pi t) = 0 where tan(pi t) = -1: t = 0.75, 1.75 s
    assert reference_period(case1) == pytest.approx(2.0)
    assert reference_zeros(case1, 1e-3) == pytest.approx((0.75, 1.75))
    assert reference_zeros(case1, 1e-4) == pytest.approx((0.75, 1.75))
    # a grid that misses the zeros finds none
    assert reference_zeros(case1, 0.2) == ()


def test_theta_spans_hand_calculation(case1):
    # pure leakage theta0 (1 - L mu beta)^k has no departure from itself
    k = np.arange(4)[:, None]
    leak = 1.0 - case1.control_period * case1.gains.mu * case1.gains.beta
    pure = np.array([[0.01, 0.01]]) * leak ** k
    span, rest = theta_spans(pure.copy(), case1)
    np.testing.assert_allclose(rest, 0.0, atol=1e-18)
    np.testing.assert_allclose(span, 0.01 * (1.0 - leak ** 3))
    bumped = pure.copy()
    bumped[2, 1] += 0.003
    assert theta_spans(bumped, case1)[1][1] == pytest.approx(0.003)


def test_config_facts(quick_study):
    f = quick_study.evidence.facts
    # lambda2 decay rate p2 / Mbar_ii = 260 / 0.35 = 742.9 and 260 / 0.05 = 5200 1/s;
    # explicit Euler is stable for L < 2 / 5200 s = 0.3846 ms.
    np.testing.assert_allclose(f.aux_rates, (742.857142857, 5200.0))
    assert f.euler_limit == pytest.approx(2.0 / 5200.0)
    assert f.k2 == {Case.LARGER_GAIN: (20.0, 20.0), Case.SMALLER_GAIN: (10.0, 10.0)}
    assert f.reference_zeros == pytest.approx((0.75, 1.75)) and f.zeros_on_coarse_grid
    assert f.friction == 'position' and f.friction_coeff == 0.02 and f.gravity == 'corrected'
    assert f.q0 == (0.55, 0.55) and f.theta0 == (0.01, 0.01)
    assert f.paper_compensation == 'paper' and f.integration == 'exact'
    assert f.recommended_mbar == (0.25, 0.035) and f.recommended_j == (50.0, 50.0)
    assert f.recommended_period == 1e-3 and f.recommended_u_prev == 'measured'
