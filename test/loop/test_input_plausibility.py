"""
Inputs the loop must judge, without rclpy (safety round 3, rows 3, 5, 7 and 8).

* Real motion of the robot is never implausible, however fast (a limp arm spun by the
  disturbance, a fresh controller facing it); wraps and glitches still are.
* A forward jump of the robot's clock, or one sample stamped far ahead, moves neither the
  law's time nor the reference.
* A reported effort far outside the limits (wrong units, a glitch) is not fed to the law.
* A law whose state has diverged (a non-finite torque) is a latched fault: the safe
  effort, ERROR diagnostics naming it, recovery by ``~/reset``.
"""

from dataclasses import replace

import numpy as np

from tdectl_ros.core import law_params
from tdectl_ros.loop import ActionKind, ControlLoop, Sample, SampleVerdict

from test_control_loop import FakeRobot, make_config, MS, run


def _spinning_robot(cfg, seconds=1.0):
    """Build a limp arm (zero torque) under a large disturbance: it spins up to tens of rad/s."""
    robot = FakeRobot(cfg)
    for _ in range(int(seconds / cfg.control_period)):
        robot.apply(np.zeros(cfg.n_joints))
    return robot


def test_a_fresh_controller_facing_a_spinning_arm_calls_nothing_implausible():
    # twice the paper's disturbance: ~140 rad/s within a second (the arm of the report)
    cfg = make_config(**{'disturbance.scale': 2.0})
    robot = _spinning_robot(cfg)
    assert np.max(np.abs(robot.qd)) > 50.0        # faster than the old fixed bound of 50 rad/s
    loop = ControlLoop(cfg)
    loop.activate()
    verdicts = []
    for _ in range(500):
        now = robot.k * MS
        verdicts.append(loop.on_sample(robot.sample(received_ns=now)))
        robot.apply(np.zeros(cfg.n_joints))          # the arm keeps spinning on its own
        loop.tick(now)
    assert np.max(np.abs(robot.qd)) > 50.0
    assert set(verdicts) == {SampleVerdict.ACCEPTED}
    assert loop.state.counters.implausible == 0 and loop.state.fault is None


def test_wraps_and_glitches_are_still_caught():
    cfg = make_config()
    robot = FakeRobot(cfg)
    loop = ControlLoop(cfg)
    loop.activate()
    run(loop, robot, 300)
    now = robot.k * MS
    glitch = robot.sample(received_ns=now, q=robot.q + np.array([0.2, 0.0]))    # one bad sample
    assert loop.on_sample(glitch) is SampleVerdict.IMPLAUSIBLE
    run(loop, robot, 10)                              # the next real samples pass
    assert loop.state.fault is None and loop.state.counters.implausible == 1
    for _ in range(3):                                # an encoder wrap: every sample off by 2 pi
        now = robot.k * MS
        wrapped = robot.sample(received_ns=now, q=robot.q + np.array([2 * np.pi, 0.0]))
        assert loop.on_sample(wrapped) is SampleVerdict.IMPLAUSIBLE
        robot.apply(loop.tick(now))
    assert loop.state.fault is not None and 'implausible' in loop.state.fault
    assert loop.tick(robot.k * MS).kind is ActionKind.SAFE


def _times_and_yd(actions):
    steps = [a for a in actions if a.kind is ActionKind.STEP]
    return np.array([a.t for a in steps]), np.array([a.result.diagnostics['yd'] for a in steps])


def _run_stamped(loop, robot, steps, stamp_offset_ns):
    # the samples arrive every period; their stamps are offset (the driver's clock)
    actions = []
    for _ in range(steps):
        now = robot.k * MS
        loop.on_sample(robot.sample(stamp_ns=now + stamp_offset_ns, received_ns=now))
        actions.append(loop.tick(now))
        robot.apply(actions[-1])
    return actions


def test_a_forward_clock_jump_moves_neither_the_law_time_nor_the_reference():
    cfg = make_config()
    robot = FakeRobot(cfg)
    loop = ControlLoop(cfg)
    loop.activate()
    before = _run_stamped(loop, robot, 500, 0)
    after = _run_stamped(loop, robot, 500, 500 * MS)      # the driver's clock steps +0.5 s
    t, yd = _times_and_yd(before + after)
    # the law's time goes on: one period per step, and two across the jump (the first sample
    # on the new time base primes the delay line, as after a clock that jumps back)
    gaps = np.round(np.diff(t) / 1e-3).astype(int)
    assert set(gaps) == {1, 2} and np.sum(gaps == 2) == 1
    assert t[-1] < 1.0 + 1e-9                         # 1000 periods, not 1.5 s
    assert np.max(np.abs(np.diff(yd, axis=0))) < 0.01                  # nor the reference
    assert loop.state.counters.forward_jumps == 1 and loop.state.counters.rebases == 1


def test_one_sample_stamped_an_hour_ahead_does_not_move_the_law_time():
    cfg = make_config()
    robot = FakeRobot(cfg)
    loop = ControlLoop(cfg)
    loop.activate()
    first = run(loop, robot, 300)
    period = loop.settings.period_ns
    now = robot.k * period
    loop.on_sample(robot.sample(stamp_ns=now + 3600 * 10**9, received_ns=now))   # the outlier
    outlier = loop.tick(now)
    robot.apply(outlier)
    rest = run(loop, robot, 300)
    t, _ = _times_and_yd(first + [outlier] + rest)
    assert t[-1] < 0.602 + 1e-9              # 601 periods, not an hour
    gaps = np.round(np.diff(t) / 1e-3).astype(int)
    assert gaps.max() <= 3                   # the outlier and its successor prime, no more


def test_an_implausible_reported_effort_is_not_fed_to_the_law():
    # u_prev from the reported effort (the default): an effort in mN m (x 1000) or absurd
    # is dropped; the law steps as it does with no effort at all (its commanded torque)
    cfg = make_config(**{'options.u_prev': 'measured'})
    runs = {}
    for label, scale in (('none', None), ('mNm', 1000.0), ('absurd', 1e300)):
        robot = FakeRobot(cfg)
        loop = ControlLoop(cfg)
        loop.activate()
        us = []
        for _ in range(400):
            now = robot.k * MS
            s = robot.sample(received_ns=now)
            effort = None if scale is None else s.effort * scale + (scale if scale > 1e3 else 0)
            loop.on_sample(replace(s, effort=effort))
            action = loop.tick(now)
            us.append(action.u)
            robot.apply(action)
        runs[label] = (np.array(us), loop.state.counters)
    np.testing.assert_array_equal(runs['mNm'][0], runs['none'][0])
    np.testing.assert_array_equal(runs['absurd'][0], runs['none'][0])
    assert runs['mNm'][1].implausible_efforts > 300
    assert runs['absurd'][1].implausible_efforts == 400
    assert runs['none'][1].implausible_efforts == 0 and runs['none'][1].missing_efforts == 400


def test_a_diverged_law_is_a_latched_fault_until_reset():
    cfg = make_config()
    robot = FakeRobot(cfg)
    loop = ControlLoop(cfg)
    loop.activate()
    run(loop, robot, 200)
    good = loop.controller.params
    # an inertia the table refuses (gains.mbar <= 100), set on the law directly
    loop.controller.set_params(replace(law_params(cfg), mbar=np.array([1e300, 1e300])))
    actions = run(loop, robot, 20)
    assert any(a.kind is ActionKind.SAFE for a in actions)
    assert loop.state.fault is not None and 'non-finite torque' in loop.state.fault
    status = loop.status(robot.k * MS)
    assert status.level == 'ERROR' and 'non-finite torque' in status.message
    assert loop.state.counters.nonfinite_outputs == 1
    loop.controller.set_params(good)                   # restored: still safe until a reset
    assert all(a.kind is ActionKind.SAFE for a in run(loop, robot, 20))
    assert loop.request_reset()
    later = run(loop, robot, 50)
    assert later[-1].kind is ActionKind.STEP and loop.state.fault is None
    assert np.all(np.isfinite(later[-1].u))


def test_safety_sample_type_is_unchanged():
    # the rows above feed Sample objects as the node builds them
    s = Sample(q=np.zeros(2), qd=None, effort=None, stamp_ns=1, received_ns=1)
    assert s.effort is None
