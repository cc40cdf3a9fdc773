"""Frequency identification: known frequencies, amplitudes and phases from noisy residuals."""

import math

import numpy as np
import pytest

from tdectl_ros.core.planning import disturbance as D
from tdectl_ros.core.planning.disturbance import (estimate_frequencies, frequency_grid,
                                                  sinusoid_basis)


def _signal(t, rng, noise=0.3):
    """Return the Sec. 5 disturbance of joints 1 and 2 (a bias, 1, 1.5, 2.5 Hz) plus noise."""
    y = np.stack([2.6 + 5.0 * np.sin(2 * math.pi * t) + 8.0 * np.sin(3 * math.pi * t + 0.3),
                  2.8 + 10.0 * np.sin(2 * math.pi * t - math.pi / 2)
                  + 1.2 * np.sin(5 * math.pi * t)], axis=1)
    return y + noise * rng.normal(size=y.shape)


def test_known_frequencies_and_amplitudes_are_recovered():
    rng = np.random.default_rng(0)
    t = np.arange(0.005, 8.0, 0.01)
    est = estimate_frequencies(t, _signal(t, rng), 3, max_frequency=20.0)
    w = np.array(est.frequencies) / math.pi
    np.testing.assert_allclose(np.sort(w)[:2], [2.0, 3.0], atol=1e-3)
    assert np.sort(w)[2] == pytest.approx(5.0, abs=5e-3)      # the weak one (1.2 N m)
    order = np.argsort(w)
    amp = est.amplitudes[order]
    np.testing.assert_allclose(amp[0], [5.0, 10.0], rtol=0.03)     # 2 pi: both joints
    np.testing.assert_allclose(amp[1, 0], 8.0, rtol=0.03)          # 3 pi: joint 1
    assert amp[1, 1] < 0.2 and amp[2, 0] < 0.2                     # ... not on the other
    np.testing.assert_allclose(amp[2, 1], 1.2, rtol=0.1)           # 5 pi: joint 2
    assert est.resolution == pytest.approx(2 * math.pi / (t[-1] - t[0]), rel=0.02)


def test_phase_follows_from_a_fit_at_the_estimated_frequency():
    rng = np.random.default_rng(0)
    t = np.arange(0.005, 6.0, 0.01)
    y = 3.0 * np.sin(2.0 * t + 0.785) + 0.2 * rng.normal(size=t.size)    # Sec. 6
    est = estimate_frequencies(t, y, 1, max_frequency=20.0)
    assert est.frequencies[0] == pytest.approx(2.0, abs=3e-3)
    X = np.hstack([np.ones((t.size, 1)), sinusoid_basis(t, est.frequencies)])
    c, *_ = np.linalg.lstsq(X, y, rcond=None)
    assert math.hypot(c[1], c[2]) == pytest.approx(3.0, rel=0.02)
    assert math.atan2(c[1], c[2]) == pytest.approx(0.785, abs=0.02)     # a cos + b sin


def test_a_frequency_beside_a_basis_that_carries_part_of_the_signal():
    # The basis (a stand-in for the state features) explains a slow sinusoid and a ramp; the
    # disturbance at 2 pi rad/s is identified beside it, not the basis's own content.
    rng = np.random.default_rng(2)
    t = np.arange(0.005, 6.0, 0.01)
    basis = np.stack([np.sin(1.1 * t), np.cos(1.1 * t), t], axis=1)
    y = basis @ np.array([4.0, -2.0, 0.5]) + 2.0 * np.sin(2 * math.pi * t + 1.0)
    y = y + 0.1 * rng.normal(size=t.size)
    est = estimate_frequencies(t, y[:, None], 2, max_frequency=20.0, basis=basis)
    assert est.frequencies[0] == pytest.approx(2 * math.pi, abs=3e-3)
    assert est.amplitudes[0, 0] == pytest.approx(2.0, rel=0.05)


def test_too_short_data_and_excluded_frequencies():
    t = np.arange(0.005, 0.06, 0.01)
    assert estimate_frequencies(t, np.sin(t), 2, max_frequency=20.0).frequencies == ()
    # a frequency the basis already carries is excluded from the search
    t = np.arange(0.005, 4.0, 0.01)
    y = np.sin(2 * math.pi * t) + 0.5 * np.sin(3 * math.pi * t)
    carried = sinusoid_basis(t, [2 * math.pi])
    est = estimate_frequencies(t, y, 1, max_frequency=20.0, basis=carried,
                               exclude=[2 * math.pi])
    assert est.frequencies[0] == pytest.approx(3 * math.pi, abs=1e-3)
    both = estimate_frequencies(t, y, 2, max_frequency=20.0, basis=carried,
                                exclude=[2 * math.pi, 3 * math.pi])
    for w in both.frequencies:
        assert min(abs(w - 2 * math.pi), abs(w - 3 * math.pi)) >= both.resolution


def test_the_fft_sums_equal_the_explicit_ones():
    rng = np.random.default_rng(6)
    t = 0.37 + np.arange(300) * 0.03
    grid = frequency_grid(t[-1] - t[0], 20.0)
    fast = D._Sums(t, grid)
    assert fast.fft
    slow = D._Sums(t + np.r_[0.0, 1e-4, np.zeros(298)], grid)    # not uniform: explicit sums
    assert not slow.fft
    slow = D._Sums.__new__(D._Sums)
    slow.t, slow.grid, slow.fft = t, grid, False
    phase = np.outer(grid, t)
    slow.C, slow.S = np.cos(phase), np.sin(phase)
    x = rng.normal(size=(t.size, 2))
    for a, b in zip(fast(x), slow(x)):
        np.testing.assert_allclose(a, b, atol=1e-10)
    for a, b in zip(fast.squares(), slow.squares()):
        np.testing.assert_allclose(a, b, atol=1e-10)


def test_deterministic():
    rng = np.random.default_rng(7)
    t = np.arange(0.005, 5.0, 0.01)
    y = _signal(t, rng)
    a = estimate_frequencies(t, y, 3, max_frequency=20.0)
    b = estimate_frequencies(t, y.copy(), 3, max_frequency=20.0)
    assert a.frequencies == b.frequencies
    np.testing.assert_array_equal(a.amplitudes, b.amplitudes)
