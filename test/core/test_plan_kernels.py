"""
The step kernels of law ``anticipating`` (core/plan_kernels.py): the same numbers on every path.

A real-time node steps one robot through one compiled call (``Controller.step``:
the inputs checked, the reference and the plan evaluated, the tracker, the log);
``tdectl simulate`` through ``step_arrays`` (numpy around the kernels); the python
backend runs the same kernels on CPython.  All three must give the same torques,
plan offsets and logs, to the bit, on a run with plans and with a step reference
(plans with jumps); the plan's evaluation must match the planner's vectorised
:func:`evaluate_plan`; a refused sample changes nothing.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tdectl_ros import core
from tdectl_ros.core import load_config, plan_kernels as PK, simulate
from tdectl_ros.core.backend import is_cached, numba_available
from tdectl_ros.core.build import build_controller
from tdectl_ros.core.errors import CoreError
from tdectl_ros.core.laws import get_law
from tdectl_ros.core.laws.anticipating import pack_plan, TRACKER
from tdectl_ros.core.planning.planner import evaluate_plan

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'anticipating.yaml'
STEP = {'reference.type': 'step', 'reference.offset': [0.3, 0.6],
        'reference.step_height': [0.5, -0.5], 'reference.step_time': 2.5,
        'simulation.q0': [0.3, 0.6]}
needs_numba = pytest.mark.skipif(not numba_available(), reason='numba is not installed')


def _replay(cfg, backend, fused, duration):
    """Step a fresh controller on a simulated run's samples: torques, offsets, plans, logs."""
    run = simulate(cfg, duration=duration, backend='numba' if numba_available() else 'python')
    ctrl = build_controller(cfg, backend=backend)
    ctrl.reset(run.t[0], run.q[0], np.zeros(2), u_prev=np.zeros(2))
    taus, offsets, plans = [], [], []
    for k in range(1, run.t.size):
        if fused:
            res = ctrl.step(run.t[k], run.q[k], None, run.u[k - 1])
        else:
            yd, ydd, yddd = ctrl.reference.evaluate(run.t[k])
            res = ctrl.step_arrays(run.t[k], run.q[k], None, yd, ydd, yddd, run.u[k - 1])
        taus.append(res.tau_cmd.copy())
        offsets.append(np.array(res.diagnostics['plan_offset']))
        if ctrl.state.plan is not None and (not plans or plans[-1] is not ctrl.state.plan):
            plans.append(ctrl.state.plan)
    st = ctrl.state
    logs = [a[:st.log_len].copy() for a in (st.log_t, st.log_u, st.log_a, st.log_q, st.log_qd)]
    assert st.log_head == st.log_len            # not wrapped: the cells in time order
    return ctrl, np.array(taus), np.array(offsets), plans, logs, run


def _expected_cells(run, grid):
    """
    Return the cells the law must have logged, computed here from the samples (numpy).

    Step k (from 1) adds, from its third step on, the state at t_{k-1}: the position, the
    centred velocity and acceleration, and the mean of the two reported torques around it.
    """
    t, q, u = run.t, run.q, run.u
    k = np.arange(3, t.size)
    h1, h2 = t[k] - t[k - 1], t[k - 1] - t[k - 2]
    acc = ((q[k] - q[k - 1]) / h1[:, None] - (q[k - 1] - q[k - 2]) / h2[:, None]) \
        * (2.0 / (h1 + h2))[:, None]
    vel = (q[k] - q[k - 2]) / (h1 + h2)[:, None]
    torque = (u[k - 2] + u[k - 1]) * 0.5
    cell = np.floor((t[k - 1] - t[0]) / grid + 1e-9)
    done = np.unique(cell)[:-1]                  # the last cell is still open
    out = [np.array([np.mean(x[cell == c], axis=0) for c in done])
           for x in (t[k - 1], torque, acc, q[k - 1], vel)]
    return out


@needs_numba
@pytest.mark.parametrize('case', ['paper', 'step'])
def test_the_fused_step_equals_the_numpy_path_and_the_python_backend(case):
    cfg = load_config(CONFIG, STEP if case == 'step' else None)
    duration = 3.5 if case == 'step' else 3.0      # plans over the step from ~1.9 s
    fused, tau_f, off_f, plans, logs_f, run = _replay(cfg, 'numba', True, duration)
    assert fused._fused is not None and fused.backend == 'numba'
    assert len(plans) > 20
    assert np.max(np.abs(off_f)) > 0.02              # the plans move the reference
    for backend in ('numba', 'python'):
        ctrl, tau, off, _, logs, _ = _replay(cfg, backend, False, duration)
        np.testing.assert_array_equal(tau, tau_f)
        np.testing.assert_array_equal(off, off_f)
        for a, b in zip(logs, logs_f):
            np.testing.assert_array_equal(a, b)
        assert ctrl.stats.installed == fused.stats.installed > 20
    expected = _expected_cells(run, cfg.anticipation.grid)
    assert expected[0].size > 250
    for got, want in zip(logs_f, expected):
        np.testing.assert_allclose(got.reshape(want.shape), want, rtol=1e-12, atol=1e-9)


def _plans_with_jumps():
    """
    Return plans of a run, and the same with reference jumps.

    The planner adds jumps only where it trusts the region after the jump, which a
    short run does not reach.
    """
    cfg = load_config(CONFIG, STEP)
    _, _, _, plans, _, _ = _replay(cfg, 'python', False, 3.0)
    plans = [p for p in plans if np.any(p.w)][-4:]
    out = list(plans)
    for plan in plans:
        t0, t1 = plan.t_start, plan.t_start + plan.edges[-1]
        jumps = (((t0 + 0.3 * (t1 - t0), 0.5, 0.0), (t0 + 0.6 * (t1 - t0), -0.2, 0.4)),
                 ((t0 + plan.edges[3], -0.5, 0.0),))
        out.append(replace(plan, jumps=(jumps,)))
    return out


def test_plan_eval_matches_the_planners_evaluation():
    plans = _plans_with_jumps()
    assert len(plans) == 8
    for plan in plans:
        packed = pack_plan(plan)
        edges = plan.edges
        # before, at and inside every cell boundary, and after the last
        inner = edges[:-1] + 0.37 * np.diff(edges)
        t = plan.t_start + np.concatenate([[-0.01, -2e-9], edges, inner, [edges[-1] + 0.001]])
        e_ref, ed_ref, w_ref = evaluate_plan(plan, t)
        m = plan.e.shape[0] * plan.e.shape[1]
        for k, tk in enumerate(t):
            e, ed, w = np.full(m, np.nan), np.full(m, np.nan), np.full(m, np.nan)
            j = PK.plan_eval(packed, float(tk), m, e, ed, w)
            if j < 0:
                assert np.all(e_ref[..., k] == 0.0) and np.all(w_ref[..., k] == 0.0)
                assert np.all(np.isnan(e))               # nothing written outside the plan
                continue
            assert 0 <= j < plan.w.shape[-1]
            np.testing.assert_allclose(e, e_ref[..., k].ravel(), rtol=0, atol=1e-12)
            np.testing.assert_allclose(ed, ed_ref[..., k].ravel(), rtol=0, atol=1e-12)
            np.testing.assert_array_equal(w, w_ref[..., k].ravel())
    assert np.array_equal(pack_plan(None), [0.0])


@needs_numba
def test_a_refused_sample_changes_nothing():
    cfg = load_config(CONFIG)
    ctrl = _replay(cfg, 'numba', True, 1.0)[0]
    st = ctrl.state
    before = (st.A.copy(), st.V.copy(), st.log_u.copy(), ctrl.tracker.state_vector())
    t_last = st.t_1
    for t, q, um in ((t_last + 1e-3, [np.nan, 0.0], [0.0, 0.0]),
                     (t_last + 1e-3, [0.1, 0.2], [np.inf, 0.0]),
                     (t_last, [0.1, 0.2], [0.0, 0.0])):             # not after the last
        with pytest.raises(CoreError):
            ctrl.step(t, np.array(q), None, np.array(um))
        after = (st.A, st.V, st.log_u, ctrl.tracker.state_vector())
        for a, b in zip(before, after):
            np.testing.assert_array_equal(a, b)


def test_the_cache_records_the_fused_step_of_the_law():
    # A node loads the law's kernels at configure only when the cache records all of them:
    # the tracker's step, the bound step and this law's own entries (group anticipate).
    spec = get_law('anticipating')
    assert spec.kernel_groups == ('anticipate',)
    tag = core.backend._law_tag(TRACKER.kernel.step)
    units = core.backend._units((TRACKER.kernel.step,), ('step',) + spec.kernel_groups)
    assert units == ('group-step', 'group-anticipate', f'law-{tag}', f'step-{tag}',
                     f'anticipate-{tag}')
    if not numba_available():
        assert not is_cached((TRACKER.kernel.step,), ('step', 'anticipate'))


@needs_numba
def test_a_warm_cache_holds_everything_the_law_switches_to():
    # What a controller node does with law anticipating: the cache is filled by a child
    # (python -m tdectl_ros.core.warm, as BackgroundCompile runs it), then the node checks
    # the records and loads the kernels at configure, where no loop runs.  The switch to
    # numba and the steps after it must then load and compile nothing more in the node's
    # process (a load there would stall its loop for ~0.1 s, a compile for seconds).
    import subprocess
    import sys
    env = {**__import__('os').environ, 'TDECTL_NUMBA': '1'}
    subprocess.run([sys.executable, '-m', 'tdectl_ros.core.warm', '--law', 'anticipating',
                    '--group', 'step'], check=True, timeout=900, env=env,
                   stdout=subprocess.DEVNULL)
    code = f"""
import numpy as np
from tdectl_ros.core import backend, build_controller, load_config
kernels = backend.BackgroundCompile(('anticipating',),
                                    ('step',) + {get_law('anticipating').kernel_groups!r})
assert kernels.cached(), 'the records of the warm-up are missing'
kernels.load()
loaded = set(backend._COMPILED)
ctrl = build_controller(load_config({str(CONFIG)!r}), backend='python')
ctrl.switch_backend('numba')
ctrl.reset(0.0, np.array([0.55, 0.55]))
for k in range(1, 700):
    ctrl.step(k * 1e-3, np.array([0.55, 0.55]), None, np.zeros(2))
assert ctrl.backend == 'numba' and ctrl._fused is not None
assert set(backend._COMPILED) == loaded, set(backend._COMPILED) - loaded
print('compiled here:', backend.compiled_anything())
"""
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=600, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == 'compiled here: False'
