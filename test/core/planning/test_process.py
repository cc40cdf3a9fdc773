"""
The planner in a process of its own: the same plans as inline, and a lost planner survived.

The timing is made deterministic where the numbers are compared: the test waits for each
plan where a real loop would go on (``wait_idle``).  Where the planner is killed, only
what must hold whenever the loss happens is asserted.
"""

import os
import signal
import time

import numpy as np

from tdectl_ros.core.planning.planner import MODE_FALLBACK
from tdectl_ros.core.planning.process import PlannerProcess

WAIT = 120.0       # s: a child importing numpy on a loaded machine; returns when done


def _process(law, **kwargs):
    return PlannerProcess(law.planning.offer, on_lost=law.planning.planner_lost,
                          on_restored=law.planning.planner_restored, **kwargs)


def test_plans_from_the_process_are_the_inline_plans(paper_cfg, make_loop):
    inline = make_loop(paper_cfg)
    remote = make_loop(paper_cfg, inline=False)
    with _process(remote.law) as planner:
        assert planner.wait_ready(WAIT)
        for _ in range(2500):
            inline.step()
            req = remote.step()
            if req is not None:
                planner.submit(req)
                assert planner.wait_idle(WAIT)       # on time: done before install
        assert planner.completed == remote.law.stats.requests
        # most requests named their previous plan (the child's own) instead of sending it
        assert planner.previous_by_id > planner.completed // 2
        timing = planner.timing()
    # one row per answer: the round trip holds the child's wall time, which holds its
    # CPU time (process_time can run a little ahead of perf_counter: a tolerance)
    assert timing.shape == (planner.completed, 3)
    assert np.all(timing[:, 0] >= timing[:, 1]) and np.all(timing[:, 2] > 0.0)
    assert np.all(timing[:, 2] <= timing[:, 1] + 1e-3)
    assert remote.law.stats.installed == inline.law.stats.installed >= 30
    assert remote.law.stats.late == 0
    np.testing.assert_array_equal(remote.torques, inline.torques)
    assert np.any(remote.law.state.plan.w)              # plans did shape the reference


def _run_until(loop, planner, predicate, steps, offsets):
    for _ in range(steps):
        req = loop.step()
        offsets.append(loop.results[-1].diagnostics['plan_offset'].copy())
        if req is not None:
            planner.submit(req)
            planner.wait_idle(5.0)       # bounded: a dead or stopped child never answers
        if predicate():
            return True
    return predicate()


def test_a_killed_planner_is_survived_bumplessly_and_restarted(paper_cfg, make_loop):
    loop = make_loop(paper_cfg, inline=False)
    law = loop.law
    offsets = []
    with _process(law, restart_delay=0.2) as planner:
        assert planner.wait_ready(WAIT)
        # until the plans shape the reference (anticipation active, t > 2.5 s)
        assert _run_until(loop, planner, lambda: loop.k >= 2500, 2500, offsets)
        assert law.stats.installed > 10 and np.any(law.state.plan.w)
        before = np.abs(np.diff(np.array(offsets), axis=0)).max()
        du_before = np.abs(np.diff(loop.torques, axis=0))[-1000:].max()
        pid = planner.pid
        os.kill(pid, signal.SIGKILL)
        deadline = time.monotonic() + WAIT
        while planner.losses == 0 and time.monotonic() < deadline:
            time.sleep(0.01)      # the receiver thread sees the child's death (EOF)
        assert planner.losses == 1 and law.state.lost
        assert 'killed by signal 9' in planner.last_error
        k_lost = len(offsets)
        # the next steps follow the return plan: continuous, back to yd
        for _ in range(1200):
            loop.step()
            offsets.append(loop.results[-1].diagnostics['plan_offset'].copy())
            if planner.restarts:
                break
        after = np.array(offsets[k_lost - 1:])
        assert np.abs(np.diff(after, axis=0)).max() <= before * 1.5 + 1e-9
        du_after = np.abs(np.diff(loop.torques, axis=0))[k_lost - 1:].max()
        assert du_after <= 1.5 * du_before, (du_after, du_before)
        modes = loop.results[-1].diagnostics['anticipation_mode']
        assert np.all(modes == MODE_FALLBACK) or planner.restarts
        # the planner comes back and the law plans again
        assert planner.wait_ready(WAIT) and planner.restarts == 1
        installed = law.stats.installed
        assert _run_until(loop, planner, lambda: law.stats.installed > installed + 2, 3000,
                          offsets)
        assert not law.state.lost


def test_a_hung_planner_is_killed_and_counted(paper_cfg, make_loop):
    loop = make_loop(paper_cfg, inline=False)
    law = loop.law
    with _process(law, hang_timeout=0.5, max_restarts=0) as planner:
        assert planner.wait_ready(WAIT)
        os.kill(planner.pid, signal.SIGSTOP)          # alive, but it answers nothing
        offsets = []
        deadline = time.monotonic() + WAIT
        while planner.losses == 0 and time.monotonic() < deadline:
            _run_until(loop, planner, lambda: planner.losses > 0, 50, offsets)
        assert planner.losses == 1 and law.state.lost
        assert 'answered no request for 0.5 s' in planner.last_error
        assert planner.pid is None and planner.restarts == 0
        steps = loop.k
        for _ in range(100):                           # the law goes on without plans
            assert loop.step() is None
        assert loop.k == steps + 100
        assert law.stats.requests == law.stats.installed + law.stats.late


def _late_then_next(loop):
    """Run until plans shape the reference, then make one plan late; return the requests."""
    from tdectl_ros.core.planning.planner import compute_plan
    while True:
        req = loop.step()
        if req is not None:
            loop.law.planning.offer(compute_plan(req))
            if loop.k > 2500:
                break
    late = loop.step()
    while late is None:
        late = loop.step()
    in_force = loop.law.state.plan
    while loop.k <= late.install_step:
        assert loop.step() is None
    late_plan = compute_plan(late)
    loop.law.planning.offer(late_plan)           # after its install step: dropped
    nxt = loop.step()
    while nxt is None:
        nxt = loop.step()
    return in_force, late_plan, nxt


def test_a_request_after_a_late_plan_continues_its_learning(paper_cfg, make_loop):
    # A late plan is dropped, but what it fitted is newer than the plan in force's: the next
    # request names it (learned) and the planner continues from its models instead of
    # fitting again; without it the request continues from the plan in force.
    from dataclasses import replace
    from tdectl_ros.core.planning.planner import compute_plan
    loop = make_loop(paper_cfg, inline=False)
    in_force, late_plan, nxt = _late_then_next(loop)
    assert loop.law.stats.late == 1
    assert nxt.previous is in_force and nxt.learned is late_plan
    plan = compute_plan(nxt)
    alone = compute_plan(replace(nxt, learned=None))
    m, m_late, m_alone = plan.models[0], late_plan.models[0], alone.models[0]
    m_force = in_force.models[0]
    fitted = [f for f in ('state', 'fourier') if getattr(m_late, f) is not getattr(m_force, f)]
    assert fitted                                       # the late plan fitted a model
    for f in fitted:      # with it: kept (or fitted anew now); without: never seen
        assert getattr(m, f) is getattr(m_late, f) or \
            getattr(m, f + '_time') > getattr(m_late, f + '_time')
        assert getattr(m_alone, f) is not getattr(m_late, f)
    assert m.state_time >= m_late.state_time and m.fourier_time >= m_late.fourier_time
    np.testing.assert_array_equal(plan.e[..., 0], alone.e[..., 0])   # from the plan in force
    # over the process the learned plan goes by id: the child's plan equals the inline one
    remote = make_loop(paper_cfg, inline=False)
    with _process(remote.law) as planner:
        assert planner.wait_ready(WAIT)
        k_late = None
        while True:
            req = remote.step()
            if req is None:
                continue
            if remote.k > 2500 and k_late is None:
                k_late = req                                 # answered after its install
                while remote.k <= req.install_step:
                    assert remote.step() is None
                planner.submit(req)
                assert planner.wait_idle(WAIT)
                continue
            planner.submit(req)
            assert planner.wait_idle(WAIT)
            if k_late is not None:
                break
        assert req.learned is not None and req.learned.request_id == k_late.request_id
        assert remote.law.stats.late == 1
        np.testing.assert_array_equal(remote.law._newest.w, compute_plan(req).w)


def test_the_planner_runs_on_the_cpu_it_is_given_and_a_refused_cpu_is_said(
        paper_cfg, make_loop):
    cpu = max(os.sched_getaffinity(0))
    for wanted, placement, affinity in (
            (cpu, f'CPU {cpu}', {cpu}),
            (1 << 20, 'refused', os.sched_getaffinity(0))):    # no such CPU: the parent's set
        loop = make_loop(paper_cfg, inline=False)
        with _process(loop.law, cpu=wanted) as planner:
            assert planner.wait_ready(WAIT)
            assert placement in planner.placement, planner.placement
            assert os.sched_getaffinity(planner.pid) == affinity
            # and it plans: the requests are answered
            assert _run_until(loop, planner, lambda: planner.completed >= 3, 3000, [])


def test_the_child_imports_this_package_whatever_the_working_directory(
        paper_cfg, make_loop, tmp_path, monkeypatch):
    # python -m puts the working directory first on sys.path: a tdectl_ros there (a
    # checkout, a workspace) must not be what the child runs
    decoy = tmp_path / 'tdectl_ros'
    decoy.mkdir()
    (decoy / '__init__.py').write_text('raise SystemExit(7)\n')
    monkeypatch.chdir(tmp_path)
    loop = make_loop(paper_cfg, inline=False)
    with _process(loop.law) as planner:
        assert planner.wait_ready(WAIT), planner.last_error
        assert _run_until(loop, planner, lambda: planner.completed >= 2, 3000, [])
