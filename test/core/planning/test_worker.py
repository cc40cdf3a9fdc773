"""
Plan hand-over through :class:`PlannerWorker`.

Identical to inline planning when on time; the last plan kept and the late one counted
when not.

Timing is made deterministic with events: the test waits for the worker where a real loop
would simply go on, so no test depends on how fast the machine is.
"""

import threading

import numpy as np
import pytest

from tdectl_ros.core.planning.planner import compute_plan
from tdectl_ros.core.planning.worker import PlannerWorker
from tdectl_ros.core.simulate import simulate


def test_the_step_by_step_loop_is_the_simulator(paper_cfg, make_loop):
    loop = make_loop(paper_cfg)
    for _ in range(1500):
        loop.step()
    sim = simulate(paper_cfg, duration=1.5)
    np.testing.assert_array_equal(loop.torques, sim.u)


def test_worker_planning_on_time_equals_inline_planning(paper_cfg, make_loop):
    inline = make_loop(paper_cfg)
    threaded = make_loop(paper_cfg, inline=False)
    with PlannerWorker(threaded.law.planning.offer) as worker:
        for _ in range(2500):
            inline.step()
            req = threaded.step()
            if req is not None:
                worker.submit(req)
                assert worker.wait_idle(timeout=60.0)     # on time: done before install
    assert threaded.law.stats.installed == inline.law.stats.installed >= 30
    assert threaded.law.stats.late == 0
    np.testing.assert_array_equal(threaded.torques, inline.torques)
    assert np.any(threaded.law.state.plan.w)              # plans did shape the reference


def test_a_slow_plan_is_counted_late_and_the_last_plan_stays(paper_cfg, make_loop):
    started = threading.Event()
    release = threading.Event()
    slow = {}

    def solve(req):
        if req.request_id == slow.get('id'):
            started.set()
            assert release.wait(timeout=60.0)
        return compute_plan(req)

    loop = make_loop(paper_cfg, inline=False)
    law = loop.law
    with PlannerWorker(law.planning.offer, solve) as worker:
        # Plan on time until t = 2.5 s (the anticipation is active by then) ...
        while loop.k < 2500:
            req = loop.step()
            if req is not None:
                worker.submit(req)
                assert worker.wait_idle(timeout=60.0)
        # ... then the next request's planner does not finish in time.
        while True:
            req = loop.step()
            if req is not None:
                break
        in_force = law.state.plan
        installed = law.stats.installed
        slow['id'] = req.request_id
        worker.submit(req)
        assert started.wait(timeout=60.0)                 # the worker is inside solve()
        steps_before = loop.k
        while loop.k <= req.install_step:                 # the loop keeps its pace
            assert loop.step() is None
        assert loop.k - steps_before == req.install_step - req.step
        assert law.stats.late == 1
        assert law.stats.installed == installed
        assert law.state.plan is in_force                 # the last plan is still used
        # The plan in force is what the tracker followed at the install step.
        t = (loop.k - 1) * loop.L
        j = int(np.floor((t - in_force.t_start) / in_force.grid + 1e-9))
        assert 0 <= j < in_force.w.shape[-1]
        np.testing.assert_array_equal(loop.results[-1].diagnostics['tau_plan'],
                                      in_force.tau[0, :, j])
        # The stale plan arrives after its install step: offered, never installed.
        release.set()
        assert worker.wait_idle(timeout=60.0)
        assert law._offered[0].request_id == req.request_id
        while True:
            nxt = loop.step()
            if nxt is not None:
                break
        worker.submit(nxt)
        assert worker.wait_idle(timeout=60.0)
        while loop.k <= nxt.install_step:
            loop.step()
        assert law.state.plan.request_id == nxt.request_id
        assert law.stats.late == 1 and law.stats.installed == installed + 1
        assert worker.completed >= law.stats.installed + 1 and worker.failed == 0


def test_a_failing_planner_is_counted_and_the_thread_goes_on(paper_cfg, make_loop):
    def solve(req):
        raise ArithmeticError('planner failed')

    loop = make_loop(paper_cfg, inline=False)
    with PlannerWorker(loop.law.planning.offer, solve) as worker:
        while loop.law.stats.requests < 2:
            req = loop.step()
            if req is not None:
                worker.submit(req)
                assert worker.wait_idle(timeout=60.0)
        while loop.law.state.pending is not None:
            loop.step()
    assert worker.failed == 2 and isinstance(worker.last_error, ArithmeticError)
    assert loop.law.stats.late == 2 and loop.law.state.plan is None


def test_a_reset_ignores_a_plan_for_a_request_before_it(paper_cfg, make_loop):
    loop = make_loop(paper_cfg, inline=False)
    while True:
        req = loop.step()
        if req is not None:
            break
    stale = compute_plan(req)
    loop.law.reset(loop.k * loop.L, loop.q)
    loop.law.planning.offer(stale)
    for _ in range(1000):
        new = loop.step()
        if new is not None:
            assert new.request_id > req.request_id       # ids are unique over resets
            loop.law.planning.offer(compute_plan(new))
    assert loop.law.state.plan is not None and loop.law.state.plan is not stale


def test_submit_after_stop_is_an_error(paper_cfg, make_loop):
    worker = PlannerWorker(lambda plan: None)
    worker.start()
    worker.stop()
    with pytest.raises(RuntimeError, match='stopped'):
        worker.submit(object())
