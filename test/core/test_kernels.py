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
from tdectl_ros.core.controller import KernelController, LawState
from tdectl_ros.core.laws import get_law, law_names
from tdectl_ros.core.laws.backstepping import BacksteppingParams
from tdectl_ros.core.laws.model_backstepping import ModelBacksteppingParams
from tdectl_ros.core.laws.pd import PDParams
from tdectl_ros.core.laws.spec import stack_flat
from tdectl_ros.core.laws.tdc import TDCParams
from tdectl_ros.core.model import TwoLinkArm
from tdectl_ros.core.omni import PARAMETER_SETS, PhantomOmni
from tdectl_ros.core.oracle import (BacksteppingTDE, ClassicTDC, ModelBackstepping,
                                    PDController)
from tdectl_ros.core.reference import (ConstantReference, NoDisturbance, SinusoidReference,
                                       SinusoidSumDisturbance, StepReference)
from tdectl_ros.core.saturation import TorqueLimits
from tdectl_ros.core.simulate import Plant
from tdectl_ros.wire import DIAGNOSTIC_SIGNALS, KERNEL_SIGNALS

HAVE_NUMBA = numba_module() is not None
#: The numpy reference of every kernel law of the package.
ORACLES = {'proposed': BacksteppingTDE, 'tde_backstepping': BacksteppingTDE,
           'aux_backstepping': BacksteppingTDE, 'tdc': ClassicTDC, 'pd': PDController,
           'model_backstepping': ModelBackstepping}
KERNEL_LAWS = [law for law in law_names() if get_law(law).controller is None]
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


#: The oracle's state fields and the kernel's state slots that hold the same quantity.
SLOTS = {'t': 't', 't_2': 't2', 'q_1': 'q1', 'q_2': 'q2', 'u_prev': 'uprev', 'acc_f': 'accf',
         'u_f': 'uf', 'z': 'z', 'lambda1': 'lam1', 'lambda2': 'lam2', 'theta': 'theta',
         'rho': 'rho'}


def oracle_slots(state, out=None):
    """Return the oracle's state dataclass (nested TDE state included) by kernel slot name."""
    out = {} if out is None else out
    for f in fields(state):
        value = getattr(state, f.name)
        if hasattr(value, '__dataclass_fields__'):
            oracle_slots(value, out)
        else:
            out[SLOTS[f.name]] = value
    return out


def agree_state(ref_state, got_state, what):
    """Compare the oracle's state with a kernel's, slot by slot (every slot of both)."""
    assert isinstance(got_state, LawState), what
    want = oracle_slots(ref_state)
    assert set(want) == set(got_state.values), (what, sorted(want), sorted(got_state.values))
    for name, value in want.items():
        got = got_state[name]      # a time is one per member in a batch's flat state
        agree(np.broadcast_to(value, np.shape(got)), got, f'{what}.{name}')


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
        if backend == 'numpy':
            return cls(params, reference, limits, period, **kwargs)
        return KernelController(get_law(law), params, reference, limits, period,
                                backend=backend, model=model)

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


# -- the law registry ----------------------------------------------------------------------
def test_every_kernel_law_has_its_oracle_and_a_composed_law_runs_a_kernel_law():
    # A law runs its own kernel, or (composed) a controller of its own around another
    # law's kernel; every kernel law of the package is checked against a numpy reference.
    assert set(KERNEL_LAWS) == set(ORACLES)
    kernels = {get_law(law).kernel for law in KERNEL_LAWS}
    for law in law_names():
        assert get_law(law).kernel in kernels, law


def test_kernel_output_rows_follow_the_kernel_signals():
    rows = [K.R_QD_EST, K.R_YD, K.R_YD_DOT, K.R_ERROR, K.R_D_HAT, K.R_THETA_HAT, K.R_LAMBDA1,
            K.R_LAMBDA2, K.R_E1, K.R_E2, K.R_ACC_EST]
    assert rows == list(range(2, K.NROWS))
    names = ('qd_est', 'yd', 'yd_dot', 'error', 'D_hat', 'theta_hat', 'lambda1', 'lambda2',
             'e1', 'e2', 'acc_est')
    assert DIAGNOSTIC_SIGNALS[:len(names)] == names == KERNEL_SIGNALS


@pytest.mark.parametrize('law', KERNEL_LAWS)
def test_a_law_writes_no_signal_it_does_not_declare(law):
    spec = get_law(law)
    model = TwoLinkArm() if law in ('pd', 'model_backstepping') else None
    params = PDParams(kp=np.array([3.0, 4.0]), kd=np.array([0.5, 0.5]),
                      gravity_compensation=True) if law == 'pd' else None
    from tdectl_ros.core import Config
    cfg = Config.from_params({'law': law}) if params is None else None
    params = spec.params(cfg) if params is None else params
    ctrl = KernelController(spec, params, SinusoidReference((0.1, 0.2), (0.3, 0.3),
                                                            (0.0, 0.1), (3.0, 3.0)),
                            TorqueLimits((-16.0, -16.0), (15.0, 15.0)), 1e-3, model=model,
                            backend='python')
    ctrl.reset(0.0, np.array([0.2, 0.3]))
    res = ctrl.step(1e-3, np.array([0.2, 0.31]))
    assert set(spec.kernel.signals) <= set(KERNEL_SIGNALS)
    for name in DIAGNOSTIC_SIGNALS:
        if name not in spec.kernel.signals:       # declared: may be NaN (a part off)
            assert np.isnan(res.diagnostics[name]).all(), (law, name)
    # the proposed law, every part on, writes every signal it declares
    if law == 'proposed':
        assert all(np.isfinite(res.diagnostics[name]).all() for name in spec.kernel.signals)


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
        agree_state(ref.state, c.snapshot(), 'after reset')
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
            agree_state(ref.state, c.snapshot(), what + ' state')


@pytest.mark.filterwarnings('ignore::RuntimeWarning')
@pytest.mark.skipif(not HAVE_NUMBA, reason='numba is not installed')
@pytest.mark.parametrize('law', KERNEL_LAWS)
@settings(max_examples=15, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_batch_kernels_agree_with_the_numpy_batch(law, data):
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
    params = stack_flat(members)
    model = getattr(first, 'model', None)
    kwargs = {} if model is None else {'model': model}
    ref = type(first)(params, None, first.limits, period, batch=3, **kwargs)
    got = KernelController(get_law(law), params, None, first.limits, period, batch=3,
                           backend='numba', model=model)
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
        agree_state(ref.state, got.snapshot(), f'{law} batch state {k}')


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
    mp = model.kernel_vector()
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
    rv, dv = ref.kernel_vector(), dist.kernel_vector()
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
