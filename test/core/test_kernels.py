"""
The scalar kernels agree with the numpy reference implementation.

Property tests (hypothesis): random gains, limits, options, states, sample
times, references, models and disturbances; every law and option; sequences
of several steps with the state carried along.  Agreement means
``|kernel - numpy| <= 1e-12 * max(1, max |numpy|)`` per signal and step (the
kernels repeat the numpy operations in the same order; only ``math.tanh``
and ``math.exp`` may differ from numpy's SIMD versions in the last bit, and
the small linear solve from LAPACK's).  The ``python`` backend (CPython on
lists) always runs; the ``numba`` backend runs when numba is installed.
"""

from dataclasses import fields, replace
import math

from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

from tdectl_ros.core import kernels as K
from tdectl_ros.core.backend import numba_module
from tdectl_ros.core.controllers.base import DIAGNOSTIC_SIGNALS
from tdectl_ros.core.controllers.baselines import (ClassicTDC, ModelBackstepping,
                                                   ModelBacksteppingParams, PDController,
                                                   PDParams, TDCParams)
from tdectl_ros.core.controllers.proposed import BacksteppingParams, BacksteppingTDE
from tdectl_ros.core.fastpath import (COMPOSED_LAWS, disturbance_vector, KERNEL_SIGNALS,
                                      LAW_KERNELS, model_vector, reference_vector)
from tdectl_ros.core.laws import LAW_NAMES as LAWS
from tdectl_ros.core.model import TwoLinkArm
from tdectl_ros.core.omni import PARAMETER_SETS, PhantomOmni
from tdectl_ros.core.reference import (ConstantReference, NoDisturbance, SinusoidReference,
                                       SinusoidSumDisturbance, StepReference)
from tdectl_ros.core.saturation import TorqueLimits
from tdectl_ros.core.simulate import Plant

HAVE_NUMBA = numba_module() is not None
KERNEL_LAWS = [law for law in LAWS if law in LAW_KERNELS]     # the laws with a kernel
KERNEL_BACKENDS = ('python', 'numba') if HAVE_NUMBA else ('python',)
PROPERTY = settings(max_examples=60, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


def agree(ref, got, what):
    """Assert ``got`` equals ``ref`` to 1e-12 of the signal's magnitude, NaN where NaN."""
    ref = np.asarray(ref, dtype=float)
    got = np.asarray(got, dtype=float)
    assert ref.shape == got.shape, (what, ref.shape, got.shape)
    assert np.array_equal(np.isnan(ref), np.isnan(got)), (what, ref, got)
    finite = np.isfinite(ref)
    assert np.array_equal(finite, np.isfinite(got)), (what, ref, got)
    np.testing.assert_array_equal(got[np.isinf(ref)], ref[np.isinf(ref)], err_msg=what)
    scale = max(1.0, float(np.max(np.abs(ref[finite]))) if finite.any() else 1.0)
    np.testing.assert_allclose(got[finite], ref[finite], rtol=0.0, atol=1e-12 * scale,
                               err_msg=what)


def agree_state(ref_state, got_state, what):
    """Compare two state dataclasses field by field (nested TDE state included)."""
    assert type(ref_state) is type(got_state), what
    for f in fields(ref_state):
        a, b = getattr(ref_state, f.name), getattr(got_state, f.name)
        if hasattr(a, '__dataclass_fields__'):
            agree_state(a, b, f'{what}.{f.name}')
        else:
            agree(a, b, f'{what}.{f.name}')


# -- strategies -----------------------------------------------------------------------------
def floats(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def vectors(n, lo, hi):
    return st.lists(floats(lo, hi), min_size=n, max_size=n).map(np.array)


@st.composite
def limits_for(draw, n):
    lo = draw(vectors(n, -50.0, 10.0))
    return TorqueLimits(tuple(lo.tolist()), tuple((lo + draw(vectors(n, 0.1, 60.0))).tolist()))


@st.composite
def references(draw, n):
    kind = draw(st.sampled_from(('sinusoid', 'constant', 'step')))
    if kind == 'sinusoid':
        return SinusoidReference(*(tuple(draw(vectors(n, lo, hi)).tolist())
                                   for lo, hi in ((-1, 1), (-1, 1), (-1, 1), (0, 20))))
    if kind == 'constant':
        return ConstantReference(tuple(draw(vectors(n, -2, 2)).tolist()))
    return StepReference(tuple(draw(vectors(n, -2, 2)).tolist()),
                         tuple(draw(vectors(n, -1, 1)).tolist()), draw(floats(-0.01, 0.05)))


@st.composite
def two_link_models(draw):
    return TwoLinkArm(m1=draw(floats(0.1, 5)), m2=draw(floats(0.1, 5)),
                      r1=draw(floats(0.05, 1)), r2=draw(floats(0.05, 1)), g=draw(floats(0, 10)),
                      gravity_mode=draw(st.sampled_from(('corrected', 'as_printed'))),
                      friction_mode=draw(st.sampled_from(('position', 'velocity', 'none'))),
                      friction_coeff=draw(floats(0, 1)))


@st.composite
def omni_models(draw, n=None):
    n = draw(st.integers(1, 3)) if n is None else n
    active = tuple(draw(st.permutations((0, 1, 2)))[:n])
    return PhantomOmni(params=PARAMETER_SETS[draw(st.sampled_from(sorted(PARAMETER_SETS)))],
                       active=active, locked=tuple(draw(vectors(3, -1.5, 1.5)).tolist()),
                       g=draw(floats(0, 10)), inertia_scale=draw(floats(0.2, 5)),
                       friction_mode=draw(st.sampled_from(('position', 'velocity', 'none'))),
                       friction_coeff=draw(floats(0, 0.1)),
                       joint_names=tuple(f'j{i}' for i in range(n)))


@st.composite
def models(draw, n=None):
    if n == 2:
        return draw(st.one_of(two_link_models(), omni_models(2)))
    if n is None:
        return draw(st.one_of(two_link_models(), omni_models()))
    return draw(omni_models(n))


@st.composite
def disturbances(draw, n):
    if draw(st.booleans()):
        return NoDisturbance(n)
    terms = tuple(tuple((draw(floats(-5, 5)), draw(floats(0, 30)), draw(floats(-3, 3)))
                        for _ in range(draw(st.integers(0, 3)))) for _ in range(n))
    return SinusoidSumDisturbance(tuple(draw(vectors(n, -3, 3)).tolist()), terms,
                                  draw(floats(-2, 2)))


def cutoffs(n):
    """Filter cutoffs: off, one for all joints, or per joint with some joints off (0 Hz)."""
    per_joint = vectors(n, 0, 200).map(lambda v: np.where(v < 70.0, 0.0, v))
    return st.one_of(st.just(0.0), floats(1, 200), per_joint)


def _gain(draw, n, lo, hi):
    return draw(vectors(n, lo, hi))


@st.composite
def law_cases(draw, law):
    """Return ``(make(backend) -> controller, n, period)`` for ``law`` with drawn options."""
    period = draw(st.sampled_from((1e-3, 1e-4, 2e-3)))
    model = None
    if law in ('proposed', 'tde_backstepping', 'aux_backstepping'):
        n = draw(st.integers(1, 3))
        vel = draw(st.sampled_from(('difference', 'measured')))
        params = BacksteppingParams(
            mbar=_gain(draw, n, 0.01, 2), k1=_gain(draw, n, 0.1, 50), k2=_gain(draw, n, 0.1, 100),
            p1=_gain(draw, n, 0.6, 20), p2=_gain(draw, n, 0.1, 500), j=_gain(draw, n, 0, 300),
            beta=draw(floats(0, 0.5)), mu=draw(floats(0.05, 0.95)), sigma=draw(floats(0.5, 50)),
            theta0=_gain(draw, n, 0, 2),
            compensation=draw(st.sampled_from(('derived', 'paper', 'none'))),
            observer=draw(st.booleans()),
            aux_system=draw(st.sampled_from(('full', 'no_norm_term', 'off'))),
            adaptive=draw(st.booleans()), velocity_source=vel,
            accel_filter_hz=draw(cutoffs(n)),
            integration=draw(st.sampled_from(('exact', 'euler'))),
            u_prev_source=draw(st.sampled_from(('applied', 'commanded', 'measured'))))
        cls = BacksteppingTDE
    elif law == 'tdc':
        n = draw(st.integers(1, 3))
        params = TDCParams(mbar=_gain(draw, n, 0.01, 2), kp=_gain(draw, n, 0, 500),
                           kd=_gain(draw, n, 0, 50),
                           velocity_source=draw(st.sampled_from(('difference', 'measured'))),
                           accel_filter_hz=draw(cutoffs(n)),
                           u_prev_source=draw(st.sampled_from(('applied', 'commanded',
                                                               'measured'))))
        cls = ClassicTDC
    elif law == 'pd':
        grav = draw(st.booleans())
        model = draw(models()) if grav else None
        n = model.n_joints if grav else draw(st.integers(1, 3))
        params = PDParams(kp=_gain(draw, n, 0, 500), kd=_gain(draw, n, 0, 50),
                          gravity_compensation=grav,
                          velocity_source=draw(st.sampled_from(('difference', 'measured'))))
        cls = PDController
    else:
        model = draw(models())
        n = model.n_joints
        params = ModelBacksteppingParams(
            k1=_gain(draw, n, 0.1, 50), k2=_gain(draw, n, 0.1, 100), p1=_gain(draw, n, 0.6, 20),
            p2=_gain(draw, n, 0.1, 500), sigma=draw(floats(0.5, 50)),
            gamma=draw(floats(0, 5)), beta=draw(floats(0, 0.5)), rho0=draw(floats(0, 2)),
            velocity_source=draw(st.sampled_from(('difference', 'measured'))))
        cls = ModelBackstepping
    if law in ('tde_backstepping', 'aux_backstepping'):
        # the baselines are the proposed law with parts off (as core.laws defines them)
        params = replace(params, observer=False, adaptive=False, compensation='none',
                         aux_system='off' if law == 'tde_backstepping' else 'no_norm_term')
    reference = draw(references(n))
    limits = draw(limits_for(n))
    kwargs = {} if model is None else {'model': model}

    def make(backend):
        return cls(params, reference, limits, period, backend=backend, **kwargs)

    return make, n, period


@st.composite
def sequences(draw, n, period, steps=8):
    """Reset arguments and ``steps`` samples ``(t, q, qd, u_meas)`` with irregular intervals."""
    t = draw(floats(-1, 1))
    q = draw(vectors(n, -2, 2))
    reset = (t, q, draw(st.one_of(st.none(), vectors(n, -3, 3))),
             draw(st.one_of(st.none(), vectors(n, -20, 20))))
    samples = []
    for k in range(steps):
        if k:
            dt = draw(st.sampled_from((period, period, period, period + 4e-10, period - 4e-10,
                                       2 * period, 0.3 * period, 3.7 * period)))
            t = t + dt
            q = q + draw(vectors(n, -0.02, 0.02))
        samples.append((t, q.copy(), draw(st.one_of(st.none(), vectors(n, -5, 5))),
                        draw(st.one_of(st.none(), vectors(n, -20, 20)))))
    return reset, samples


# -- the law registry of the fast path ------------------------------------------------------
def test_every_law_has_a_kernel_and_every_kernel_a_law():
    # A law runs on its own kernel or, composed, on another law's (its tracker).
    assert set(LAW_KERNELS) | set(COMPOSED_LAWS) == set(LAWS)
    assert not set(LAW_KERNELS) & set(COMPOSED_LAWS)
    assert set(COMPOSED_LAWS.values()) <= set(LAW_KERNELS)
    for law, spec in LAW_KERNELS.items():
        assert spec.cls.name in LAW_KERNELS, law


def test_kernel_output_rows_follow_the_diagnostic_signals():
    rows = [K.R_YD, K.R_YD_DOT, K.R_ERROR, K.R_QD_EST, K.R_ACC_EST, K.R_E1, K.R_E2, K.R_D_HAT,
            K.R_LAMBDA1, K.R_LAMBDA2, K.R_THETA_HAT]
    assert rows == list(range(2, K.NROWS))
    names = ('yd', 'yd_dot', 'error', 'qd_est', 'acc_est', 'e1', 'e2', 'D_hat', 'lambda1',
             'lambda2', 'theta_hat')
    assert DIAGNOSTIC_SIGNALS[:len(names)] == names == KERNEL_SIGNALS


# -- laws -----------------------------------------------------------------------------------
@pytest.mark.filterwarnings('ignore::RuntimeWarning')     # explicit Euler may overflow
@pytest.mark.parametrize('law', KERNEL_LAWS)
@PROPERTY
@given(data=st.data())
def test_law_kernels_agree_with_numpy_over_step_sequences(law, data):
    make, n, period = data.draw(law_cases(law))
    (t0, q0, qd0, u0), samples = data.draw(sequences(n, period))
    ref = make('numpy')
    assert ref.backend == 'numpy'
    fast = [make(b) for b in KERNEL_BACKENDS]
    for c in [ref] + fast:
        c.reset(t0, q0, qd0, u_prev=u0)
    for c in fast:
        assert c.backend != 'numpy'
        agree_state(ref.state, c.state, 'after reset')
    for k, (t, q, qd, um) in enumerate(samples):
        if k % 2:        # alternate the checked step and the unchecked one
            want = ref.step(t, q, qd, um)
            got = [c.step(t, q, qd, um) for c in fast]
        else:
            yd, yd_dot, yd_ddot = ref.reference.evaluate(t)
            want = ref.step_arrays(t, q, qd, yd, yd_dot, yd_ddot, um)
            got = [c.step_arrays(t, q, qd, yd, yd_dot, yd_ddot, um) for c in fast]
        for c, res in zip(fast, got):
            what = f'{law} {c.backend} step {k}'
            agree(want.tau_cmd, res.tau_cmd, what + ' tau_cmd')
            agree(want.u, res.u, what + ' u')
            assert np.array_equal(want.saturated, res.saturated), what
            assert res.saturated.dtype == bool
            assert list(res.diagnostics) == list(DIAGNOSTIC_SIGNALS)
            for name in DIAGNOSTIC_SIGNALS:
                agree(want.diagnostics[name], res.diagnostics[name], f'{what} {name}')
            agree_state(ref.state, c.state, what + ' state')


@pytest.mark.filterwarnings('ignore::RuntimeWarning')
@pytest.mark.skipif(not HAVE_NUMBA, reason='numba is not installed')
@pytest.mark.parametrize('law', KERNEL_LAWS)
@settings(max_examples=15, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_batch_kernels_agree_with_the_numpy_batch(law, data):
    from tdectl_ros.core.build import _stack_params
    cases = [data.draw(law_cases(law)) for _ in range(3)]
    # one law, one shape, one model: rebuild the three members around the first one's layout
    make0, n, period = cases[0]
    first = make0('numpy')
    members = [first.params]
    p = first.params
    for _ in range(2):
        # every gain array scaled (mu kept inside (0, 1)); options shared, as a batch requires
        changed = {}
        for f in fields(p):
            value = getattr(p, f.name)
            if isinstance(value, np.ndarray) and f.name != 'mu':
                value = value * data.draw(floats(0.5, 2.0))
            changed[f.name] = value
        members.append(type(p)(**changed))
    params = _stack_params(members)
    kwargs = {'model': first.model} if hasattr(first, 'model') else {}
    ref = type(first)(params, None, first.limits, period, batch=3, backend='numpy', **kwargs)
    got = type(first)(params, None, first.limits, period, batch=3, backend='numba', **kwargs)
    assert got.backend == 'numba'
    q0 = data.draw(vectors(3 * n, -2, 2)).reshape(3, n)
    for c in (ref, got):
        c.reset(0.0, q0)
    for k in range(6):
        t = k * period
        q = q0 + data.draw(vectors(3 * n, -0.01, 0.01)).reshape(3, n)
        yd, yd_dot, yd_ddot = first.reference.evaluate(t)
        um = data.draw(vectors(3 * n, -10, 10)).reshape(3, n)
        a = ref.step_arrays(t, q, None, yd, yd_dot, yd_ddot, um)
        b = got.step_arrays(t, q, None, yd, yd_dot, yd_ddot, um)
        agree(a.u, b.u, f'{law} batch u {k}')
        for name in DIAGNOSTIC_SIGNALS:
            want = np.broadcast_to(a.diagnostics[name], (3, n))
            agree(want, b.diagnostics[name], f'{law} batch {name} {k}')
        agree_state(ref.state, got.state, f'{law} batch state {k}')


# -- plant, models, references, disturbances ------------------------------------------------
@PROPERTY
@given(data=st.data())
def test_plant_kernel_agrees_with_numpy_over_steps(data):
    model = data.draw(models())
    n = model.n_joints
    limits = data.draw(limits_for(n))
    dist = data.draw(disturbances(n))
    period = data.draw(st.sampled_from((1e-3, 1e-4, 2.5e-3)))
    substeps = data.draw(st.integers(0, 3))
    ref = Plant(model, limits, dist, period, substeps, backend='numpy')
    fast = [Plant(model, limits, dist, period, substeps, backend=b) for b in KERNEL_BACKENDS]
    q = data.draw(vectors(n, -2, 2))
    qd = data.draw(vectors(n, -5, 5))
    states = [(q, qd)] * (1 + len(fast))
    t = data.draw(floats(-1, 1))
    scale = 0.5 if isinstance(model, PhantomOmni) else 30.0
    for k in range(5):
        u = data.draw(vectors(n, -scale, scale))
        new = [ref.step(t, *states[0], u)] + [p.step(t, *s, u) for p, s in zip(fast, states[1:])]
        for p, (qn, qdn) in zip(fast, new[1:]):
            assert p.backend != 'numpy'
            agree(new[0][0], qn, f'{p.backend} q step {k}')
            agree(new[0][1], qdn, f'{p.backend} qd step {k}')
        states = new
        t += period


def _kernel_impls():
    impls = [('python', K, list)]
    if HAVE_NUMBA:
        from tdectl_ros.core.backend import numba_kernels
        impls.append(('numba', numba_kernels().helpers, lambda a: np.array(a, dtype=float)))
    return impls


@PROPERTY
@given(data=st.data())
def test_model_kernels_agree_with_numpy(data):
    model = data.draw(models())
    n = model.n_joints
    q = data.draw(vectors(n, -3, 3))
    qd = data.draw(vectors(n, -5, 5))
    mp = model_vector(model)
    for name, k, vec in _kernel_impls():
        out, mass, work = vec([0.0] * n), vec([0.0] * (n * n)), vec([0.0] * K.wsize(n))
        k.model_mass(vec(mp), vec(q), n, mass, 0, work, 0)
        agree(model.mass_matrix(q).ravel(), mass, f'{name} mass')
        k.model_bias(vec(mp), vec(q), vec(qd), n, out, 0, work, 0)
        agree(model.bias(q, qd), out, f'{name} bias')
        k.model_gravity(vec(mp), vec(q), n, out, 0, work, 0)
        agree(model.gravity(q), out, f'{name} gravity')
        k.friction(vec(mp), vec(q), vec(qd), n, out, 0)
        agree(model.friction(q, qd), out, f'{name} friction')


@PROPERTY
@given(data=st.data())
def test_reference_and_disturbance_kernels_agree_with_numpy(data):
    n = data.draw(st.integers(1, 3))
    ref = data.draw(references(n))
    dist = data.draw(disturbances(n))
    times = data.draw(st.lists(floats(-10, 1e3), min_size=1, max_size=5))
    rv, dv = reference_vector(ref), disturbance_vector(dist)
    for name, k, vec in _kernel_impls():
        for t in times:
            yd, ydd, yddd = vec([0.0] * n), vec([0.0] * n), vec([0.0] * n)
            k.ref_eval(vec(rv), n, t, yd, ydd, yddd)
            names = ('yd', 'yd_dot', 'yd_ddot')
            for want, got, what in zip(ref.evaluate(t), (yd, ydd, yddd), names):
                agree(want, got, f'{name} {what} at {t}')
            d = vec([0.0] * n)
            k.dist_eval(vec(dv), n, t, d, 0)
            agree(dist(t), d, f'{name} disturbance at {t}')


@PROPERTY
@given(data=st.data())
def test_small_solve_matches_numpy(data):
    n = data.draw(st.integers(1, 3))
    a = data.draw(vectors(n * n, -5, 5)).reshape(n, n) + 10.0 * np.eye(n)
    b = data.draw(vectors(n, -5, 5))
    x = [0.0] * n
    K.solve_small(a.ravel().tolist(), 0, b.tolist(), 0, n, x, 0)
    agree(np.linalg.solve(a, b), x, 'solve')


def test_clip_matches_torque_limits_nan_included():
    limits = TorqueLimits((-2.0, 0.5), (3.0, 4.0))
    safe = limits.safe_torque()
    for tau in ([-5.0, 0.0], [1.0, 9.0], [math.nan, math.nan], [3.0, 0.5]):
        want = limits.clip(np.array(tau))
        got = [K.clip1(x, lo, hi, s) for x, lo, hi, s in zip(tau, limits.lower, limits.upper,
                                                             safe)]
        np.testing.assert_array_equal(want, got)
