"""Offline loops: the compiled closed loops give the numbers of the Python loop over time."""

import numpy as np
from oracles import build_oracle
import pytest

from tdectl_ros.core import simulate, simulate_batch
from tdectl_ros.core.backend import numba_module


needs_numba = pytest.mark.skipif(numba_module() is None, reason='numba is not installed')


def _unstable(recommended, scale):
    # An absurd disturbance torque: the velocities overflow (the Coriolis term squares
    # them) to inf and the positions become NaN within a few steps, the sooner the
    # larger the scale; scale 1 is the ordinary loop.
    return recommended.with_params({'disturbance.scale': scale})


def _same(a, b):
    pairs = [(a.q, b.q), (a.qd, b.qd), (a.u, b.u), (a.tau_cmd, b.tau_cmd)]
    pairs += [(a.diagnostics[k], b.diagnostics[k]) for k in a.diagnostics]
    for x, y in pairs:
        np.testing.assert_allclose(y, x, rtol=0, atol=1e-9, equal_nan=True)
    np.testing.assert_array_equal(a.saturated, b.saturated)


@needs_numba
@pytest.mark.filterwarnings('ignore::RuntimeWarning')
def test_numba_batch_follows_the_divergence_rule_of_the_python_batch(recommended):
    # The python batch is the Python loop over time (the law's kernels per member, the
    # plant on numpy).  All members diverge: the loop stops after the last one dies, NaN
    # from there on.
    every = [_unstable(recommended, 1e300), _unstable(recommended, 1e20)]
    a = simulate_batch(every, duration=0.5, backend='python')
    b = simulate_batch(every, duration=0.5, backend='numba')
    assert np.isnan(a.q[-1]).all() and np.isnan(a.u[-1]).all()
    died = [int(np.argmax(np.isnan(a.q[:, m]).all(axis=1))) for m in range(2)]
    assert died[0] < died[1]                  # the rule waits for the last one
    _same(a, b)
    # One member diverges alone: it goes on with NaN (the safe torque applied), the
    # other one is untouched.
    one = [_unstable(recommended, 1e300), _unstable(recommended, 1.0)]
    a = simulate_batch(one, duration=0.5, backend='python')
    b = simulate_batch(one, duration=0.5, backend='numba')
    assert np.isnan(a.q[-1, 0]).all() and np.isfinite(a.q[:, 1]).all()
    _same(a, b)


@pytest.mark.filterwarnings('ignore::RuntimeWarning')
def test_single_kernel_loop_follows_the_divergence_rule(recommended):
    cfg = _unstable(recommended, 1e20)
    a = simulate(cfg, duration=0.2, controller=build_oracle(cfg))      # the numpy loop
    b = simulate(cfg, duration=0.2, backend='python')
    assert np.isnan(a.q[-1]).all()
    _same(a, b)


def test_progress_is_reported_as_by_the_numpy_loop(recommended):
    calls = {}
    for backend in ('numpy', 'python'):
        seen = []
        extra = {'controller': build_oracle(recommended)} if backend == 'numpy' else \
            {'backend': backend}
        simulate(recommended, duration=0.25,
                 progress=lambda done, total, seen=seen: seen.append((done, total)), **extra)
        calls[backend] = seen
    assert calls['python'] == calls['numpy']
    assert calls['numpy'][0] == (1, 250) and calls['numpy'][-1] == (250, 250)


@pytest.mark.parametrize('backend', ['python'] + (['numba'] if numba_module() is not None
                                                  else []))
def test_a_batch_member_without_filter_is_not_filtered(recommended, backend):
    # accel_filter_hz = 0 means no filter for that member even when another one has a
    # filter (it used to mean a coefficient of 0: an acceleration estimate frozen at 0).
    cfg = recommended.with_params({'law': 'tdc'})
    members = [cfg.with_params({'options.accel_filter_hz': 0.0}),
               cfg.with_params({'options.accel_filter_hz': 50.0})]
    batch = simulate_batch(members, duration=0.3, backend=backend)
    for b, member in enumerate(members):
        single = simulate(member, duration=0.3)
        np.testing.assert_allclose(batch.q[:, b], single.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.diagnostics['acc_est'][:, b],
                                   single.diagnostics['acc_est'], rtol=0, atol=1e-6)
