"""The CasADi plants of tdectl_ros.bound equal the core numpy models."""

import numpy as np
import pytest

from tdectl_ros.bound.dynamics import (OmniSymbolic, symbolic_model, TwoLinkSymbolic)
from tdectl_ros.core.errors import ConfigError
from tdectl_ros.core.model import RobotModel, TwoLinkArm
from tdectl_ros.core.modes import choices, Friction, Gravity
from tdectl_ros.core.omni import PARAMETER_SETS, PhantomOmni

ca = pytest.importorskip('casadi')


def _casadi_fd(sym):
    n = sym.n_joints
    q, qd, u, d = (ca.SX.sym(name, n) for name in ('q', 'qd', 'u', 'd'))
    p = ca.SX.sym('p', sym.parameters().size)
    return ca.Function('fd', [q, qd, u, d, p], [sym.forward_dynamics(ca, q, qd, u, d, p)])


def _compare(model, rng, states=200):
    sym = symbolic_model(model)
    fd = _casadi_fd(sym)
    n = sym.n_joints
    p = sym.parameters()
    worst = 0.0
    for _ in range(states):
        q = rng.uniform(-np.pi, np.pi, n)
        qd = rng.uniform(-5.0, 5.0, n)
        u = rng.uniform(-20.0, 20.0, n)
        d = rng.uniform(-10.0, 10.0, n)
        expected = model.forward_dynamics(q, qd, u, d)
        got = np.asarray(fd(q, qd, u, d, p), dtype=float).ravel()
        scale = max(1.0, float(np.max(np.abs(expected))))
        worst = max(worst, float(np.max(np.abs(got - expected))) / scale)
    return worst


@pytest.mark.parametrize('gravity', choices(Gravity))
@pytest.mark.parametrize('friction', choices(Friction))
def test_two_link_equals_core_model(gravity, friction):
    rng = np.random.default_rng(11)
    model = TwoLinkArm(m1=1.7, m2=1.1, r1=0.41, r2=0.27, g=9.81, gravity_mode=gravity,
                       friction_mode=friction, friction_coeff=0.3)
    assert _compare(model, rng) < 1e-12


@pytest.mark.parametrize('active', [(0, 1, 2), (0, 2), (2, 0), (1,)])
@pytest.mark.parametrize('friction', choices(Friction))
@pytest.mark.parametrize('param_set', sorted(PARAMETER_SETS))
def test_omni_equals_core_model(active, friction, param_set):
    rng = np.random.default_rng(12)
    names = tuple(('waist', 'shoulder', 'elbow')[i] for i in active)
    model = PhantomOmni(params=PARAMETER_SETS[param_set], active=active,
                        locked=(0.1, 0.7, -0.2), inertia_scale=1.3, friction_mode=friction,
                        friction_coeff=0.01, joint_names=names)
    # The light Omni links reach large accelerations: the error is relative to the largest.
    assert _compare(model, rng) < 1e-12


def test_structure_ignores_numbers_and_parameters_carry_them():
    a = TwoLinkSymbolic(TwoLinkArm(m1=2.0))
    b = TwoLinkSymbolic(TwoLinkArm(m1=2.4))
    c = TwoLinkSymbolic(TwoLinkArm(friction_mode='none'))
    assert a.structure == b.structure != c.structure
    assert a.parameters()[0] == 2.0 and b.parameters()[0] == 2.4
    omni = OmniSymbolic(PhantomOmni(active=(0, 2), joint_names=('waist', 'elbow')))
    assert omni.structure == ('omni', (0, 2), 'velocity') and omni.n_joints == 2


def test_unknown_models_and_batches_are_refused():
    class Pendulum(RobotModel):
        n_joints = 1

        def mass_matrix(self, q):
            return np.ones((1, 1))

        def coriolis(self, q, qd):
            return np.zeros((1, 1))

        def gravity(self, q):
            return np.sin(q)

        def friction(self, q, qd):
            return 0.0 * q

    with pytest.raises(ConfigError, match='supports two_link and omni, got a Pendulum'):
        symbolic_model(Pendulum())
    batch = TwoLinkArm(m1=np.array([2.0, 2.2]))
    with pytest.raises(ConfigError, match='needs one plant, got a batch'):
        symbolic_model(batch).parameters()
