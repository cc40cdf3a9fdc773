"""
A loop whose commands reach the robot late, as over ROS in real time.

TDE assumes ``u(t - L)`` is the torque that produced the measured
acceleration.  When commands arrive ``d`` periods late, the last *command* is
not that torque, and the loop degrades badly; the torque the robot reports
with its positions (``options.u_prev: measured``) keeps the estimate aligned.
"""

import numpy as np
import pytest

from tdectl_ros.core import build_controller, build_disturbance, build_model, Plant


def _start(cfg, seed):
    """Return the seeded generator, the controller (reset at q0), L, the plant, q0 and qd."""
    rng = np.random.default_rng(seed)
    model = build_model(cfg)
    ctrl = build_controller(cfg, model=model)
    L = cfg.control_period
    plant = Plant(model, cfg.torque_limits, build_disturbance(cfg), L)
    q, qd = np.array(cfg.simulation.q0), np.zeros(2)
    ctrl.reset(0.0, q)
    return rng, ctrl, L, plant, q, qd


def delayed_loop(cfg, delay: int, skip: float = 0.0, duration: float = 3.0, seed: int = 0):
    """Return the max |error| after 1 s of a loop with ``delay`` periods of command delay."""
    rng, ctrl, L, plant, q, qd = _start(cfg, seed)
    line = [np.zeros(2)] * delay
    applied = np.zeros(2)
    worst = np.zeros(2)
    command = np.zeros(2)
    for k in range(int(round(duration / L))):
        t = k * L
        if k == 0 or rng.random() >= skip:         # else: the sample is never stepped
            command = ctrl.step(t, q, None, applied).u
        line.append(command)
        u = line.pop(0)
        q, qd = plant.step(t, q, qd, u)
        applied = plant.limits.clip(u)             # what the robot reports as effort
        if t + L >= 1.0:
            worst = np.maximum(worst, np.abs(q - ctrl.reference.evaluate(t + L)[0]))
    return worst


@pytest.mark.parametrize('delay', [1, 2])
def test_reported_effort_keeps_tde_aligned_under_command_delay(recommended, delay):
    measured = delayed_loop(recommended.with_params({'options.u_prev': 'measured'}), delay)
    applied = delayed_loop(recommended.with_params({'options.u_prev': 'applied'}), delay)
    # No delay, offline: joint-2 max error after 1 s is 0.020 rad.
    assert measured[1] < 0.03
    assert applied[1] > 10 * measured[1]


def test_skipped_samples_degrade_gracefully(recommended):
    cfg = recommended.with_params({'options.u_prev': 'measured'})
    worst = delayed_loop(cfg, delay=2, skip=0.5)
    # Half the samples skipped: the law runs at an irregular ~500 Hz on intervals of
    # 1-5 ms (the finite differences use the actual intervals); bounded, ~0.14 rad.
    assert worst[1] < 0.25
    assert worst[0] < 0.8


def jittered_loop(cfg, late: float, report_effort: bool, duration: float = 3.0, seed: int = 0):
    """
    Return ``(max |error| after 1 s, RMS torque rate after 1 s)`` with jittered command latency.

    Each command reaches the robot 0.3 periods after its sample, or with
    probability ``late`` 1.3 periods after (a busy machine, a slow executor):
    the robot applies the newest command that has arrived at each of its
    ticks, so a late one is skipped or held twice, as with the simulator node
    in real time.  ``report_effort``: the states carry the applied torque.
    """
    rng, ctrl, L, plant, q, qd = _start(cfg, seed)
    pending, held, held_k, applied = [], np.zeros(2), -1, np.zeros(2)
    worst, us = np.zeros(2), []
    for k in range(int(round(duration / L))):
        t = k * L
        u = ctrl.step(t, q, None, applied if report_effort else None).u
        pending.append((k + (1.3 if rng.random() < late else 0.3), k, u))
        for arrival, k_u, u_k in pending:
            if arrival <= k + 1.0 and k_u > held_k:
                held, held_k = u_k, k_u
        pending = [p for p in pending if p[0] > k + 1.0]
        q, qd = plant.step(t, q, qd, held)
        applied = plant.limits.clip(held)
        if t + L >= 1.0:
            us.append(u)
            worst = np.maximum(worst, np.abs(q - ctrl.reference.evaluate(t + L)[0]))
    rate = np.sqrt(np.mean((np.diff(np.array(us), axis=0) / L) ** 2, axis=0))
    return worst, rate


def test_missing_effort_fallback_does_not_chatter_under_jitter(recommended):
    # u_prev: measured (recommended) and states without effort: the law takes the applied
    # command, low-passed with the acceleration estimate (options.effort_fallback_hz, 50 Hz)
    cfg = recommended
    assert cfg.options.u_prev.value == 'measured' and cfg.options.effort_fallback_hz == 50.0
    reported_err, reported_rate = jittered_loop(cfg, late=0.5, report_effort=True)
    fallback_err, fallback_rate = jittered_loop(cfg, late=0.5, report_effort=False)
    raw_err, raw_rate = jittered_loop(cfg.with_params({'options.effort_fallback_hz': 0.0}),
                                      late=0.5, report_effort=False)
    # measured: reported 97 / 62 N m/s, fallback 72 / 50, unfiltered 5448 / 3280 (chatter)
    assert np.all(fallback_rate < 1.5 * reported_rate)
    assert np.all(raw_rate > 20 * reported_rate)
    # joint 2 after 1 s: reported 0.0203 rad, fallback 0.0212, unfiltered 0.104
    assert fallback_err[1] < 1.1 * reported_err[1]
    assert raw_err[1] > 3 * reported_err[1]
