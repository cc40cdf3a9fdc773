"""The controller that runs a law's kernel: results, state, parameters, errors, backend switch."""

import numpy as np
from oracles import build_oracle
import pytest

from tdectl_ros.core import build_controller, DIAGNOSTIC_SIGNALS
from tdectl_ros.core.backend import numba_module
from tdectl_ros.core.errors import ShapeError, TimingError
from tdectl_ros.core.laws import law_params


BACKENDS = ('python', 'numba') if numba_module() is not None else ('python',)


@pytest.fixture(params=BACKENDS)
def fast_backend(request):
    return request.param


def test_a_kept_result_is_never_overwritten(recommended, fast_backend):
    ctrl = build_controller(recommended, backend=fast_backend)
    ctrl.reset(0.0, [0.55, 0.55])
    first = ctrl.step(0.0, [0.55, 0.55])
    kept = (first.tau_cmd.copy(), first.u.copy(), first.saturated.copy(),
            {k: v.copy() for k, v in first.diagnostics.items()})
    for k in range(1, 5):
        later = ctrl.step(k * 1e-3, [0.55 + 0.01 * k, 0.5])
        assert not np.shares_memory(later.u, first.u)
    np.testing.assert_array_equal(first.tau_cmd, kept[0])
    np.testing.assert_array_equal(first.u, kept[1])
    np.testing.assert_array_equal(first.saturated, kept[2])
    for name in DIAGNOSTIC_SIGNALS:
        np.testing.assert_array_equal(first.diagnostics[name], kept[3][name])


def test_diagnostics_behave_as_a_mapping(recommended, fast_backend):
    ctrl = build_controller(recommended.with_params({'law': 'tdc'}), backend=fast_backend)
    ctrl.reset(0.0, [0.5, 0.5])
    res = ctrl.step(0.0, [0.5, 0.5])
    assert tuple(res.diagnostics) == DIAGNOSTIC_SIGNALS
    assert set(dict(res.diagnostics)) == set(DIAGNOSTIC_SIGNALS)
    assert 'e2' in res.diagnostics and 'nope' not in res.diagnostics
    assert np.all(np.isnan(res.diagnostics['e2']))              # TDC has no e2
    np.testing.assert_array_equal(res.diagnostics['error'], res.diagnostics['yd'] * -1.0 + 0.5)
    with pytest.raises(KeyError):
        res.diagnostics['nope']


def test_state_is_an_inspectable_copy_and_can_be_loaded(recommended, fast_backend):
    fast = build_controller(recommended, backend=fast_backend)
    ref = build_oracle(recommended)
    for c in (fast, ref):
        c.reset(0.0, [0.55, 0.55])
        for k in range(20):
            c.step(k * 1e-3, [0.55 + 1e-3 * k, 0.55])
    snap = fast.snapshot()
    snap['lam2'][:] = 99.0                     # changing a copy changes nothing
    snap.vector[:] = 99.0
    np.testing.assert_array_equal(fast.snapshot()['lam2'], ref.state.lambda2)
    np.testing.assert_array_equal(fast.snapshot()['theta'], ref.state.theta)
    # loading a state: the controller continues from it, step for step as the first time
    kept = fast.snapshot()
    first = [fast.step(0.02 + k * 1e-3, [0.58, 0.55 - 1e-3 * k]).u for k in range(5)]
    fast.load_state(kept)
    again = [fast.step(0.02 + k * 1e-3, [0.58, 0.55 - 1e-3 * k]).u for k in range(5)]
    np.testing.assert_array_equal(np.array(again), np.array(first))
    # and agrees with the numpy reference on the way
    np.testing.assert_allclose(ref.step(0.02, [0.58, 0.55]).u, first[0], rtol=0, atol=1e-12)


def test_set_params_repacks_and_keeps_the_state(recommended, fast_backend):
    fast = build_controller(recommended, backend=fast_backend)
    ref = build_oracle(recommended)
    new = law_params(recommended.with_params({'gains.k2': [35.0, 30.0]}))
    for c in (fast, ref):
        c.reset(0.0, [0.5, 0.5])
        c.step(0.0, [0.5, 0.5])
        c.set_params(new)
    assert fast.backend == fast_backend
    a, b = ref.step(1e-3, [0.51, 0.5]), fast.step(1e-3, [0.51, 0.5])
    np.testing.assert_allclose(b.tau_cmd, a.tau_cmd, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match='expected BacksteppingParams'):
        fast.set_params(law_params(recommended.with_params({'law': 'tdc'})))


def test_a_new_observer_gain_keeps_the_disturbance_estimate(recommended, fast_backend):
    # D_hat = z + J x2: z is shifted by (J_old - J_new) x2_{k-1} with J, so at the next
    # step D_hat differs from the unchanged law's by (J_new - J_old) (x2_k - x2_{k-1})
    # only, not by (J_new - J_old) x2_k
    j_old, j_new = np.array([50.0, 50.0]), np.array([200.0, 120.0])
    t = np.arange(40) * 1e-3
    q = np.stack([0.5 + 0.3 * t + 2.0 * t * t, 0.5 - 0.1 * t], axis=-1)   # moving, x2 != 0
    x2 = np.diff(q, axis=0) / 1e-3                        # x2[k - 1] is the estimate at step k
    out = {}
    for label, backend, gains in (('same', 'numpy', j_old), ('ref', 'numpy', j_new),
                                  ('fast', fast_backend, j_new)):
        c = build_oracle(recommended) if backend == 'numpy' else \
            build_controller(recommended, backend=backend)
        c.reset(0.0, q[0])
        for k in range(30):
            c.step(t[k], q[k])
        c.set_params(law_params(recommended.with_params({'gains.j': gains.tolist()})))
        out[label] = c.step(t[30], q[30])
    np.testing.assert_allclose(out['fast'].tau_cmd, out['ref'].tau_cmd, rtol=0, atol=1e-12)
    jump = out['ref'].diagnostics['D_hat'] - out['same'].diagnostics['D_hat']
    np.testing.assert_allclose(jump, (j_new - j_old) * (x2[29] - x2[28]), rtol=1e-6, atol=1e-9)
    assert np.all(np.abs((j_new - j_old) * x2[29]) > 100 * np.abs(jump))


def _error(fn):
    with pytest.raises(Exception) as info:
        fn()
    return type(info.value), str(info.value)


def test_validation_errors_are_the_reference_ones(recommended, fast_backend):
    ctrls = {'numpy': build_oracle(recommended),
             fast_backend: build_controller(recommended, backend=fast_backend)}
    calls = [
        lambda c: c.step(0.0, [0.0, 0.0]),                       # before reset
        lambda c: c.reset(0.0, [0.5, 0.5]),
        lambda c: c.step(0.0, [0.0, 0.0, 0.0]),                  # shape
        lambda c: c.step(0.0, np.array([0.0, np.nan])),          # finiteness
        lambda c: c.step(0.0, [0.5, 0.5], [0.0, np.inf]),        # qd finiteness
        lambda c: c.step(0.0, [0.5, 0.5], None, [[1.0, 2.0]]),   # u_meas shape
        lambda c: c.step(0.0, np.array([np.nan, 0.5]), [1.0]),   # two bad inputs: q first
        lambda c: c.step(0.0, np.array([0.5, 0.5]), np.array([np.nan, 0.0]),
                         np.array([np.inf, 0.0])),              # qd before u_meas
        lambda c: c.step(0.0, [0.5, 0.5]),
        lambda c: c.step(0.0, [0.5, 0.5]),                       # repeated sample time
        lambda c: c.step(-1e-3, np.array([0.5, 0.5])),           # older sample
    ]
    for i, call in enumerate(calls):
        outcome = {}
        for b, c in ctrls.items():
            try:
                call(c)
                outcome[b] = None
            except (RuntimeError, ValueError) as err:
                outcome[b] = (type(err), str(err))
        assert outcome['numpy'] == outcome[fast_backend], (i, outcome)
    assert outcome['numpy'][0] is TimingError
    np.testing.assert_array_equal(ctrls['numpy'].state.tde.q_1,
                                  ctrls[fast_backend].snapshot()['q1'])
    assert _error(lambda: ctrls[fast_backend].step(0.0, [np.nan, 0.0]))[0] is ShapeError


def test_composed_tracker_step_arrays_keeps_its_signature(recommended, fast_backend):
    # A law built around a BacksteppingTDE steps it with a planned reference.
    tracker = build_controller(recommended, backend=fast_backend)
    ref = build_oracle(recommended)
    for c in (tracker, ref):
        c.reset(0.0, [0.55, 0.55])
    for k in range(10):
        t = k * 1e-3
        plan = (np.array([0.5, 0.6]) + 1e-3 * k, np.array([0.1, 0.0]), np.array([0.0, 0.2]))
        q, um = np.array([0.55 + 1e-4 * k, 0.55]), np.array([1.0, 0.5])
        a = ref.step_arrays(t, q, None, *plan, um)
        b = tracker.step_arrays(t, q, None, *plan, u_meas=um)
        np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.diagnostics['yd'], plan[0], rtol=0, atol=0)


def test_a_new_reference_is_used_from_the_next_step(recommended, fast_backend):
    # The control loop swaps the reference when its parameters change at run time.
    from tdectl_ros.core import build_reference
    from tdectl_ros.core.reference import ConstantReference
    ctrls = {'numpy': build_oracle(recommended),
             fast_backend: build_controller(recommended, backend=fast_backend)}
    new = build_reference(recommended.with_params({'reference.type': 'constant',
                                                   'reference.offset': [0.3, -0.2]}))
    for c in ctrls.values():
        c.reset(0.0, [0.55, 0.55])
        c.step(0.0, [0.55, 0.55])
        c.reference = new
    a, b = (c.step(1e-3, [0.551, 0.55]) for c in ctrls.values())
    np.testing.assert_array_equal(b.diagnostics['yd'], [0.3, -0.2])
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match='reference: expected 2 joints'):
        ctrls[fast_backend].reference = ConstantReference((0.0, 0.0, 0.0))


@pytest.mark.skipif(numba_module() is None, reason='numba is not installed')
@pytest.mark.parametrize('law', ['proposed', 'tdc', 'pd', 'model_backstepping', 'anticipating'])
def test_switching_backend_between_two_steps_changes_no_number(recommended, law):
    # The node starts on the CPython kernels and switches to the compiled ones at a period
    # boundary once they are loaded: the trajectory must be the same, bit for bit.
    cfg = recommended.with_params({'law': law})
    runs = {}
    for label, first in (('python', 'python'), ('numba', 'numba'), ('switched', 'python')):
        c = build_controller(cfg, backend=first)
        c.reset(0.0, [0.55, 0.55])
        out = []
        for k in range(60):
            if label == 'switched' and k == 25:
                c.switch_backend('numba')
                assert c.backend == 'numba'
            q = [0.55 + 0.2 * np.sin(0.05 * k), 0.55 - 0.1 * np.cos(0.07 * k)]
            res = c.step(k * 1e-3, q, None, [1.0, -0.5])
            out.append(np.concatenate([res.tau_cmd, res.u] +
                                      [np.nan_to_num(res.diagnostics[s], nan=-7.0)
                                       for s in DIAGNOSTIC_SIGNALS]))
        runs[label] = np.array(out)
    np.testing.assert_array_equal(runs['switched'], runs['python'])
    np.testing.assert_array_equal(runs['numba'], runs['python'])


def test_diagnostics_with_signals_replace_some_and_keep_the_rest():
    from tdectl_ros import wire
    from tdectl_ros.core import load_config
    from tdectl_ros.resources import config_path
    cfg = load_config(config_path('recommended.yaml'))
    ctrl = build_controller(cfg, backend='python')
    ctrl.reset(0.0, [0.1, 0.2])
    diag = ctrl.step(1e-3, [0.1, 0.2]).diagnostics
    offset = np.array([1.0, -1.0])
    both = diag.with_signals({'plan_offset': offset, 'yd': offset})
    assert list(both) == list(wire.DIAGNOSTIC_SIGNALS) == list(diag)
    assert both['plan_offset'] is offset and both['yd'] is offset
    np.testing.assert_array_equal(both['error'], diag['error'])      # the rest: as they were
    assert np.all(np.isnan(both['tau_plan']))
    np.testing.assert_array_equal(diag['yd'], ctrl.reference.evaluate(1e-3)[0])  # unchanged
    again = both.with_signals({'yd': -offset})                         # merged, newest wins
    assert again['plan_offset'] is offset and np.array_equal(again['yd'], -offset)
    with pytest.raises(KeyError, match='not diagnostic signals'):
        diag.with_signals({'plan_ofset': offset})
