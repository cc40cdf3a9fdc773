"""The Sec. 6 experiment and safe-start configs on the simulated Omni (short runs)."""

import numpy as np
import pytest

from tdectl_ros.core import load_config, simulate


@pytest.mark.parametrize('path', ['config/omni_experiment.yaml', 'config/omni_safe_start.yaml'])
def test_configs_load_and_reference_stays_in_the_urdf_range(path):
    cfg = load_config(path)
    r = cfg.reference
    amp = np.hypot(r.sin_amplitude, r.cos_amplitude)
    lo = np.array(r.offset) - amp
    hi = np.array(r.offset) + amp
    assert np.all(lo >= [-0.98, -0.81]) and np.all(hi <= [0.98, 1.25])


def test_experiment_applies_torques_within_the_paper_limits_and_tracks_without_gravity():
    cfg = load_config('config/omni_experiment.yaml')
    lim = cfg.torque_limits
    res = simulate(cfg.with_params({'plant.g': 0.0}), duration=2.0)
    assert np.all(res.u >= np.array(lim.lower) - 1e-15)
    assert np.all(res.u <= np.array(lim.upper) + 1e-15)
    m = res.metrics()
    # measured: RMSE about 2.5 mrad (waist) and 1 mrad (elbow) over 10 s
    assert np.all(m.rmse < 0.01)


def test_experiment_elbow_cannot_hold_the_stand_in_gravity_within_its_limit():
    # With gravity, the stand-in model needs up to -43 mN m at the elbow: beyond
    # the paper's -35 mN m, so the elbow saturates and loses the trajectory.
    cfg = load_config('config/omni_experiment.yaml')
    res = simulate(cfg, duration=1.0)
    assert res.saturated[:, 1].mean() > 0.9


def test_safe_start_tracks_without_saturating():
    res = simulate(load_config('config/omni_safe_start.yaml'), duration=2.0)
    assert not res.saturated.any()
    assert np.all(res.metrics().rmse < 0.005)
