"""
The ROS-free control loop, driven by a fake clock and the core's simulated arm.

Every rule the controller node relies on is exercised here without rclpy:
the watchdog, recovery, out-of-order and repeated samples, zero stamps, clock
restarts, gaps, stamp jitter, plausibility, lock-step pairing, activation,
reset and runtime gain changes.
"""

import numpy as np
import pytest

from tdectl_ros.core import build_disturbance, build_model, Config, Plant, simulate
from tdectl_ros.loop import ActionKind, ControlLoop, Sample, SampleVerdict

MS = 1_000_000  # ns


def make_config(**updates):
    base = {'simulation.duration': 1.0}
    base.update(updates)
    return Config().with_params(base)


class FakeRobot:
    """The core Plant behind a fake clock: stamps on its clock, receive times on ours."""

    def __init__(self, cfg: Config):
        self.cfg = cfg
        self.plant = Plant(build_model(cfg), cfg.torque_limits, build_disturbance(cfg),
                           cfg.control_period, cfg.simulation.substeps)
        self.q = np.array(cfg.simulation.q0, dtype=float)
        self.qd = np.array(cfg.simulation.qd0, dtype=float)
        self.k = 0
        self.applied = np.zeros(cfg.n_joints)

    def sample(self, *, stamp_ns=None, received_ns=None, q=None):
        period_ns = int(round(self.cfg.control_period * 1e9))
        stamp = self.k * period_ns if stamp_ns is None else stamp_ns
        return Sample(q=self.q.copy() if q is None else np.asarray(q, dtype=float),
                      qd=self.qd.copy(), effort=self.applied.copy(), stamp_ns=stamp,
                      received_ns=stamp if received_ns is None else received_ns)

    def apply(self, u):
        """Integrate one period under ``u`` (an Action: its torque, or hold if it has none)."""
        if hasattr(u, 'publishes'):
            u = u.u if u.publishes else self.applied
        t = self.k * self.cfg.control_period
        self.applied = self.plant.limits.clip(u)
        self.q, self.qd = self.plant.step(t, self.q, self.qd, u)
        self.k += 1


def run(loop, robot, steps, *, offset_ns=0, jitter=None):
    """Close the loop for ``steps`` periods; return the actions."""
    actions = []
    period_ns = loop.settings.period_ns
    for _ in range(steps):
        stamp = robot.k * period_ns + offset_ns
        if jitter is not None:
            stamp += int(jitter[robot.k])
        now = robot.k * period_ns + offset_ns
        loop.on_sample(robot.sample(stamp_ns=stamp, received_ns=now))
        action = loop.tick(now)
        actions.append(action)
        robot.apply(action)
    return actions


def active_loop(cfg):
    loop = ControlLoop(cfg)
    loop.activate()
    return loop


def test_real_time_loop_on_a_perfect_clock_converges_to_the_offline_simulation():
    cfg = make_config(**{'simulation.duration': 4.0})
    robot = FakeRobot(cfg)
    loop = active_loop(cfg)
    actions = run(loop, robot, 4000)
    # the first sample primes the delay line (no command yet), then one step per
    # sample at t = k L exactly
    assert actions[0].kind is ActionKind.NONE and 'priming' in actions[0].reason
    assert all(a.kind is ActionKind.STEP for a in actions[1:])
    assert [a.t for a in actions[1:4]] == [0.001, 0.002, 0.003]
    # The start differs from the offline run (primed from two samples instead of
    # starting at rest); the difference dies out: over the last second the applied
    # torques agree with tdectl simulate's to a milli-newton-metre (measured 4e-4).
    ref = simulate(cfg)
    u = np.array([a.u for a in actions])
    assert np.abs(u[3000:] - ref.u[3000:]).max() < 1e-3


def test_nothing_is_published_before_activation_or_the_first_sample():
    cfg = make_config()
    loop = ControlLoop(cfg)
    assert loop.tick(0).kind is ActionKind.NONE
    assert loop.on_sample(FakeRobot(cfg).sample()) is SampleVerdict.INACTIVE
    loop.activate()
    action = loop.tick(1 * MS)
    assert action.kind is ActionKind.NONE and 'first valid joint state' in action.reason


def test_stale_input_gives_the_safe_effort_within_the_timeout_then_resumes_bumplessly():
    cfg = make_config(**{'safety.joint_state_timeout': 0.01})
    robot = FakeRobot(cfg)
    loop = active_loop(cfg)
    run(loop, robot, 300)
    last = loop.state.last_u.copy()
    assert np.any(np.abs(last) > 1.0)          # a real torque is being applied
    # The robot goes silent: ticks go on, no sample arrives.
    t0 = robot.k * MS
    kinds = []
    for i in range(1, 16):
        kinds.append(loop.tick(t0 + i * MS).kind)
    # The last sample arrived 1 ms before t0: ticks at t0 + 1..9 ms see it 2..10 ms
    # old and hold the last command; from t0 + 10 ms (11 ms old) it is past the
    # 10 ms timeout: the safe effort, within one period of the timeout.
    assert kinds[:9] == [ActionKind.HOLD] * 9
    assert kinds[9:] == [ActionKind.SAFE] * 6
    assert loop.state.counters.timeouts == 1
    assert loop.status(t0 + 15 * MS).level == 'ERROR'
    # Samples return (the arm kept moving under zero torque): the first one primes
    # the delay line (nothing is published), the second restarts the law with
    # the velocity of the two and u_prev = the safe (zero) torque it applied.
    for _ in range(15):
        robot.apply(np.zeros(2))
    kinds = []
    for _ in range(2):
        assert loop.on_sample(robot.sample(received_ns=robot.k * MS)) \
            is SampleVerdict.ACCEPTED
        action = loop.tick(robot.k * MS)
        kinds.append(action.kind)
        robot.apply(action)
    assert kinds == [ActionKind.NONE, ActionKind.STEP] and not loop.state.stale
    assert loop.status(robot.k * MS).level == 'OK'


def test_repeated_and_out_of_order_samples_are_not_stepped():
    cfg = make_config()
    robot = FakeRobot(cfg)
    loop = active_loop(cfg)
    run(loop, robot, 10)
    steps = loop.state.counters.steps
    stamp = (robot.k - 1) * MS
    # the same stamp again: a duplicate, the tick holds the last command
    assert loop.on_sample(robot.sample(stamp_ns=stamp, received_ns=stamp)) \
        is SampleVerdict.DUPLICATE
    held = loop.tick(stamp + MS // 2)
    assert held.kind is ActionKind.HOLD
    np.testing.assert_array_equal(held.u, loop.state.last_u)
    # an older stamp (within the timeout): out of order, rejected
    assert loop.on_sample(robot.sample(stamp_ns=stamp - 3 * MS, received_ns=stamp)) \
        is SampleVerdict.OUT_OF_ORDER
    assert loop.tick(stamp + MS).kind is ActionKind.HOLD
    assert loop.state.counters.steps == steps
    assert loop.state.counters.duplicates == 1 and loop.state.counters.out_of_order == 1
    # a rejected sample does not feed the watchdog: only old stamps arrive -> stale
    for i in range(1, 80):
        loop.on_sample(robot.sample(stamp_ns=stamp - MS, received_ns=stamp + i * MS))
        last = loop.tick(stamp + i * MS)
    assert last.kind is ActionKind.SAFE


def test_zero_stamps_select_the_receive_time_or_are_rejected():
    cfg = make_config()
    robot = FakeRobot(cfg)
    # auto: two unstamped samples in a row -> receive time for this activation
    loop = active_loop(cfg)
    kinds, times = [], []
    for k in range(6):
        loop.on_sample(robot.sample(stamp_ns=0, received_ns=(k + 7) * MS))
        action = loop.tick((k + 7) * MS)
        kinds.append(action.kind)
        times.append(action.t)
        robot.apply(action)
    assert loop.state.stamp_mode.value == 'receive'
    # the second sample starts the receive-time base and primes; steps follow
    assert kinds[2:] == [ActionKind.STEP] * 4
    np.testing.assert_allclose(times[2:], [0.001, 0.002, 0.003, 0.004], atol=1e-15)
    # auto with stamped samples (a simulator's first stamp is 0): a later zero
    # stamp is bad input
    loop = active_loop(cfg)
    for k in range(3):
        loop.on_sample(robot.sample(stamp_ns=k * MS, received_ns=k * MS))
        loop.tick(k * MS)
    assert loop.state.stamp_mode.value == 'header'
    assert loop.on_sample(robot.sample(stamp_ns=0, received_ns=3 * MS)) \
        is SampleVerdict.ZERO_STAMP
    assert loop.state.counters.zero_stamps == 1
    # header mode: zero stamps are always rejected, so nothing is ever stepped
    loop = active_loop(make_config(**{'loop.stamp_source': 'header'}))
    for k in range(80):
        loop.on_sample(robot.sample(stamp_ns=0, received_ns=k * MS))
        action = loop.tick(k * MS)
    assert action.kind is ActionKind.NONE
    assert loop.state.counters.steps == 0 and loop.state.counters.zero_stamps == 80


def test_robot_clock_restart_continues_the_law_time_and_restarts_the_law_bumplessly():
    cfg = make_config()
    robot = FakeRobot(cfg)
    loop = active_loop(cfg)
    run(loop, robot, 500, offset_ns=1000 * MS)     # stamps 1.0 .. 1.499 s
    last_t = loop.state.law_ns
    last_u = loop.state.last_u.copy()
    # the driver restarts: stamps begin again near zero (far beyond the timeout)
    now = robot.k * MS + 1000 * MS
    actions = []
    for i in range(2):
        assert loop.on_sample(robot.sample(stamp_ns=(3 + i) * MS, received_ns=now + i * MS)) \
            is SampleVerdict.ACCEPTED
        actions.append(loop.tick(now + i * MS))
        robot.apply(actions[-1])
    assert loop.state.counters.rebases == 1
    # the first sample on the new time base primes the delay line (publishing
    # nothing), the second steps; law time goes on, never back to 0
    assert [a.kind for a in actions] == [ActionKind.NONE, ActionKind.STEP]
    assert loop.state.law_ns == last_t + 2 * MS
    # bumpless: the restart keeps u_prev = the torque being applied
    assert np.max(np.abs(actions[1].u - last_u)) < 3.0


def gap_run(max_gap_periods):
    """300 steps, a 0.1 s stall of the controller, then 2 steps; return (actions, true qd)."""
    cfg = make_config(**{'safety.joint_state_timeout': 1.0,
                         'loop.max_gap_periods': max_gap_periods})
    robot = FakeRobot(cfg)
    loop = active_loop(cfg)
    run(loop, robot, 300)
    held = loop.state.last_u.copy()
    for _ in range(100):            # the robot goes on under the last command
        robot.apply(held)
    actions, true_qd = [], []
    for _ in range(2):
        loop.on_sample(robot.sample(received_ns=robot.k * MS))
        actions.append(loop.tick(robot.k * MS))
        true_qd.append(robot.qd.copy())
        robot.apply(actions[-1])
    return loop, actions, true_qd


def test_a_gap_of_many_periods_restarts_the_law_instead_of_differencing_across_it():
    loop, actions, true_qd = gap_run(10)
    assert loop.state.counters.gaps == 1
    # the first sample after the gap primes the delay line (the command from before
    # the gap is not re-sent), the second steps with the velocity of the two fresh
    # samples and no acceleration estimate
    assert [a.kind for a in actions] == [ActionKind.NONE, ActionKind.STEP]
    d = actions[1].result.diagnostics
    np.testing.assert_allclose(d['qd_est'], true_qd[1], rtol=0.02)
    np.testing.assert_array_equal(d['acc_est'], [0.0, 0.0])
    # without the rule the law differences across the gap: the velocity is the
    # 0.1 s average, far from the true one
    loop, actions, true_qd = gap_run(10 ** 6)
    assert actions[0].kind is ActionKind.STEP and loop.state.counters.gaps == 0
    err = np.abs(actions[0].result.diagnostics['qd_est'] - true_qd[0]) / np.abs(true_qd[0])
    assert np.all(err > 0.4)


def chattering(actions):
    u = np.array([a.u for a in actions if a.kind is ActionKind.STEP])
    return np.abs(np.diff(u, axis=0)).sum(axis=0) / (len(u) * 1e-3)


def test_stamp_jitter_is_not_fed_to_the_finite_differences():
    cfg = make_config(**{'simulation.duration': 3.0})
    rng = np.random.default_rng(3)
    jitter = rng.uniform(-0.3 * MS, 0.3 * MS, size=3000)   # +-0.3 ms on 1 kHz stamps
    clean = run(active_loop(cfg), FakeRobot(cfg), 3000)
    loop = active_loop(cfg)
    noisy = run(loop, FakeRobot(cfg), 3000, jitter=jitter)
    # once the grid is found, the law advances by exactly one period per sample
    law_t = np.array([a.t for a in noisy[300:]])
    np.testing.assert_allclose(np.diff(law_t), 1e-3, rtol=0.0, atol=1e-12)
    assert loop._grid.on_grid
    # the criterion: chattering within 1.5x of the jitter-free run
    assert np.all(chattering(noisy) <= 1.5 * chattering(clean))
    # with the rule off, the jitter reaches the law and the torque chatters
    off = make_config(**{'simulation.duration': 3.0, 'loop.jitter_tolerance': 0.0})
    raw = run(active_loop(off), FakeRobot(off), 3000, jitter=jitter)
    assert np.any(chattering(raw) > 3.0 * chattering(clean))


def run_lossy(cfg, steps, jitter, lost):
    """Like :func:`run`, but the samples flagged in ``lost`` never arrive."""
    robot, loop = FakeRobot(cfg), active_loop(cfg)
    actions = []
    for k in range(steps):
        if not lost[k]:
            loop.on_sample(robot.sample(stamp_ns=k * MS + int(jitter[k]), received_ns=k * MS))
        action = loop.tick(k * MS)
        actions.append(action)
        robot.apply(action)
    return actions


def test_jitter_and_lost_samples_together():
    # Lost samples alone change the law's intervals (2 L now and then); the jitter on
    # top must not add to that.
    cfg = make_config(**{'simulation.duration': 3.0})
    rng = np.random.default_rng(5)
    jitter = rng.uniform(-0.3 * MS, 0.3 * MS, size=3000)
    lost = rng.random(3000) < 0.05
    clean = run_lossy(cfg, 3000, np.zeros(3000), lost)
    noisy = run_lossy(cfg, 3000, jitter, lost)
    assert np.all(chattering(noisy) <= 1.5 * chattering(clean))


def test_a_driver_at_another_rate_keeps_its_real_intervals():
    cfg = make_config()
    loop = active_loop(cfg)
    robot = FakeRobot(cfg)
    period = int(1.43 * MS)           # a 700 Hz driver under a 1 kHz control period
    times = []
    for k in range(200):
        loop.on_sample(robot.sample(stamp_ns=k * period, received_ns=k * period))
        action = loop.tick(k * period)
        times.append(action.t)
        robot.apply(action)
    assert not loop._grid.on_grid
    # (the grid is assumed at start and left once 20 intervals disagree with it)
    np.testing.assert_allclose(np.diff(times[50:]), 1.43e-3, atol=1e-9)


def test_an_encoder_wrap_is_rejected_and_latches_a_fault_until_reset():
    cfg = make_config()
    robot = FakeRobot(cfg)
    loop = active_loop(cfg)
    run(loop, robot, 200)
    wrapped = robot.q + np.array([2.0 * np.pi, 0.0])
    now = robot.k * MS
    kinds = []
    for i in range(5):
        verdict = loop.on_sample(robot.sample(q=wrapped, stamp_ns=now + i * MS,
                                              received_ns=now + i * MS))
        assert verdict is SampleVerdict.IMPLAUSIBLE
        kinds.append(loop.tick(now + i * MS).kind)
    # two rejected samples are held (the watchdog has not tripped), the third latches
    assert kinds[:2] == [ActionKind.HOLD, ActionKind.HOLD]
    assert kinds[2:] == [ActionKind.SAFE] * 3
    assert 'implausible' in loop.status(now + 5 * MS).message
    # a single glitch after the reset is rejected without a fault
    assert loop.request_reset()
    # the next samples are taken as the new position: the first primes, then steps
    for i, kind in ((6, ActionKind.NONE), (7, ActionKind.STEP)):
        loop.on_sample(robot.sample(q=wrapped, stamp_ns=now + i * MS, received_ns=now + i * MS))
        assert loop.tick(now + i * MS).kind is kind
    glitch = wrapped + np.array([0.0, 1.5])
    assert loop.on_sample(robot.sample(q=glitch, stamp_ns=now + 8 * MS,
                                       received_ns=now + 8 * MS)) is SampleVerdict.IMPLAUSIBLE
    assert loop.state.fault is None


def test_external_fault_holds_the_safe_effort_until_cleared():
    cfg = make_config()
    robot = FakeRobot(cfg)
    loop = active_loop(cfg)
    run(loop, robot, 50)
    loop.set_external_fault('2 publishers on /joint_states')
    loop.on_sample(robot.sample(received_ns=robot.k * MS))
    assert loop.tick(robot.k * MS).kind is ActionKind.SAFE
    loop.set_external_fault(None)
    robot.apply(np.zeros(2))
    loop.on_sample(robot.sample(received_ns=robot.k * MS))
    assert loop.tick(robot.k * MS).kind is ActionKind.STEP


def test_deactivate_and_activate_restart_the_reference_and_are_bumpless():
    cfg = make_config()
    robot = FakeRobot(cfg)
    loop = active_loop(cfg)
    run(loop, robot, 400)
    loop.deactivate()
    safe = loop.safe_action('deactivated')
    assert safe.kind is ActionKind.SAFE and np.all(safe.u == 0.0)
    assert loop.tick(robot.k * MS).kind is ActionKind.NONE     # stopped
    robot.apply(safe.u)
    loop.activate()
    actions = []
    for _ in range(2):
        loop.on_sample(robot.sample(received_ns=robot.k * MS))
        actions.append(loop.tick(robot.k * MS))
        robot.apply(actions[-1])
    # the first sample after activation primes (nothing published), the law then
    # steps with the reference restarted: anchored again at that first sample
    assert actions[0].kind is ActionKind.NONE
    assert actions[1].kind is ActionKind.STEP and actions[1].t == 0.001
    # bumpless: u(t - L) of the first step is the safe torque that was applied
    assert np.all(loop.controller.snapshot()['uprev'] == actions[1].u)


def test_reset_keeps_the_applied_torque():
    # ~/reset on a law with memory (observer, auxiliary system, adaptive bound):
    # the next command continues from the applied torque instead of jumping.
    cfg = make_config()
    robot = FakeRobot(cfg)
    loop = active_loop(cfg)
    run(loop, robot, 600)
    deltas = np.abs(np.diff([a.u for a in run(loop, robot, 50)], axis=0)).max()
    before = loop.state.last_u.copy()
    assert loop.request_reset()
    after = run(loop, robot, 1)[0]
    jump = np.max(np.abs(after.u - before))
    # the first command after the reset moves no more than 3x the largest
    # per-period change of the 50 periods before it
    assert jump <= 3.0 * deltas + 1e-9
    # a cold start from the same measurement (u_prev = 0) would jump by the full torque
    assert np.max(np.abs(before)) > 3.0 * deltas


def test_lockstep_answers_each_stamp_once_and_resends_repeats():
    cfg = make_config(**{'loop.lockstep': True})
    robot = FakeRobot(cfg)
    loop = active_loop(cfg)
    answers = []
    for _ in range(20):
        loop.on_sample(robot.sample())
        a = loop.tick(0)
        answers.append(a)
        robot.apply(a.u)
    assert all(a.kind is ActionKind.STEP for a in answers)
    assert [a.stamp_ns for a in answers] == [k * MS for k in range(20)]
    last = answers[-1]
    loop.on_sample(robot.sample(stamp_ns=last.stamp_ns))          # the sim re-sends
    again = loop.tick(0)
    assert again.kind is ActionKind.RESEND and again.stamp_ns == last.stamp_ns
    np.testing.assert_array_equal(again.u, last.u)
    loop.on_sample(robot.sample(stamp_ns=last.stamp_ns - 5 * MS))  # older: dropped
    assert loop.tick(0).kind is ActionKind.NONE
    assert loop.tick(0).kind is ActionKind.NONE                     # mailbox empty
    assert loop.state.counters.steps == 20
    # lock-step equals the offline simulation
    ref = simulate(cfg, duration=0.02)
    np.testing.assert_allclose([a.u for a in answers], ref.u, rtol=0.0, atol=1e-12)


def test_lockstep_answers_with_the_safe_effort_when_inactive():
    cfg = make_config(**{'loop.lockstep': True})
    robot = FakeRobot(cfg)
    loop = ControlLoop(cfg)
    loop.on_sample(robot.sample())
    action = loop.tick(0)
    assert action.kind is ActionKind.SAFE and action.stamp_ns == 0


def test_sample_trigger_steps_on_arrival_and_rate_limits():
    cfg = make_config(**{'loop.trigger': 'sample'})
    robot = FakeRobot(cfg)
    loop = active_loop(cfg)
    loop.on_sample(robot.sample(received_ns=0))
    assert loop.tick(0, from_sample=True).kind is ActionKind.NONE     # primes
    loop.on_sample(robot.sample(stamp_ns=MS, received_ns=MS))
    assert loop.tick(MS, from_sample=True).kind is ActionKind.STEP
    # a sample only 0.2 ms later is not stepped (rate limit)
    loop.on_sample(robot.sample(stamp_ns=MS + MS // 5, received_ns=MS + MS // 5))
    assert loop.tick(MS + MS // 5, from_sample=True).kind is ActionKind.NONE
    # a timer tick does not re-publish a held command in sample mode
    assert loop.tick(MS + MS // 2).kind is ActionKind.NONE
    loop.on_sample(robot.sample(stamp_ns=2 * MS, received_ns=2 * MS))
    assert loop.tick(2 * MS, from_sample=True).kind is ActionKind.STEP
    # the watchdog still runs on the timer ticks
    assert loop.tick(2 * MS + 60 * MS).kind is ActionKind.SAFE


def test_step_failure_gives_the_safe_effort():
    cfg = make_config()
    robot = FakeRobot(cfg)
    loop = active_loop(cfg)
    run(loop, robot, 5)
    bad = robot.sample(received_ns=robot.k * MS)
    bad = Sample(q=np.array([np.nan, 0.0]), qd=None, effort=None, stamp_ns=bad.stamp_ns,
                 received_ns=bad.received_ns)
    loop.state.latest = None      # bypass the plausibility check to reach the law
    loop.on_sample(bad)
    action = loop.tick(robot.k * MS)
    assert action.kind is ActionKind.SAFE and 'control step failed' in action.reason
    assert loop.state.counters.step_errors == 1


def gain_change(ramp_time, key='gains.k1', value=(8.0, 8.0)):
    """Run 2.1 s, change one gain (K1 from 2 to 8 1/s); return (own per-period change, after)."""
    cfg = make_config(**{'safety.gain_ramp_time': ramp_time, 'simulation.duration': 4.0})
    robot = FakeRobot(cfg)
    loop = active_loop(cfg)
    run(loop, robot, 2000)
    own = np.abs(np.diff([a.u for a in run(loop, robot, 100)], axis=0)).max()
    prev = loop.state.last_u.copy()
    value = list(value) if isinstance(value, tuple) else value
    loop.request_update(loop.config.with_params({key: value}))
    after = np.array([a.u for a in run(loop, robot, 300)])
    np.testing.assert_array_equal(getattr(loop.controller.params, key.split('.')[1]), value)
    assert not loop.ramping
    return own, np.abs(np.diff(np.vstack([prev[None], after]), axis=0)).max()


def test_gain_changes_are_ramped_in_without_a_torque_step():
    own, ramped = gain_change(0.2)
    # ramped over 0.2 s, no period changes the torque more than the law did by itself
    assert ramped <= own
    # applied at once, the same change steps the torque by several N m (measured 9.7)
    _, at_once = gain_change(0.0)
    assert at_once > 10.0 * own


@pytest.mark.parametrize('key, value', [
    ('gains.k2', (80.0, 80.0)), ('gains.p1', (8.0, 8.0)), ('gains.p2', (1000.0, 1000.0)),
    ('gains.j', (10.0, 10.0)), ('gains.j', (200.0, 200.0)), ('gains.mbar', (0.4, 0.05)),
    ('gains.mbar', (0.15, 0.02)), ('gains.sigma', 5.0), ('gains.mu', 0.3),
    ('gains.beta', 0.1)])
def test_every_gain_of_the_proposed_law_is_ramped_in_without_a_torque_step(key, value):
    # (J to 200 went to 1.36x the law's own change before the observer state was
    # shifted with J, see BacksteppingTDE.set_params)
    own, ramped = gain_change(0.2, key, value)
    assert ramped <= own, (ramped, own)


def test_status_reports_the_achieved_rate():
    cfg = make_config()
    robot = FakeRobot(cfg)
    loop = active_loop(cfg)
    run(loop, robot, 1)                      # primes
    loop.status(0)
    run(loop, robot, 200)
    status = loop.status(200 * MS)
    assert status.level == 'OK'
    assert status.values['rate_hz'] == pytest.approx(1000.0)
    assert status.values['steps'] == 200


def test_a_slow_planner_thread_never_delays_the_steps_and_the_last_plan_stays():
    # Law anticipating with its planner in a thread whose solve blocks until released:
    # the loop keeps stepping at every tick, plans are counted late, the plan in force
    # stays, and once released the next plan is installed.
    import threading
    from tdectl_ros.core import load_config
    from tdectl_ros.core.planning.planner import compute_plan
    from pathlib import Path
    cfg = load_config(Path(__file__).resolve().parents[2] / 'config' / 'anticipating.yaml',
                      {'simulation.duration': 3.0})
    release, hang = threading.Event(), threading.Event()
    calls = []

    def slow(request):
        calls.append(request.request_id)
        if hang.is_set():                  # on time until the loop says, then it hangs
            release.wait(60.0)             # wall-clock bound of the hang (released below)
        return compute_plan(request)

    from tdectl_ros.core.planning.worker import PlannerWorker

    def thread(planning):
        worker = PlannerWorker(planning.offer, slow)
        worker.start()
        return worker

    loop = ControlLoop(cfg, planner=thread)
    try:
        loop.activate()
        robot = FakeRobot(cfg)
        law = loop.controller
        kinds, plans = [], []
        for k in range(2500):
            loop.on_sample(robot.sample(received_ns=k * MS))
            a = loop.tick(k * MS)
            kinds.append(a.kind)
            robot.apply(a)
            plans.append(None if law.state is None else law.state.plan)
            if k < 1500:                   # an on-time worker: wait for each plan
                loop.planner.wait_idle(60.0)
            elif k == 1500:
                hang.set()
        assert kinds[1:] == [ActionKind.STEP] * 2499     # every tick stepped
        stats = law.stats
        assert stats.late > 0 and stats.installed > 3
        hung = plans[-1]
        assert hung is not None and all(p is hung for p in plans[-500:])   # the last plan stays
        late = stats.late
        release.set()
        assert loop.planner.wait_idle(60.0)
        for k in range(2500, 2700):
            loop.on_sample(robot.sample(received_ns=k * MS))
            robot.apply(loop.tick(k * MS))
            loop.planner.wait_idle(60.0)
        assert law.state.plan is not hung and law.stats.installed > 3
        assert loop.status(2700 * MS).values['plans_late'] >= late
    finally:
        release.set()
        loop.close()
