"""References (analytic derivatives) and the paper's disturbances."""

import math

import numpy as np
import pytest

from tdectl_ros.core.errors import ConfigError
from tdectl_ros.core.reference import (ConstantReference, paper_experiment_disturbance,
                                       paper_simulation_disturbance, paper_trajectory,
                                       SinusoidReference, StepReference)


def test_paper_trajectory_values():
    ref = paper_trajectory()
    # y1d(0) = 0.4 cos 0 = 0.4; y1d_dot(0) = 0.4 pi; y2d(0.5) = 0.6 sin(pi/2) = 0.6
    y, yd, ydd = ref.evaluate(0.0)
    np.testing.assert_allclose(y, [0.4, 0.6])
    np.testing.assert_allclose(yd, [0.4 * math.pi, 0.6 * math.pi])
    np.testing.assert_allclose(ydd, [-0.4 * math.pi ** 2, -0.6 * math.pi ** 2])
    # zero crossings at t = 0.75 + k s, the reason the paper's MAPE is unbounded
    y, _, _ = ref.evaluate(np.array([0.75, 1.75]))
    np.testing.assert_allclose(y, 0.0, atol=1e-15)


def test_sinusoid_derivatives_match_finite_differences():
    ref = SinusoidReference((0.1, -0.2), (0.3, 0.5), (0.7, -0.1), (2.0, 5.0))
    t = np.linspace(0, 3, 31)
    h = 1e-5
    y_p, yd_p, _ = ref.evaluate(t + h)
    y_m, yd_m, _ = ref.evaluate(t - h)
    _, yd, ydd = ref.evaluate(t)
    np.testing.assert_allclose((y_p - y_m) / (2 * h), yd, atol=1e-8)
    np.testing.assert_allclose((yd_p - yd_m) / (2 * h), ydd, atol=1e-6)


def test_scalar_and_grid_shapes():
    ref = paper_trajectory()
    assert ref.evaluate(0.3)[0].shape == (2,)
    assert ref.evaluate(np.zeros(7))[2].shape == (7, 2)
    step = StepReference((0.0, 1.0), (0.5, 0.5), 1.0)
    y, yd, _ = step.evaluate(np.array([0.5, 1.0, 2.0]))
    np.testing.assert_array_equal(y, [[0.0, 1.0], [0.5, 1.5], [0.5, 1.5]])
    np.testing.assert_array_equal(yd, 0.0)
    const = ConstantReference((0.2, 0.3))
    np.testing.assert_array_equal(const.evaluate(4.0)[0], [0.2, 0.3])


def test_paper_disturbance_readings():
    d = paper_simulation_disturbance()
    printed = paper_simulation_disturbance(as_printed=True)
    t = 1.0 / 6.0   # sin(3 pi t) = 1, sin(2 pi t) = sqrt(3)/2
    # d1 = 2 (2.5 sin(2 pi t) + 4 sin(3 pi t) + 1.3)
    expected1 = 2 * (2.5 * math.sin(2 * math.pi * t) + 4 + 1.3)
    assert d(t)[0] == pytest.approx(expected1, rel=1e-12)
    assert printed(t)[0] == pytest.approx(expected1 - 8.0, rel=1e-12)
    # d2 = 2 (5 sin(2 pi t - pi/2) + 0.6 sin(5 pi t) + 1.4), same in both readings
    expected2 = 2 * (5 * math.sin(2 * math.pi * t - math.pi / 2)
                     + 0.6 * math.sin(5 * math.pi * t) + 1.4)
    assert d(t)[1] == pytest.approx(expected2, rel=1e-12)
    assert printed(t)[1] == pytest.approx(expected2, rel=1e-12)
    assert d(np.linspace(0, 1, 5)).shape == (5, 2)


def test_experiment_disturbance_and_scale():
    d = paper_experiment_disturbance(2, scale=0.001)
    assert d(1.0)[0] == pytest.approx(0.003 * math.sin(2.0 + 0.785), rel=1e-12)


@pytest.mark.parametrize('args, match', [
    (((0.0,), (0.1, 0.2), (0.1, 0.2), (1.0, 1.0)), 'equal length'),
    (((0.0, float('nan')), (0.1, 0.2), (0.1, 0.2), (1.0, 1.0)), 'reference.offset'),
    (((), (), (), ()), 'reference.offset'),
])
def test_invalid_sinusoid(args, match):
    with pytest.raises(ConfigError, match=match):
        SinusoidReference(*args)


@pytest.mark.parametrize('omega, amp, expected', [
    ((math.pi, math.pi), (0.4, 0.6), 2.0),                  # the paper's trajectory
    ((math.pi, 2.0 * math.pi), (0.4, 0.6), 2.0),            # 2:1 -> the slower one's period
    ((2.0 * math.pi, 3.0 * math.pi), (0.4, 0.6), 2.0),      # 2:3 -> 2 pi q / w_min, q = 2
    ((math.pi, 5.0 * math.pi / 7.0), (0.4, 0.6), 14.0),     # 7:5 -> 2 pi 5 / (5 pi / 7)
    ((math.pi, math.sqrt(2.0) * math.pi), (0.4, 0.6), None),  # incommensurate
    ((math.pi, 0.0), (0.4, 0.6), 2.0),                      # a constant joint does not count
    ((math.pi, 3.0), (0.4, 0.0), 2.0),                      # nor one with zero amplitude
    ((0.0, 0.0), (0.4, 0.6), None),                         # all constant: no period
])
def test_sinusoid_period(omega, amp, expected):
    ref = SinusoidReference((0.1, 0.2), amp, amp, omega)
    if expected is None:
        assert ref.period is None
        return
    assert ref.period == pytest.approx(expected, rel=1e-12)
    t = np.linspace(0.0, 3.0, 31)
    for a, b in zip(ref.evaluate(t), ref.evaluate(t + ref.period)):
        np.testing.assert_allclose(a, b, atol=1e-9)


def test_constant_and_step_references_have_no_period():
    assert ConstantReference((0.1, 0.2)).period is None
    assert StepReference((0.0, 0.0), (1.0, 1.0), 1.0).period is None
