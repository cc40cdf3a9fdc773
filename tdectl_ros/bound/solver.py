"""
Optimal control with perfect knowledge: the physical-limit bound of a configuration.

Problem
-------
For the configured plant ``M(q) qdd + C qd + G + F = u + d(t)``, disturbance
``d`` and reference ``yd``, find torques ``u`` that are constant on each
interval ``[j G, (j + 1) G)`` of a grid ``G`` (a whole multiple of the control
period ``L``), inside the per-joint limits ``[effort_min, effort_max]``, that
minimise ``sum_k |q(t_k) - yd(t_k)|^2`` over the control samples
``t_k = k L`` (``k < K = T / L``, all joints), from the configured ``q0, qd0``.
The plant is integrated exactly as :func:`tdectl_ros.core.simulate.simulate`
does: classic RK4 with ``S = substeps_for(L)`` substeps per control period,
``d`` evaluated at the stage times ``t_k + L * i / (2 S)``, ``i = 0 .. 2S``
(precomputed with numpy from the core :class:`Disturbance`), the torque held
over every period.

Method
------
Direct multiple shooting: the decision variables are the torque of every
grid interval and the state ``(q, qd)`` at every grid instant; one CasADi
``Function`` integrates one interval (its ``G / L`` control periods of RK4,
unrolled as an SX expression) and returns the end state and the summed squared
error of its samples; ``Function.map`` evaluates it over all intervals.
Continuity of the state is an equality constraint; IPOPT (bundled with
CasADi, MUMPS linear solver, exact Hessian) solves the NLP.  Its gradient,
constraint Jacobian and Lagrangian Hessian are assembled from per-interval SX
derivative blocks (with respect to the interval's own state and torque only),
mapped over the intervals and scattered into the sparse matrices.  The start is the
clipped inverse-dynamics torque along the reference (averaged over each
interval) and the reference's states at the grid instants.

The expression depends only on the structure (model kind and modes, ``L``,
``S``, ``G``, ``T``); masses, lengths, the disturbance and the reference
samples are parameters and the limits are bounds, so a built
:class:`BoundSolver` solves many configurations of one structure (e.g. a
Monte-Carlo study) without rebuilding.

Verification
------------
The optimal torque sequence is then replayed through the core
:class:`~tdectl_ros.core.simulate.Plant` (as ``simulate`` steps it) and the
RMSE is computed from that trajectory with the definitions of
:mod:`tdectl_ros.core.metrics`.  These verified numbers are the bound; the
optimiser's own whole-run RMSE and objective are reported beside them.  The
open-loop plant is unstable enough that a state defect of 1e-8 at one
shooting node grows to ~0.1 rad over 10 s, which is why the continuity
constraints are solved to 1e-12 (``constr_viol_tol``).

Why it is a lower bound
-----------------------
Any controller running at period ``L`` whose torque changes only on the grid
``G`` (e.g. ``G = L``: every controller of the loop) produces one admissible
torque sequence of this problem; with the plant, disturbance and reference
known exactly, none can track with a smaller summed squared error than the
optimum (a feedback law cannot beat the best open-loop sequence of a
deterministic system).  For a controller that changes its torque every
``L < G`` the bound holds on the grid ``L`` only: a finer grid can only lower
the bound (every sequence on ``G`` is also one on a divisor of ``G``).  The
bound minimises the sum over all joints, so one joint alone may be tracked
better than its share of the bound (trading the others).  Numerically, the
value is a local optimum of a nonconvex NLP found by an interior-point
method to a tolerance; the verified RMSE is the exact cost of the sequence
found (an upper estimate of the true minimum).
"""

from dataclasses import dataclass, field
import math
import os
import tempfile
import time
from typing import Any, Dict, Hashable, Optional, Tuple

import numpy as np

from ._casadi import require_casadi
from .dynamics import symbolic_model, SymbolicModel
from .result import BoundResult, SolverStatus
from .summary import window_rmse
from ..core.build import build_disturbance, build_model, build_reference
from ..core.config import Config
from ..core.errors import ConfigError
from ..core.model import RobotModel
from ..core.simulate import Plant, substeps_for

__all__ = ['BoundLayout', 'BoundSolver', 'SolverOptions', 'bound_layout', 'compute_bound']

#: Default torque grid, s.
DEFAULT_GRID = 0.01
#: Relative tolerance of "a whole multiple" (grid of L, duration of the grid).
_MULTIPLE_RTOL = 1e-9
#: IPOPT statuses that count as converged.
CONVERGED_STATUSES = ('Solve_Succeeded', 'Solved_To_Acceptable_Level')


@dataclass(frozen=True)
class BoundLayout:
    """
    The time structure of one bound problem.

    ``periods`` control periods of ``control_period`` s per grid interval,
    ``intervals`` intervals, ``substeps`` RK4 substeps per period.
    """

    n_joints: int
    control_period: float
    substeps: int
    periods: int
    intervals: int

    @property
    def grid(self) -> float:
        """Return the torque grid, s."""
        return self.periods * self.control_period

    @property
    def samples(self) -> int:
        """Return the number of control samples ``K``."""
        return self.periods * self.intervals

    @property
    def duration(self) -> float:
        """Return ``T = K L``, s."""
        return self.samples * self.control_period


def _whole(ratio: float) -> Optional[int]:
    k = int(round(ratio))
    return k if k >= 1 and abs(ratio - k) <= _MULTIPLE_RTOL * max(1.0, ratio) else None


def bound_layout(cfg: Config, *, grid: float = DEFAULT_GRID,
                 duration: Optional[float] = None) -> BoundLayout:
    """
    Return the :class:`BoundLayout` of ``cfg`` on ``grid`` over ``duration``.

    Raises
    ------
    ConfigError
        When ``grid`` is not a whole multiple of ``control_period`` or the
        duration not a whole multiple of ``grid``.

    """
    L = float(cfg.control_period)
    if not (math.isfinite(grid) and grid > 0.0):
        raise ConfigError(f'grid: expected a finite value > 0 s, got {grid!r}')
    periods = _whole(grid / L)
    if periods is None:
        raise ConfigError(f'grid: expected a whole multiple of the control period '
                          f'L = {L:g} s, got {grid:g} s (= {grid / L:.6g} L)')
    T = float(cfg.simulation.duration if duration is None else duration)
    G = periods * L
    intervals = _whole(T / G) if math.isfinite(T) and T > 0.0 else None
    if intervals is None:
        raise ConfigError(f'duration: expected a whole multiple of the grid {G:g} s, '
                          f'got {T:g} s')
    if periods * intervals < 3:
        raise ConfigError(f'duration: expected at least 3 control periods, got {T:g} s at '
                          f'L = {L:g} s')
    from ..core.budget import check_memory
    # CasADi's problem and IPOPT's work space grow with the samples (measured: ~3 kB each
    # for the two-link arm; 10 kB per joint is the estimate)
    check_memory(periods * intervals * cfg.n_joints * 5e3, f'the bound over {T:g} s '
                 f'({periods * intervals:.3g} samples at L = {L:g} s)',
                 'shorten the duration')
    return BoundLayout(cfg.n_joints, L, substeps_for(L, cfg.simulation.substeps), periods,
                       intervals)


@dataclass(frozen=True)
class SolverOptions:
    """
    IPOPT settings of a :class:`BoundSolver`.

    Attributes
    ----------
    tol : float
        IPOPT ``tol`` (overall NLP error).
    constr_viol_tol : float
        IPOPT ``constr_viol_tol``: largest state defect between shooting
        intervals (rad, rad/s) at termination (module docstring: why 1e-12).
    max_iter : int
        IPOPT iteration limit.
    hessian : str
        ``exact`` or ``limited-memory`` (IPOPT ``hessian_approximation``).
    jit : bool
        Compile the three derivative blocks with the system C compiler
        (CasADi ``jit``, ``-O1``): a slower build (~80 s at L = 1 ms) for a
        6-8x faster solve; pays off for repeated solves of one structure.  Not
        for L = 0.1 ms with a 10 ms grid (the Hessian block alone has ~550 000
        instructions there).
    verbose : bool
        Print IPOPT's iteration log.
    on_limit_tol : float
        A torque within this distance (N m) of a limit counts as on it (the
        interior-point iterates stay strictly inside the bounds).

    """

    tol: float = 1e-8
    constr_viol_tol: float = 1e-12
    max_iter: int = 1000
    hessian: str = 'exact'
    jit: bool = False
    verbose: bool = False
    on_limit_tol: float = 1e-3

    def __post_init__(self):
        if self.hessian not in ('exact', 'limited-memory'):
            raise ConfigError(f'hessian: expected exact or limited-memory, got {self.hessian!r}')
        for name in ('tol', 'constr_viol_tol', 'on_limit_tol'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f'{name}: expected a finite value > 0, got {value!r}')
        if int(self.max_iter) < 1:
            raise ConfigError(f'max_iter: expected >= 1, got {self.max_iter!r}')

    def ipopt(self) -> Dict[str, Any]:
        """Return the ``nlpsol`` options."""
        opts: Dict[str, Any] = {
            'ipopt.tol': self.tol,
            'ipopt.constr_viol_tol': self.constr_viol_tol,
            'ipopt.acceptable_constr_viol_tol': max(self.constr_viol_tol, 1e-10),
            'ipopt.max_iter': int(self.max_iter),
            'ipopt.hessian_approximation': self.hessian,
            'ipopt.print_level': 5 if self.verbose else 0,
            'ipopt.sb': 'yes',
            'print_time': bool(self.verbose),
        }
        return opts


@dataclass(frozen=True)
class _Data:
    """Numbers of one configuration on a layout (parameters, bounds, start)."""

    t: np.ndarray          # (K,)
    yd: np.ndarray         # (K, n)
    p: np.ndarray          # NLP parameter vector
    lbw: np.ndarray
    ubw: np.ndarray
    w0: np.ndarray
    q0: np.ndarray
    qd0: np.ndarray
    plant: Plant
    lower: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True)
class BoundSolver:
    """
    A built bound NLP for one structure; :meth:`solve` it for any matching configuration.

    Build with :meth:`for_config`.  The CasADi objects are private; nothing
    is kept from one solve to the next.  One solve at a time per solver (the
    IPOPT instance is not re-entrant); build one solver per thread or process.
    """

    layout: BoundLayout
    structure: Hashable
    n_params: int
    options: SolverOptions
    build_time: float
    _nlp: Any = field(repr=False)
    _errors: Any = field(repr=False)
    _jit_dir: Any = field(default=None, repr=False)   # TemporaryDirectory of the jit files

    @classmethod
    def for_config(cls, cfg: Config, *, grid: float = DEFAULT_GRID,
                   duration: Optional[float] = None, model: Optional[RobotModel] = None,
                   symbolic: Optional[SymbolicModel] = None,
                   options: Optional[SolverOptions] = None) -> 'BoundSolver':
        """
        Build the NLP for the structure of ``cfg`` (model kind and modes, ``L``, grid, ``T``).

        ``model`` replaces the plant ``cfg.plant`` describes (as in
        ``simulate``); ``symbolic`` is its CasADi counterpart (derived for
        the core models when omitted).
        """
        layout = bound_layout(cfg, grid=grid, duration=duration)
        model = build_model(cfg) if model is None else model
        sym = symbolic_model(model) if symbolic is None else symbolic
        _check_joints(cfg, model, sym)
        options = SolverOptions() if options is None else options
        start = time.perf_counter()
        nlp, errors, jit_dir = _build_nlp(layout, sym, options)
        return cls(layout, sym.structure, int(sym.parameters().size), options,
                   time.perf_counter() - start, nlp, errors, jit_dir)

    # -- problem data ----------------------------------------------------------------
    def _data(self, cfg: Config, model: Optional[RobotModel], symbolic: Optional[SymbolicModel],
              initial: Optional[BoundResult]) -> _Data:
        lay = self.layout
        for name, mine, theirs in (('control_period', lay.control_period, cfg.control_period),
                                   ('joints', lay.n_joints, cfg.n_joints)):
            if mine != theirs:
                raise ConfigError(f'{name}: this bound solver was built for {mine!r}, '
                                  f'the configuration has {theirs!r}')
        if substeps_for(cfg.control_period, cfg.simulation.substeps) != lay.substeps:
            raise ConfigError(f'simulation.substeps: this bound solver was built for '
                              f'{lay.substeps} RK4 substeps per period')
        model = build_model(cfg) if model is None else model
        sym = symbolic_model(model) if symbolic is None else symbolic
        _check_joints(cfg, model, sym)
        if sym.structure != self.structure:
            raise ConfigError(f'plant: this bound solver was built for {self.structure!r}, '
                              f'the configuration has {sym.structure!r}')
        params = np.asarray(sym.parameters(), dtype=float)
        if params.size != self.n_params:
            raise ConfigError(f'plant: expected {self.n_params} model parameters, '
                              f'got {params.size}')
        n, M, N, K = lay.n_joints, lay.periods, lay.intervals, lay.samples
        L = lay.control_period
        limits = cfg.torque_limits
        dist = build_disturbance(cfg)
        plant = Plant(model, limits, dist, L, cfg.simulation.substeps)
        t = np.arange(K) * L                                   # as simulate: t_k = k * L
        stages = t[:, None] + plant.period * plant._frac[None, :]   # Plant.stage_times(t_k)
        d = np.asarray(dist(stages.ravel()), dtype=float).reshape(stages.shape + (n,))
        ref = build_reference(cfg)
        yd, yd_dot, yd_ddot = (np.asarray(a, dtype=float) for a in ref.evaluate(t))
        p = np.concatenate([d.reshape(-1, n).T.ravel(order='F'), yd.T.ravel(order='F'),
                            params])
        lo, hi = limits.lower_array, limits.upper_array
        q0 = np.asarray(cfg.simulation.q0, dtype=float)
        qd0 = np.asarray(cfg.simulation.qd0, dtype=float)
        x0 = np.concatenate([q0, qd0])
        if initial is not None:
            if initial.u_grid.shape != (N, n) or initial.x_nodes.shape != (N + 1, 2 * n):
                raise ConfigError(f'initial: expected a bound on {N} intervals of {n} joints, '
                                  f'got torques of shape {initial.u_grid.shape}')
            x_guess = initial.x_nodes.copy()
            u_guess = np.clip(initial.u_grid, lo, hi)
        else:
            # Clipped inverse-dynamics torque along the reference, averaged per interval,
            # and the reference's states at the grid instants.
            u_id = model.inverse_dynamics(yd, yd_dot, yd_ddot, d[:, 0, :])
            u_guess = np.clip(u_id.reshape(N, M, n).mean(axis=1), lo, hi)
            tn = np.arange(N + 1) * lay.grid
            yn, ydn, _ = ref.evaluate(tn)
            x_guess = np.hstack([np.asarray(yn, dtype=float), np.asarray(ydn, dtype=float)])
        x_guess[0] = x0
        lbx = np.full((N + 1, 2 * n), -np.inf)
        ubx = np.full((N + 1, 2 * n), np.inf)
        lbx[0] = ubx[0] = x0
        lbw = np.concatenate([lbx.ravel(), np.tile(lo, N)])
        ubw = np.concatenate([ubx.ravel(), np.tile(hi, N)])
        w0 = np.concatenate([x_guess.ravel(), u_guess.ravel()])
        return _Data(t, yd, p, lbw, ubw, w0, q0, qd0, plant, lo, hi)

    # -- solve -----------------------------------------------------------------------
    def solve(self, cfg: Config, *, model: Optional[RobotModel] = None,
              symbolic: Optional[SymbolicModel] = None, initial: Optional[BoundResult] = None,
              config_path: Optional[str] = None, build_time: float = 0.0) -> BoundResult:
        """
        Solve the bound of ``cfg`` (same structure as the one this solver was built for).

        Parameters
        ----------
        cfg:
            The configuration: plant numbers, limits, reference, disturbance,
            initial state (``simulation.duration`` is the solver's).
        model, symbolic:
            As in :meth:`for_config`.
        initial:
            A previous result on the same layout to start from (warm start).
        config_path:
            Recorded in the result and its summary.
        build_time:
            Reported in the status (the time spent building this solver for
            this solve; 0 when reused).

        """
        data = self._data(cfg, model, symbolic, initial)
        lay = self.layout
        n, N, M, K = lay.n_joints, lay.intervals, lay.periods, lay.samples
        start = time.perf_counter()
        sol = self._nlp(x0=data.w0, lbx=data.lbw, ubx=data.ubw, lbg=0.0, ubg=0.0, p=data.p)
        solve_time = time.perf_counter() - start
        stats = self._nlp.stats()
        status = str(stats.get('return_status', 'unknown'))
        w = np.asarray(sol['x'], dtype=float).ravel()
        x_nodes = w[:(N + 1) * 2 * n].reshape(N + 1, 2 * n)
        # IPOPT may relax a bound by ~1e-8; the torque applied is inside the limits.
        u_grid = np.clip(w[(N + 1) * 2 * n:].reshape(N, n), data.lower, data.upper)
        sq_err = np.asarray(self._errors(w, data.p), dtype=float)    # (n, N)
        optimiser_rmse = np.sqrt(sq_err.sum(axis=1) / K)
        u = np.repeat(u_grid, M, axis=0)                               # (K, n)
        q, qd = _replay(data.plant, data.q0, data.qd0, u)
        windows = window_rmse(data.t, q, data.yd)
        tol = self.options.on_limit_tol
        on_limit = (u <= data.lower + tol) | (u >= data.upper - tol)
        gap = float(np.max(np.abs(x_nodes[:N, :n] - q[::M]))) if np.all(np.isfinite(q)) \
            else math.inf
        return BoundResult(
            t=data.t, q=q, qd=qd, yd=data.yd, u=u, joints=tuple(cfg.joints),
            control_period=lay.control_period, grid=lay.grid, duration=lay.duration,
            limits=cfg.torque_limits, rmse={k: v[0] for k, v in windows.items()},
            samples={k: v[1] for k, v in windows.items()}, objective=float(sol['f']),
            optimiser_rmse=optimiser_rmse, verification_gap=gap,
            status=SolverStatus(status, int(stats.get('iter_count', -1)), solve_time,
                                build_time, status in CONVERGED_STATUSES),
            on_limit_fraction=on_limit.mean(axis=0), on_limit_tol=tol, u_grid=u_grid,
            x_nodes=x_nodes, config_path=config_path)


def _check_joints(cfg: Config, model: RobotModel, sym: SymbolicModel) -> None:
    if not (model.n_joints == sym.n_joints == cfg.n_joints):
        raise ConfigError(f'joints: the configuration has {cfg.n_joints}, the model '
                          f'{model.n_joints} and its CasADi counterpart {sym.n_joints}')


def _replay(plant: Plant, q0: np.ndarray, qd0: np.ndarray, u: np.ndarray
            ) -> Tuple[np.ndarray, np.ndarray]:
    """Step ``plant`` under the held torques ``u`` (``(K, n)``) as ``simulate`` does."""
    K = u.shape[0]
    q_out = np.empty_like(u)
    qd_out = np.empty_like(u)
    q, qd = q0.copy(), qd0.copy()
    L = plant.period
    for k in range(K):
        q_out[k], qd_out[k] = q, qd
        q, qd = plant.step(k * L, q, qd, u[k])
    return q_out, qd_out


def _interval_function(ca: Any, layout: BoundLayout, sym: SymbolicModel, n_params: int) -> Any:
    """One grid interval: ``(x0, u, d, yd, p) -> (x_end, per-joint sum of squared errors)``."""
    n, M, S = layout.n_joints, layout.periods, layout.substeps
    x = ca.SX.sym('x0', 2 * n)
    u = ca.SX.sym('u', n)
    d = ca.SX.sym('d', n, M * (2 * S + 1))
    y = ca.SX.sym('yd', n, M)
    p = ca.SX.sym('p', n_params)
    h = layout.control_period / S
    # The model's expression, built once on pure symbols (it may differentiate with
    # respect to them), then inlined at every RK4 stage.
    qs, qds, us, ds = (ca.SX.sym(name, n) for name in ('q', 'qd', 'u', 'd'))
    ps = ca.SX.sym('p', n_params)
    qdd = ca.Function('forward_dynamics', [qs, qds, us, ds, ps],
                      [sym.forward_dynamics(ca, qs, qds, us, ds, ps)])

    def fd(q, qd, dd):
        return qdd(q, qd, u, dd, p)

    q, qd = x[:n], x[n:]
    err = ca.SX.zeros(n)
    for m in range(M):
        e = q - y[:, m]
        err += e * e
        for s in range(S):     # the RK4 of Plant.step, term by term
            base = m * (2 * S + 1) + 2 * s
            d0, dm, d1 = d[:, base], d[:, base + 1], d[:, base + 2]
            k1q, k1v = qd, fd(q, qd, d0)
            k2q = qd + 0.5 * h * k1v
            k2v = fd(q + 0.5 * h * k1q, k2q, dm)
            k3q = qd + 0.5 * h * k2v
            k3v = fd(q + 0.5 * h * k2q, k3q, dm)
            k4q = qd + h * k3v
            k4v = fd(q + h * k3q, k4q, d1)
            q = q + (h / 6.0) * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
            qd = qd + (h / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    return ca.Function('bound_interval', [x, u, d, y, p], [ca.vertcat(q, qd), err],
                       ['x0', 'u', 'd', 'yd', 'p'], ['x_end', 'sq_err'])


def _sparse(ca: Any, shape: Tuple[int, int], rows: np.ndarray, cols: np.ndarray,
            values: Any, source: np.ndarray) -> Any:
    """Return the sparse MX with ``values[source[k]]`` at ``(rows[k], cols[k])`` (no repeats)."""
    order = np.lexsort((rows, cols))          # CasADi's column-major nonzero order
    sp = ca.Sparsity.triplet(shape[0], shape[1], rows[order].tolist(), cols[order].tolist())
    return ca.MX(sp, values[source[order].tolist()])


def _build_nlp(layout: BoundLayout, sym: SymbolicModel, options: SolverOptions):
    """
    Build the IPOPT solver and the per-interval error function.

    Objective, constraints and their derivatives are assembled from per-interval
    SX functions: the gradient and Jacobian blocks of ``(x_end, sum of squared
    errors)`` with respect to ``z_j = (x_j, u_j)`` and the 3 n x 3 n Hessian block
    of the Lagrangian ``sigma * err_j - lambda_j^T x_end_j``.  The blocks of different
    intervals share no variable (``x_{j+1}`` enters the continuity constraint
    linearly), so the NLP's sparse Jacobian and Hessian are these blocks, scattered.
    About 2x faster per iteration than CasADi's derivatives of the mapped MX
    graph, and a much faster build.
    """
    ca = require_casadi()
    n, M, N, S = layout.n_joints, layout.periods, layout.intervals, layout.substeps
    nx, nz = 2 * n, 3 * n
    n_params = int(np.asarray(sym.parameters()).size)
    # With jit, CasADi compiles the three derivative blocks (the hot path; the interval
    # function itself only gives f and g) into a private temporary directory that lives
    # as long as the solver (removed when it is garbage-collected).
    tmp = tempfile.TemporaryDirectory(prefix='tdectl_bound_jit_') if options.jit else None
    fopts: Dict[str, Any] = {}
    if tmp is not None:
        fopts = {'jit': True, 'compiler': 'shell', 'jit_cleanup': False,
                 'jit_options': {'flags': ['-O1'], 'verbose': False, 'cleanup': False,
                                 'directory': tmp.name + os.sep}}
    interval = _interval_function(ca, layout, sym, n_params)
    x0 = ca.SX.sym('x0', nx)
    u = ca.SX.sym('u', n)
    d = ca.SX.sym('d', n, M * (2 * S + 1))
    y = ca.SX.sym('yd', n, M)
    p = ca.SX.sym('p', n_params)
    lam = ca.SX.sym('lam', nx)
    sigma = ca.SX.sym('sigma')
    x_end, err = interval(x0, u, d, y, p)
    z = ca.vertcat(x0, u)
    cost = ca.sum1(err)
    tri = [(a, b) for b in range(nz) for a in range(b + 1)]
    hess = ca.hessian(sigma * cost - ca.dot(lam, x_end), z)[0]
    args = [x0, u, d, y, p]
    grad_block = ca.Function('bound_grad', args, [cost, ca.gradient(cost, z)], fopts)
    jac_block = ca.Function('bound_jac', args, [x_end, ca.jacobian(x_end, z)], fopts)
    hess_block = ca.Function('bound_hess', args + [lam, sigma],
                             [ca.vertcat(*[hess[a, b] for a, b in tri])], fopts)

    X = ca.MX.sym('X', nx, N + 1)
    U = ca.MX.sym('U', n, N)
    D = ca.MX.sym('D', n, N * M * (2 * S + 1))
    Y = ca.MX.sym('Y', n, N * M)
    P = ca.MX.sym('P', n_params)
    w = ca.vertcat(ca.vec(X), ca.vec(U))
    p_all = ca.vertcat(ca.vec(D), ca.vec(Y), P)
    inputs = [X[:, :N], U, D, Y, P]
    nw, ng = nx * (N + 1) + n * N, nx * N
    # Index of z_j = (x_j, u_j) in w, (N, nz).
    j = np.arange(N)[:, None]
    zi = np.hstack([nx * j + np.arange(nx), nx * (N + 1) + n * j + np.arange(n)])

    x_next, sq_err = interval.map(N)(*inputs)
    f = ca.sum1(ca.sum2(sq_err))
    g = ca.vec(X[:, 1:] - x_next)

    c, G = grad_block.map(N)(*inputs)
    grad_f = ca.Function('grad_f', [w, p_all],
                         [ca.sum2(c), ca.vertcat(ca.vec(G[:nx, :]), ca.MX.zeros(nx),
                                                 ca.vec(G[nx:, :]))],
                         ['x', 'p'], ['f', 'grad_f_x'])

    xe, Jb = jac_block.map(N)(*inputs)      # Jb: (nx, nz N), block j in columns j nz ..
    r, k = np.meshgrid(np.arange(nx), np.arange(nz), indexing='ij')   # (nx, nz)
    rows_j = (nx * j[:, :, None] + r[None]).ravel()                     # (N, nx, nz)
    cols_j = zi[:, None, :].repeat(nx, axis=1).ravel()
    src_j = ((nz * j[:, :, None] + k[None]) * nx + r[None]).ravel()   # column-major of Jb
    rows_i = np.arange(ng)                                              # d g_j / d x_{j+1} = I
    cols_i = nx + np.arange(ng)
    src_i = nx * nz * N + np.arange(ng)
    values = ca.vertcat(-ca.vec(Jb), ca.MX.ones(ng))
    jac = _sparse(ca, (ng, nw), np.concatenate([rows_j, rows_i]),
                  np.concatenate([cols_j, cols_i]), values, np.concatenate([src_j, src_i]))
    jac_g = ca.Function('jac_g', [w, p_all], [ca.vec(X[:, 1:] - xe), jac], ['x', 'p'],
                        ['g', 'jac_g_x'])

    opts = options.ipopt()
    opts.update({'grad_f': grad_f, 'jac_g': jac_g})
    if options.hessian == 'exact':
        lam_f = ca.MX.sym('lam_f')
        lam_g = ca.MX.sym('lam_g', ng)
        Hb = hess_block.map(N)(*inputs, ca.reshape(lam_g, nx, N), lam_f)   # (n_tri, N)
        a_idx = np.array([a for a, _ in tri])
        b_idx = np.array([b for _, b in tri])
        hess_lag = ca.Function(
            'hess_lag', [w, p_all, lam_f, lam_g],
            [_sparse(ca, (nw, nw), zi[:, a_idx].ravel(), zi[:, b_idx].ravel(), ca.vec(Hb),
                     np.arange(N * len(tri)))],
            ['x', 'p', 'lam_f', 'lam_g'], ['triu_hess_gamma_x_x'])
        opts['hess_lag'] = hess_lag
    nlp = ca.nlpsol('tdectl_bound', 'ipopt', {'x': w, 'p': p_all, 'f': f, 'g': g}, opts)
    errors = ca.Function('bound_errors', [w, p_all], [sq_err])
    return nlp, errors, tmp


def compute_bound(cfg: Config, *, grid: Optional[float] = None,
                  duration: Optional[float] = None, model: Optional[RobotModel] = None,
                  symbolic: Optional[SymbolicModel] = None,
                  solver: Optional[BoundSolver] = None, initial: Optional[BoundResult] = None,
                  options: Optional[SolverOptions] = None,
                  config_path: Optional[str] = None) -> BoundResult:
    """
    Compute the physical-limit bound of ``cfg`` (method and meaning: module docstring).

    Parameters
    ----------
    cfg:
        The configuration (plant, limits, reference, disturbance, ``q0``,
        ``qd0``, control period; the law and its gains play no part).
    grid:
        Torque grid, s, a whole multiple of ``control_period`` (default
        0.01 s, or the grid of ``solver``).
    duration:
        Horizon ``T``, s, a whole multiple of ``grid`` (default
        ``simulation.duration``, or the horizon of ``solver``).
    model, symbolic:
        A plant model replacing the one ``cfg.plant`` describes, and its
        CasADi counterpart (derived for the core models when omitted).
    solver:
        A :class:`BoundSolver` built before for the same structure: reused,
        no rebuild (repeated solves on varied configurations).
    initial:
        A previous :class:`BoundResult` of the same layout to start from.
    options:
        IPOPT settings for a new solver (ignored when ``solver`` is given).
    config_path:
        Recorded in the result.

    Raises
    ------
    ConfigError
        Grid or duration not a whole multiple, unsupported model, or a
        ``solver`` built for another structure.
    CasadiMissingError
        CasADi is not installed (``pip install "tdectl_ros[bound]"``).

    """
    build_time = 0.0
    if solver is None:
        solver = BoundSolver.for_config(cfg, grid=DEFAULT_GRID if grid is None else grid,
                                        duration=duration, model=model, symbolic=symbolic,
                                        options=options)
        build_time = solver.build_time
    else:
        lay = solver.layout
        if grid is not None and _whole(grid / lay.grid) != 1:
            raise ConfigError(f'grid: the solver was built for {lay.grid:g} s, got {grid:g} s')
        if duration is not None and _whole(duration / lay.duration) != 1:
            raise ConfigError(f'duration: the solver was built for {lay.duration:g} s, '
                              f'got {duration:g} s')
    return solver.solve(cfg, model=model, symbolic=symbolic, initial=initial,
                        config_path=config_path, build_time=build_time)
