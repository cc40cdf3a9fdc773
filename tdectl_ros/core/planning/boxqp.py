"""
Strictly convex quadratic programs with bound constraints only.

Problem::

    minimise    0.5 x^T H x + f^T x
    subject to  lower <= x <= upper          (elementwise; entries may be +-inf)

with ``H`` symmetric positive definite.  The planner of the anticipating
law produces exactly this structure (the only constraints are bounds on the
planned acceleration deviation, see :mod:`.planner`), so a dedicated solver
is exact, small, dependency-free and deterministic.

Method: primal-dual active-set iterations (Hintermueller, Ito and Kunisch,
SIAM J. Optim. 13(3), 2002), which typically finish in a few linear solves,
especially from a warm start; when they do not settle within ``max_pdas``
iterations (they can cycle when ``H`` is not an M-matrix) a primal active-set
method (Nocedal and Wright, *Numerical Optimization*, 2nd ed., Alg. 16.3,
specialised to bounds) continues from the clipped iterate and terminates in
finitely many steps.  Both end on a point satisfying the KKT conditions to
rounding; :func:`kkt_residual` measures that.

Why not a general solver (OSQP, a ``qpsolvers`` back end): the plans need
exact bound satisfaction (the planned torque must stay within the limits
minus the margin, not within an ADMM tolerance), bit-identical results for
the same request in any thread, and no optional dependency for a law that
ships by default; with bounds as the only constraints an active-set method
gives all three in ~150 lines, tested against exhaustive enumeration.
"""

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ShapeError

__all__ = ['BoxQPResult', 'solve_box_qp', 'kkt_residual', 'box_qp_objective']


@dataclass(frozen=True)
class BoxQPResult:
    """
    Solution of a bound-constrained QP.

    Attributes
    ----------
    x:
        The minimiser.
    iterations:
        Linear solves used (both phases).
    method:
        ``'pdas'`` when the primal-dual iterations settled, ``'active_set'``
        when the fallback finished, ``'unconstrained'`` when no bound was
        finite.

    """

    x: np.ndarray
    iterations: int
    method: str


def box_qp_objective(H: np.ndarray, f: np.ndarray, x: np.ndarray) -> float:
    """Return ``0.5 x^T H x + f^T x``."""
    return float(0.5 * x @ (H @ x) + f @ x)


def kkt_residual(H: np.ndarray, f: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 x: np.ndarray) -> float:
    """
    Return the natural residual ``max |x - clip(x - (H x + f), lower, upper)|``.

    It is zero exactly at the solution (projected-gradient optimality) and
    also measures infeasibility of ``x``.
    """
    g = H @ x + f
    return float(np.max(np.abs(x - np.clip(x - g, lower, upper)), initial=0.0))


def _solve_free(H: np.ndarray, f: np.ndarray, x: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Return ``x`` with the free entries minimising the QP, the others held."""
    out: np.ndarray = x.copy()
    if free.any():
        fixed = ~free
        rhs = -f[free]
        if fixed.any():
            rhs = rhs - H[np.ix_(free, fixed)] @ x[fixed]
        out[free] = np.linalg.solve(H[np.ix_(free, free)], rhs)
    return out


def _pdas(H: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray, x: np.ndarray,
          max_iter: int) -> Tuple[np.ndarray, int, bool]:
    """Primal-dual active-set iterations; return ``(x, iterations, settled)``."""
    c = np.maximum(np.abs(np.diag(H)), np.finfo(float).tiny)
    g = H @ x + f
    at_bound = (x <= lo) | (x >= hi)
    mu = np.where(at_bound, g, 0.0)
    previous = None
    for it in range(1, max_iter + 1):
        trial = x - mu / c
        up = trial > hi
        dn = (trial < lo) & ~up
        key = (up.tobytes(), dn.tobytes())
        if key == previous:
            return x, it - 1, True
        previous = key
        free = ~(up | dn)
        x = _solve_free(H, f, np.where(up, hi, np.where(dn, lo, 0.0)), free)
        mu = np.where(free, 0.0, H @ x + f)
    return x, max_iter, False


def _primal_active_set(H: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                       x: np.ndarray, max_iter: int) -> Tuple[np.ndarray, int]:
    """Primal active-set method from a feasible ``x``; return ``(x, iterations)``."""
    n = x.size
    absH = np.abs(H)
    diag = np.maximum(np.abs(np.diag(H)), np.finfo(float).tiny)
    at_lo = x <= lo
    at_hi = (x >= hi) & ~at_lo
    x = np.where(at_lo, lo, np.where(at_hi, hi, x))
    for it in range(1, max_iter + 1):
        free = ~(at_lo | at_hi)
        target = _solve_free(H, f, x, free)
        outside = free & ((target < lo) | (target > hi))
        if not outside.any():
            x = target
            g = H @ x + f
            tol = 1e-11 * (np.abs(f) + absH @ np.abs(x)) + np.finfo(float).tiny
            bad = np.where(at_lo & (-g > tol), -g, 0.0) + np.where(at_hi & (g > tol), g, 0.0)
            if not bad.any():
                return x, it
            i = int(np.argmax(bad * bad / diag))
            at_lo[i] = at_hi[i] = False
            continue
        p = target - x
        with np.errstate(divide='ignore', invalid='ignore'):
            step = np.where(outside & (target < lo), (lo - x) / p,
                            np.where(outside & (target > hi), (hi - x) / p, np.inf))
        step = np.clip(np.where(np.isnan(step), np.inf, step), 0.0, None)
        j = int(np.argmin(step))
        x = np.clip(x + float(step[j]) * p, lo, hi)
        if target[j] < lo[j]:
            at_lo[j] = True
            x[j] = lo[j]
        else:
            at_hi[j] = True
            x[j] = hi[j]
    raise ArithmeticError(f'box QP: the active-set method did not finish within {max_iter} '
                          f'iterations for n = {n}')


def solve_box_qp(H: ArrayLike, f: ArrayLike, lower: ArrayLike, upper: ArrayLike,
                 x0: Optional[np.ndarray] = None, *,
                 max_pdas: int = 30) -> BoxQPResult:
    """
    Minimise ``0.5 x^T H x + f^T x`` subject to ``lower <= x <= upper``.

    Parameters
    ----------
    H:
        ``(m, m)`` symmetric positive definite matrix.
    f:
        ``(m,)`` linear term.
    lower, upper:
        ``(m,)`` bounds with ``lower <= upper``; ``-inf``/``inf`` allowed.
    x0:
        Warm start (e.g. the previous solution); only its active set matters.
    max_pdas:
        Primal-dual iterations before the primal active-set fallback.

    Returns
    -------
    BoxQPResult
        The minimiser and how it was found.

    Raises
    ------
    ShapeError
        If the shapes disagree.
    ValueError
        If some ``lower > upper`` or an input is NaN.

    """
    H = np.asarray(H, dtype=float)
    f = np.asarray(f, dtype=float)
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    m = f.size
    if f.shape != (m,) or H.shape != (m, m) or lo.shape != (m,) or hi.shape != (m,):
        raise ShapeError(f'box QP: expected H ({m}, {m}), f, lower, upper ({m},), got H '
                         f'{H.shape}, f {f.shape}, lower {lo.shape}, upper {hi.shape}')
    if np.isnan(H).any() or np.isnan(f).any() or np.isnan(lo).any() or np.isnan(hi).any():
        raise ValueError('box QP: expected inputs without NaN')
    if np.any(lo > hi):
        i = int(np.argmax(lo > hi))
        raise ValueError(f'box QP: expected lower <= upper, entry {i} has {lo[i]} > {hi[i]}')
    if not (np.isfinite(lo).any() or np.isfinite(hi).any()):
        return BoxQPResult(np.linalg.solve(H, -f), 1, 'unconstrained')
    start = np.zeros(m) if x0 is None else np.asarray(x0, dtype=float)
    x, iters, settled = _pdas(H, f, lo, hi, np.clip(start, lo, hi), max_pdas)
    if settled:
        return BoxQPResult(x, iters, 'pdas')
    x, more = _primal_active_set(H, f, lo, hi, np.clip(x, lo, hi), 4 * m + 20)
    return BoxQPResult(x, iters + more, 'active_set')
