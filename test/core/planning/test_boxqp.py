"""The bound-constrained QP solver against exhaustive enumeration and the KKT conditions."""

import itertools

import numpy as np
import pytest

from tdectl_ros.core.errors import ShapeError
from tdectl_ros.core.planning.boxqp import box_qp_objective, kkt_residual, solve_box_qp
from tdectl_ros.core.planning.planner import PlannerConstants, PlannerSettings


def _enumerate(H, f, lo, hi):
    """Exact minimiser by trying every assignment lower / upper / free (reference solution)."""
    m = f.size
    best = None
    for assign in itertools.product((0, 1, 2), repeat=m):
        a = np.array(assign)
        x = np.where(a == 0, lo, np.where(a == 1, hi, 0.0))
        if not np.all(np.isfinite(x[a != 2])):
            continue
        free = a == 2
        if free.any():
            rhs = -(f[free] + H[np.ix_(free, ~free)] @ x[~free])
            x[free] = np.linalg.solve(H[np.ix_(free, free)], rhs)
        if np.any(x < lo - 1e-12) or np.any(x > hi + 1e-12):
            continue
        value = box_qp_objective(H, f, x)
        if best is None or value < best[0] - 1e-14 * (1.0 + abs(value)):
            best = (value, x)
    assert best is not None
    return best[1]


def _random_problem(rng, m, badly_scaled):
    A = rng.normal(size=(m, m))
    H = A @ A.T + rng.uniform(1e-3, 1.0) * np.eye(m)
    if badly_scaled:
        s = np.logspace(-3, 3, m)
        H = H * np.outer(s, s)
    f = rng.normal(size=m) * rng.uniform(0.1, 10.0)
    lo = rng.uniform(-2.0, 0.5, m)
    hi = lo + rng.uniform(0.0, 2.0, m)
    lo[rng.random(m) < 0.2] = -np.inf
    hi[rng.random(m) < 0.2] = np.inf
    return H, f, lo, hi


@pytest.mark.parametrize('max_pdas', [0, 2, 30])
def test_small_problems_equal_exhaustive_enumeration(max_pdas):
    # max_pdas = 0 exercises the primal active-set method alone, 2 mostly the hand-over
    # from unsettled primal-dual iterations, 30 the primal-dual iterations.
    rng = np.random.default_rng(11)
    methods = set()
    for trial in range(150):
        H, f, lo, hi = _random_problem(rng, int(rng.integers(1, 6)), trial % 3 == 0)
        res = solve_box_qp(H, f, lo, hi, max_pdas=max_pdas)
        ref = _enumerate(H, f, lo, hi)
        methods.add(res.method)
        np.testing.assert_allclose(res.x, ref, rtol=1e-8, atol=1e-8 * (1 + np.abs(ref).max()))
        assert np.all(res.x >= lo) and np.all(res.x <= hi)
    if max_pdas == 0:
        assert methods == {'active_set', 'unconstrained'}


def test_planner_sized_problems_satisfy_kkt_and_both_methods_agree():
    # The planner's own Hessian (80 cells) with random bounds around a forced deviation.
    c = PlannerConstants(PlannerSettings())
    rng = np.random.default_rng(5)
    for _ in range(20):
        f = c.f_e * rng.normal() + c.f_v * rng.normal() + c.f_w * rng.normal() * 10.0
        lo = rng.uniform(-30.0, 0.0, c.n_cells)
        hi = lo + rng.uniform(0.0, 40.0, c.n_cells)
        pd = solve_box_qp(c.H, f, lo, hi)
        aset = solve_box_qp(c.H, f, lo, hi, max_pdas=0)
        for res in (pd, aset):
            assert kkt_residual(c.H, f, lo, hi, res.x) <= 1e-9 * (1.0 + np.abs(res.x).max())
        np.testing.assert_allclose(pd.x, aset.x, rtol=1e-7, atol=1e-7)


def test_one_dimensional_problem_by_hand():
    # min 0.5 * 2 x^2 - 6 x  ->  x* = 3 unconstrained; with x <= 1 the bound holds.
    assert solve_box_qp([[2.0]], [-6.0], [-np.inf], [np.inf]).x[0] == pytest.approx(3.0)
    res = solve_box_qp([[2.0]], [-6.0], [-5.0], [1.0])
    assert res.x[0] == 1.0
    assert kkt_residual(np.array([[2.0]]), np.array([-6.0]), np.array([-5.0]), np.array([1.0]),
                        res.x) == 0.0


def test_without_finite_bounds_it_is_a_linear_solve():
    H = np.array([[4.0, 1.0], [1.0, 3.0]])
    f = np.array([1.0, 2.0])
    res = solve_box_qp(H, f, [-np.inf] * 2, [np.inf] * 2)
    assert res.method == 'unconstrained'
    np.testing.assert_allclose(res.x, np.linalg.solve(H, -f))


def test_warm_start_only_changes_the_work_not_the_answer():
    c = PlannerConstants(PlannerSettings())
    f = 0.01 * c.f_e - 0.3 * c.f_v
    lo = np.full(c.n_cells, -5.0)
    hi = np.full(c.n_cells, 2.0)
    cold = solve_box_qp(c.H, f, lo, hi)
    warm = solve_box_qp(c.H, f, lo, hi, cold.x)
    np.testing.assert_allclose(warm.x, cold.x, rtol=0, atol=1e-12)
    assert warm.iterations <= cold.iterations


@pytest.mark.parametrize('args, error, match', [
    (([[1.0]], [1.0, 2.0], [0.0], [1.0]), ShapeError, r'expected H \(2, 2\)'),
    (([[1.0]], [1.0], [2.0], [1.0]), ValueError, 'entry 0 has 2.0 > 1.0'),
    (([[1.0]], [float('nan')], [0.0], [1.0]), ValueError, 'without NaN'),
])
def test_bad_inputs_are_rejected(args, error, match):
    with pytest.raises(error, match=match):
        solve_box_qp(*args)
