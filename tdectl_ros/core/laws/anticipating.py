"""
A model-free law that anticipates the torque limits (law ``anticipating``).

Method
======

A reactive law (every TDE law, the proposed one included) learns that the
torque is short only once the actuator saturates; the error then builds up
during the saturation and is recovered afterwards.  When the reference is
known in advance, the shortfall can be seen coming: this law plans a
reference ``r`` that the actuators can follow, spreading the unavoidable
error over the time around the saturation, and lets the TDE backstepping
law (law ``proposed``, :mod:`.backstepping`, unchanged) track ``r`` instead
of ``yd``.

What it uses.  Only what a model-free user has: the TDE inertia ``Mbar``,
the torque limits, the measured positions (and the efforts the robot
reports), the reference (evaluated at future times) and the data it logs
itself.  No ``M(q)``, ``C``, ``G``, disturbance model or optimal trajectory.

1. *Logging.*  Every step adds the measured position, velocity and
   acceleration (centred differences of the positions at ``t - L``) and the
   torque applied around them (mean of the two intervals, the reported
   effort when the tracker uses it) to cells of ``Delta`` seconds
   (``anticipation.grid``), in place (no allocation in the control step).
   The logging and the plan's evaluation are kernels
   (:mod:`~tdectl_ros.core.plan_kernels`); in a node, one robot's whole
   control step is one compiled call, and a plan request (copies of the
   cells) is built after the command is published.

2. *Demand models* (:mod:`~tdectl_ros.core.planning.demand`).  The torque
   the arm needs is learned per joint by linear regression on the logged
   cells, and separated into what depends on the arm's state and what
   depends on time::

       u_i = phi(q, qd, qdd) theta_i + sum_k (a_ik cos(w_k t) + b_ik sin(w_k t))

   * *State* (:mod:`~tdectl_ros.core.planning.features`): ``phi`` are
     features that span rigid-body dynamics and friction (gravity terms in
     the sines and cosines of the joint angles and their neighbouring sums
     and differences, inertia and Coriolis terms in those of all joints but
     the first times the accelerations and the products of velocities,
     viscous and Coulomb friction; 28 for two joints), the regressor form of
     Slotine and Li (1987) without its model.  Valid along any path once the
     region has been visited.
   * *Time* (:mod:`~tdectl_ros.core.planning.disturbance`): persistent
     periodic disturbances, their frequencies ``w_k`` (up to
     ``max_frequencies``, below ``max_frequency``) identified from the data
     beside the state features by separable least squares (a projected
     periodogram, then parabolic refinement), not assumed to divide any
     reference period; identified again every ``identify_period``.  For a
     periodic reference the harmonics of its period (``state_harmonics``)
     are candidates too.

   The candidates (all state features or only the accelerations and a
   constant, with ``0 .. max_frequencies`` frequencies, with or without the
   harmonics, three ridge weights around ``ridge``) are fitted on the last
   ``state_memory`` seconds; the one with the smallest forward-validation
   error ``sigma_i`` (fit on the data older than ``lead``, predict the last
   ``lead`` seconds from their measured states) is kept per joint.  For a
   periodic reference today's model is fitted as well (``fourier_model``:
   the accelerations and a Fourier series in the period ``P``, over
   ``memory_periods`` periods, ``N_i`` harmonics chosen by the same forward
   validation).  A model is refitted every ``refit_period`` of new data, one
   model per plan, and kept in the plan for the requests in between.

   A model of joint ``i`` is *credible* when at least ``min_data`` seconds
   are logged, ``sigma_i <= max_model_error`` times the joint's torque range
   and its inertia ``M_ii >= Mbar_i / 2``.  Its prediction has the
   uncertainty ``sigma_i g``: ``g = 1`` for today's model (a Fourier series
   in ``P`` predicts a phase it has seen), and for the state-and-time model
   the growth of a frequency error with the extrapolation ``D`` beyond the
   data of span ``T``, ``((D + T/2) / (lead/2 + T/2))^2`` (``band_growth``),
   times ``sqrt(h / h_max)`` where the leverage ``h`` of the state (its
   columns that do not multiply an acceleration, against the data's normal
   matrix) exceeds the largest of the data, ``h_max``: a state far from those
   visited is uncertain.  A cell is *trusted* by a model when that
   uncertainty is within the credibility threshold (and, for the Fourier
   series, some logged time with the same phase lies within ``lead`` of it);
   each cell takes its predicted torque from the trusted model with the
   smallest uncertainty.

3. *Plan* (:mod:`~tdectl_ros.core.planning.planner`).  A deviation
   ``e = r - yd`` per joint with piecewise-constant acceleration ``w_j`` on
   cells of ``grid`` up to ``coarse_after`` and of ``coarse_grid`` beyond,
   over ``horizon`` seconds, starting from the deviation, velocity and
   acceleration of the plan in force (plans join continuously) and
   minimising::

       sum_j Delta_j e_j^2 + rho_a sum_j Delta_j w_j^2 + rho_j sum_j (w_j - w_j-1)^2 / g_j
           + kappa_T (e_N^2 + T_T^2 e_dot_N^2)

   (``accel_weight``, ``jerk_weight``, ``terminal_weight``,
   ``terminal_time``), subject, in every cell that some model trusts, to::

       effort_min + m - b <= D(path) + M_ii (w_j - w_bar_j) <= effort_max - m + b

   where ``D(path)`` is the torque the model predicts along the path of the
   plan in force (its deviation ``e_bar``, acceleration ``w_bar``;
   ``linearise_at_plan``) over the cell (sampled ``sub_samples`` times), so
   that a deviation that changes gravity, coupling or the other joints'
   motion is seen by the next plan; ``m`` is ``margin`` times the torque
   range and ``b = deadband`` times the uncertainty: the plan acts only on
   limit violations the model is sure of, and leaves the smaller ones to the
   tracker.  Where no model is trusted, and for a joint without a credible
   model, the plan may ask at most ``return_torque`` of the torque range
   beyond the path (it returns to ``yd``, exactly zero once there).  Joints
   are planned in order; each sees the changes the ones before made, and may
   not push a joint whose model is trusted past that joint's limits through
   the coupling of the inertia (``coupling``).  Each joint is one
   bound-constrained strictly convex QP (:mod:`~tdectl_ros.core.planning.boxqp`,
   solved exactly).  Any reference that can be evaluated ahead is planned
   (periodic or not, multi-sines, incommensurate joints, constants); where a
   step of the reference (:meth:`~tdectl_ros.core.reference.Reference.jumps`)
   falls in a trusted part of the plan, ``r`` stays continuous across it and
   the plan moves the arm across the step within the limits.

4. *Tracking.*  The TDE law tracks ``r``, ``r_dot``, ``r_ddot``.  Its torque
   is ``u(t - L)`` plus a correction, so an error of the learned demand acts
   like a disturbance it corrects.  The models are refitted on data logged
   while following earlier plans, which corrects an inertia error: with a
   demand reconstructed as ``u + M_hat (yd_ddot - a)`` the plan's torque
   error after a period is ``(M - M_hat) w``; at the fixed point of this
   iteration ``M w = effort_max - m - D``, whatever ``M_hat``, and the
   iteration contracts for ``M_hat > M / 2`` (with ``M_hat = Mbar``, the
   TDE's deliberately small inertia, it diverges: ablation
   ``learn_inertia: false``).

Timing.  A plan is requested every ``replan_period`` from ``first_plan``
after a reset with an immutable snapshot (:class:`PlanRequest`: the logged
cells, the state of the plan in force at the install time, the previous
plan), computed by the pure function :func:`compute_plan`, and installed
exactly ``install_delay`` later, at a defined step.  Offline the plan is
computed inline (the ``inline`` flag of its planning capability,
:class:`~tdectl_ros.core.controller.Planning`); in a node a planner in
another process computes it
(:mod:`tdectl_ros.core.planning.process`) and offers it back
(:meth:`AnticipatingController.offer`, one reference assignment); a plan that
has not arrived at its install step is counted as late and dropped, and the
plan in force stays.  When the planner is on time the numbers are identical
to the inline ones.  When the planner is lost (it died or hangs:
:meth:`AnticipatingController.planner_lost`), the law plans no more and
returns to ``yd`` along a plan that starts from the plan in force and
minimises the same cost without limits (continuous in ``r``, ``r_dot``,
``r_ddot``: bumpless), then tracks ``yd`` as the reactive tracker; a planner
that is back (:meth:`AnticipatingController.planner_restored`) resumes at
the next request.

Assumptions, and when the law falls back to the reactive tracker:

* No model is credible yet (mode ``learning``), or none is any longer
  (``fallback``, e.g. a lumped term the models do not carry, or a region
  never visited): the plan in progress returns to ``yd`` with a capped
  acceleration; without a plan the law *is* the tracker (the same torques,
  bit for bit).
* The state features span the arm's dynamics to the first harmonic of its
  joint angles (joints numbered from the base); terms they miss show in the
  validation error.  Disturbances are persistent sums of sinusoids; others
  (steps, drifts) are left to the tracker.
* The demand along ``r`` is that along the plan in force plus
  ``M_ii (w - w_bar)``: valid for deviations that change slowly from plan to
  plan.  A plan that would need ``|e| > max_deviation`` (beyond the jumps
  of the reference) is not used (``fallback``).
* Joints are planned one after the other: the plan of joint ``i`` trades
  only its own error (the optimal-control bound also moves the other joints
  to help a saturated one; this law does not, so that it never degrades a
  joint that does not saturate).
* Lemma 1 must hold for the tracker (``tdectl check-gains``), as for the
  proposed law.

Diagnostics (per joint): ``plan_offset`` (``r - yd``), ``tau_plan`` (torque
the plan expects), ``demand_hat`` (learned demand along the path without the
joint's own plan acceleration), ``inertia_hat`` (learned ``M_ii``),
``model_error`` (``sigma_i``) and ``anticipation_mode`` (0 reactive, 1
learning, 2 active, 3 fallback); ``yd``, ``yd_dot`` and ``error`` refer to
the desired trajectory, the other signals are the tracker's (relative to
``r``).
"""
from dataclasses import dataclass, field, fields
import math
import time
from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

from . import backstepping
from .backstepping import BacksteppingParams
from .spec import ChangeKind, LawSpec, stack_flat
from .. import plan_kernels as PK
from ..backend import BOUND, numba_bound, numba_kernels
from ..controller import Controller, KernelController, PlannerStats, StepResult
from ..engine import _result, with_signals
from ..errors import ConfigError
from ..kernels import NROWS
from ..modes import UPrevSource
from ..planning.planner import (compute_plan, MODE_FALLBACK, MODE_LEARNING, Plan,
                                PlannerConstants, PlannerSettings, PlanRequest, return_plan)
from ..reference import Reference
from ..saturation import TorqueLimits

__all__ = ['AnticipatingParams', 'AnticipatingState', 'AnticipatingController', 'LAWS']

#: The tracker: law ``proposed`` of :mod:`.backstepping`.
TRACKER = backstepping.LAWS[0]


@dataclass(frozen=True)
class AnticipatingParams:
    """
    Parameters: the tracker's (the proposed law's) and the planner's.

    At run time the tracker's gains ramp and its discrete options switch as
    the proposed law's do; new planner settings apply at the next request
    (the plan in force stays, the logged data are dropped).
    """

    tracker: BacksteppingParams
    planner: PlannerSettings = field(default_factory=PlannerSettings)

    @property
    def velocity_source(self) -> Any:
        """Return the tracker's velocity source (read by the simulator)."""
        return self.tracker.velocity_source

    @property
    def u_prev_source(self) -> Any:
        """Return the tracker's ``u(t - L)`` source."""
        return self.tracker.u_prev_source

    @property
    def mbar(self) -> np.ndarray:
        """Return the tracker's TDE inertia."""
        return self.tracker.mbar

    def change_to(self, other: 'AnticipatingParams') -> ChangeKind:
        """Return how to go to ``other``: the tracker's change; a new planner alone ramps."""
        kind = self.tracker.change_to(other.tracker)
        if kind is ChangeKind.SAME and self.planner != other.planner:
            return ChangeKind.RAMP       # planner settings: taken at the ramp's first step
        return kind

    def interpolate(self, other: 'AnticipatingParams', w: float) -> 'AnticipatingParams':
        """Return the tracker interpolated and ``other``'s planner."""
        return AnticipatingParams(self.tracker.interpolate(other.tracker, w), other.planner)


def params_from_config(cfg: Any) -> AnticipatingParams:
    """Return the proposed law as tracker, plus the planner of a feasible reference."""
    a = cfg.anticipation
    planner = PlannerSettings(**{f.name: getattr(a, f.name) for f in fields(a)})
    return AnticipatingParams(backstepping.params_from_config(cfg), planner)


def stack(params: Sequence[AnticipatingParams]) -> AnticipatingParams:
    """Stack the trackers of a batch; the planner settings must be shared."""
    planners = {p.planner for p in params}
    if len(planners) != 1:
        raise ConfigError('anticipation: a batch must share the planner settings')
    return AnticipatingParams(stack_flat([p.tracker for p in params]), params[0].planner)


def _scalar(slot: int, kind: type = float) -> Any:
    """Return a property over ``A[slot]`` of :class:`AnticipatingState` (read as ``kind``)."""
    def get(self: 'AnticipatingState') -> Any:
        return kind(self.A[slot])

    def put(self: 'AnticipatingState', value: Any) -> None:
        self.A[slot] = value
    return property(get, put)


def _block(block: int) -> Any:
    """Return a read-only property: block ``block`` of ``V`` shaped like ``q`` (a view)."""
    def get(self: 'AnticipatingState') -> np.ndarray:
        m = self.V.size // PK.V_BLOCKS
        view: np.ndarray = self.V[block * m:(block + 1) * m].reshape(self.shape)
        return view
    return property(get)


@dataclass
class AnticipatingState:
    """
    Mutable state of :class:`AnticipatingController` (the tracker keeps its own).

    What the control step changes lives in flat vectors that the kernels of
    :mod:`~tdectl_ros.core.plan_kernels` read and write: ``A`` the scalars
    (``k``, ``t_1``, the cell being accumulated, ...; properties by name), ``V``
    the per-joint vectors (``q_1``, ``acc_u``, ...; views shaped like ``q``),
    the ring buffers of completed cells (``log_*``, and their flat views
    ``flat``) and the packed plan in force ``PL``.
    """

    shape: Tuple[int, ...]
    A: np.ndarray
    V: np.ndarray
    log_t: np.ndarray = field(default_factory=lambda: np.zeros(0))     # ring buffers of
    log_u: np.ndarray = field(default_factory=lambda: np.zeros(0))     # completed cells
    log_a: np.ndarray = field(default_factory=lambda: np.zeros(0))
    log_q: np.ndarray = field(default_factory=lambda: np.zeros(0))
    log_qd: np.ndarray = field(default_factory=lambda: np.zeros(0))
    flat: Tuple[np.ndarray, ...] = ()        # (log_t, log_u, log_a, log_q, log_qd) flat
    plan: Optional[Plan] = None
    PL: np.ndarray = field(default_factory=lambda: np.zeros(1))      # the plan packed
    plan_signals: Dict[str, np.ndarray] = field(default_factory=dict)
    pending: Optional[Tuple[int, int]] = None        # (request id, install step)
    due: Optional[Tuple[float, int, int]] = None     # a request noted: (t, step, id)
    queued: Optional[PlanRequest] = None             # a request built, for take_request()
    forget: bool = False
    lost: bool = False                               # no planner: reactive from now on
    returned: bool = False                           # the return plan has replaced the plan
    stats: PlannerStats = field(default_factory=PlannerStats)

    k = _scalar(PK.A_K, int)
    t_reset = _scalar(PK.A_TRESET)
    t_1 = _scalar(PK.A_T1)
    t_2 = _scalar(PK.A_T2)
    cell = _scalar(PK.A_CELL, int)
    acc_t = _scalar(PK.A_ACCT)
    acc_n = _scalar(PK.A_ACCN, int)
    log_len = _scalar(PK.A_LEN, int)
    log_head = _scalar(PK.A_HEAD, int)
    q_1 = _block(PK.V_Q1)
    q_2 = _block(PK.V_Q2)
    u_last = _block(PK.V_ULAST)
    u_applied = _block(PK.V_UAPP)
    acc_u = _block(PK.V_ACCU)
    acc_a = _block(PK.V_ACCA)
    acc_q = _block(PK.V_ACCQ)
    acc_qd = _block(PK.V_ACCQD)

    def allocate_logs(self, capacity: int) -> None:
        """Start empty ring buffers of ``capacity`` cells (and an empty cell)."""
        B = 1 if len(self.shape) == 1 else self.shape[0]
        n = self.shape[-1]
        self.log_t = np.zeros(capacity)
        self.log_u, self.log_a, self.log_q, self.log_qd = (np.zeros((capacity, B, n))
                                                           for _ in range(4))
        self.flat = (self.log_t,) + tuple(a.reshape(-1) for a in
                                          (self.log_u, self.log_a, self.log_q, self.log_qd))
        self.log_len = self.log_head = 0
        self.acc_n = 0
        self.acc_t = 0.0
        m = self.V.size // PK.V_BLOCKS
        self.V[PK.V_ACCU * m:(PK.V_ACCQD + 1) * m] = 0.0


def pack_plan(plan: Optional[Plan]) -> np.ndarray:
    """Return ``plan`` as the vector ``PL`` of :mod:`~tdectl_ros.core.plan_kernels` (read-only)."""
    if plan is None:
        packed = np.zeros(1)
    else:
        N = plan.w.shape[-1]
        if plan.e.shape[-1] != N + 1 or plan.edges.shape != (N + 1,):
            raise ValueError(f'plan: expected {N + 1} cell boundaries for {N} cells, got '
                             f'{plan.edges.shape} and e {plan.e.shape}')
        n = plan.e.shape[1]
        jumps = [(b * n + i, tj, dy, dv) for b, member in enumerate(plan.jumps)
                 for i, joint in enumerate(member) for tj, dy, dv in joint]
        packed = np.concatenate([
            [1.0, plan.t_start, float(N), float(len(jumps))], plan.edges, plan.e.ravel(),
            plan.ed.ravel(), plan.w.ravel(), np.asarray(jumps, dtype=float).ravel()])
    packed.flags.writeable = False
    return packed


class AnticipatingController(Controller):
    """The anticipating law: a planned feasible reference tracked by the proposed law."""

    name = 'anticipating'

    def __init__(self, spec: LawSpec, params: AnticipatingParams,
                 reference: Optional[Reference], limits: TorqueLimits, period: float, *,
                 batch: Optional[int] = None,
                 member_references: Optional[Sequence[Reference]] = None,
                 backend: str = 'auto', model: Any = None):
        if not isinstance(params, AnticipatingParams):
            raise ConfigError(f'expected AnticipatingParams, got {type(params).__name__}')
        self._references: Tuple[Reference, ...] = ()
        self._periods: Tuple[Optional[float], ...] = ()
        self._init_done = False
        if batch is not None:
            if member_references is None or len(member_references) != batch:
                got = 0 if member_references is None else len(member_references)
                raise ConfigError(f'anticipating: expected one reference per batch member '
                                  f'({batch}), got {got}')
            self._references = tuple(member_references)
        self.spec = spec
        self._offered: Optional[Tuple[Plan, np.ndarray]] = None
        self._newest: Optional[Plan] = None        # the last plan offered (installed or not)
        self._learned_from = 1      # request ids before this one learned from forgotten data
        self._constants_cache: Dict[Tuple[float, Tuple[int, ...]], np.ndarray] = {}
        self._next_request_id = 1        # unique over resets: a stale plan never matches
        self._inline = True
        self._state: Optional[AnticipatingState] = None
        self.tracker = KernelController(TRACKER, params.tracker, reference, limits, period,
                                        batch=batch, backend=backend)
        super().__init__(params, reference, limits, period, batch=batch)
        self._derive(params)
        self._scratch = np.zeros(PK.X_LEN * self.n_joints)
        self._use_kernels(self.tracker.backend)
        if batch is None and reference is not None:
            self._references = (reference,)
        self._set_periods()
        self.planning = self
        self._init_done = True

    # ----------------------------------------------------------- parameters
    def _derive(self, params: AnticipatingParams) -> None:
        s = params.planner
        L = self.period
        install = max(1, int(round(s.install_delay / L)))
        replan = max(1, int(round(s.replan_period / L)))
        if replan <= install:
            raise ConfigError(f'anticipation.replan_period: expected more than '
                              f'install_delay ({s.install_delay} s), got {s.replan_period} s')
        if s.grid < L:
            raise ConfigError(f'anticipation.grid: expected at least one control period '
                              f'({L} s), got {s.grid} s')
        self._install_steps = install
        self._replan_steps = replan
        self._first_step = int(math.ceil(s.first_plan / L - 1e-9))
        self._constants = PlannerConstants(s)
        B = 1 if self.batch is None else self.batch
        self._zeros_bn = np.zeros((B, self.n_joints))
        self._mbar_bn = np.broadcast_to(np.asarray(params.tracker.mbar, dtype=float),
                                        (B, self.n_joints)).copy()
        for arr in (self._zeros_bn, self._mbar_bn):
            arr.flags.writeable = False

    def set_params(self, params: Any) -> None:
        """
        Swap in new parameters, keeping the state.

        New tracker gains take effect at the next step.  New planner settings
        take effect at the next request; the plan in force stays, but the
        logged data are dropped (their cells may no longer fit the settings).
        """
        if not isinstance(params, AnticipatingParams):
            raise ConfigError(f'expected AnticipatingParams, got {type(params).__name__}')
        changed = params.planner != self.params.planner
        self._keep_due()
        self._derive(params)
        self.tracker.set_params(params.tracker)
        self.params = params
        self._set_periods()
        self._set_settings()
        if changed:
            self._forget()

    def change(self, old: Any, new: Any) -> ChangeKind:
        """Return how this law goes from ``old`` to ``new`` (the tracker's change rules)."""
        if not (isinstance(old, AnticipatingParams) and isinstance(new, AnticipatingParams)):
            return ChangeKind.SWITCH
        return old.change_to(new)

    def interpolate(self, a: Any, b: Any, w: float) -> Any:
        """Return the tracker's ramp with the new planner settings."""
        return a.interpolate(b, w)

    @property
    def measured_velocity(self) -> bool:
        """Whether the tracker takes the measured velocity."""
        return self.tracker.measured_velocity

    @property
    def reported_effort(self) -> bool:
        """Whether the tracker takes u(t - L) from the reported effort."""
        return self.tracker.reported_effort

    def _use_kernels(self, backend: str) -> None:
        """
        Run the law's own kernels (:mod:`~tdectl_ros.core.plan_kernels`) on ``backend``.

        ``numba``: the helpers of the ``anticipate`` group and, for one robot,
        the fused step with the tracker bound (compiled or loaded from the
        cache here: call it where no loop runs); ``python``: the functions as
        they are.  The backend reported is the tracker's (it runs the same one).
        """
        self.backend = backend
        self._fused: Any = None
        if backend != 'numba':
            self._pk: Any = PK
            return
        self._pk = numba_kernels('anticipate')
        if self.batch is None:
            self._fused = numba_bound(BOUND['anticipate'], TRACKER.kernel.step)

    def warm_up(self) -> float:
        """Compile or load the tracker's and the law's kernels now; return the seconds it took."""
        if self.backend != 'numba':
            return 0.0
        t0 = time.perf_counter()
        self.tracker.warm_up()
        self._use_kernels('numba')
        return time.perf_counter() - t0

    def switch_backend(self, backend: str) -> None:
        """Run the following steps on ``backend`` (same numbers; see :meth:`_use_kernels`)."""
        self.tracker.switch_backend(backend)
        self._use_kernels(self.tracker.backend)

    # ----------------------------------------------------------- reference
    def _reference_changed(self, value: Optional[Reference]) -> None:
        if getattr(self, 'tracker', None) is not None:
            self.tracker.reference = value
        if not getattr(self, '_init_done', False):
            return
        self._keep_due()
        if self.batch is None:
            self._references = () if value is None else (value,)
        self._set_periods()
        # What was learned belongs to the old reference; the plan in force
        # returns to the new reference from the next request on.
        self._forget()

    def _set_periods(self) -> None:
        self._periods = tuple(r.period for r in self._references)
        known = [p for p in self._periods if p is not None]
        s = self.params.planner
        window = s.state_memory
        if known and s.fourier_model:
            window = max(window, s.memory_periods * max(known))
        window = min(window, s.max_memory)
        self._capacity = int(math.ceil(window / s.grid)) + 2 if self._references else 0

    def _forget(self) -> None:
        """Drop the logged data and the models (not the plan in force)."""
        st = self._state
        if st is None:
            return
        st.allocate_logs(self._capacity)
        st.forget = True
        self._learned_from = self._next_request_id

    def _set_settings(self) -> None:
        """Copy the settings the step kernels read into the state (``A``)."""
        st = self._state
        if st is not None:
            st.A[PK.A_GRID] = self.params.planner.grid
            st.A[PK.A_USEU] = float(self.params.tracker.u_prev_source is UPrevSource.MEASURED)

    @property
    def periods(self) -> Tuple[Optional[float], ...]:
        """Return the reference period of each member (``None``: not periodic)."""
        return self._periods

    # ----------------------------------------------------------- state
    def reset(self, t: float, q: Any, qd: Any = None, u_prev: Any = None) -> None:
        """Reset the tracker and the law's own state (logs, plans) from a measurement."""
        q, qd, u_prev = self._vectors(q, qd, u_prev)
        self.tracker.reset(t, q, qd, u_prev)
        self._offered = None
        self._newest = None
        lost = self._state.lost if self._state is not None else False
        m = q.size
        V = np.zeros(PK.V_BLOCKS * m)
        for block, value in ((PK.V_Q1, q), (PK.V_Q2, q), (PK.V_ULAST, u_prev),
                             (PK.V_UAPP, u_prev)):
            V[block * m:(block + 1) * m] = np.ravel(value)
        st = AnticipatingState(shape=q.shape, A=np.zeros(PK.A_LEN_ALL), V=V, lost=lost)
        st.t_reset = st.t_1 = st.t_2 = float(t)
        st.A[PK.A_J] = -1.0
        st.allocate_logs(self._capacity)
        self._state = st
        self._set_settings()

    def snapshot(self) -> Optional[Dict[str, Any]]:
        """Return copies of the tracker's state and of the law's own (``None`` before a reset)."""
        if self._state is None:
            return None
        import copy
        return {'tracker': self.tracker.snapshot(), 'law': copy.deepcopy(self._state)}

    @property
    def ready(self) -> bool:
        """Whether the law has been reset (it may step)."""
        return self._state is not None

    @property
    def state(self) -> Optional[AnticipatingState]:
        """Return the law's own state: the live object, to inspect (changing it is undefined)."""
        return self._state

    @property
    def stats(self) -> PlannerStats:
        """Return the hand-over counters (requests, installed, late, planner time)."""
        if self._state is None:
            return PlannerStats()
        return self._state.stats

    # ----------------------------------------------------------- the Planning capability
    @property
    def inline(self) -> bool:
        """Whether the law computes its plans inside its step (offline, lock-step)."""
        return self._inline

    @inline.setter
    def inline(self, value: bool) -> None:
        self._inline = bool(value)

    def take_request(self) -> Optional[PlanRequest]:
        """
        Return the plan request made at the last step, once.

        ``None`` when there is none, or in inline mode (the law computes its
        plans itself).  The plan must be offered back before the request's
        ``install_step``.
        """
        st = self._state
        if st is None:
            return None
        if st.queued is None:
            return self._build_due()
        req, st.queued = st.queued, None
        return req

    def offer(self, plan: Plan) -> None:
        """
        Offer a finished plan (callable from another thread).

        The plan is packed for the step kernels here, in the caller's thread;
        the hand-over is then one reference assignment; the law reads it once,
        at the install step of the pending request, and uses it only if it
        answers that request.
        """
        self._offered = (plan, pack_plan(plan))
        self._newest = plan

    def planner_lost(self) -> None:
        """
        No plan will come: return to ``yd`` bumplessly and plan no more.

        The plan in force is replaced, at the next step, by the return plan
        from its current deviation, velocity and acceleration; the pending
        request is dropped (counted as late).
        """
        if self._state is not None:
            self._state.lost = True

    def planner_restored(self) -> None:
        """Resume the plan requests at the next replan step: a planner is back."""
        if self._state is not None:
            self._state.lost = False
            self._state.returned = False

    # ----------------------------------------------------------- one step
    def _install(self) -> None:
        st = self._state
        assert st is not None and st.pending is not None
        rid = st.pending[0]
        st.pending = None
        offered = self._offered
        if offered is not None and offered[0].request_id == rid:
            self._set_plan(*offered)
            st.forget = False
            plan = offered[0]
            st.stats.installed += 1
            st.stats.seconds_total += plan.compute_seconds
            st.stats.seconds_max = max(st.stats.seconds_max, plan.compute_seconds)
        else:
            st.stats.late += 1

    def _set_plan(self, plan: Optional[Plan], packed: Optional[np.ndarray] = None) -> None:
        """Put ``plan`` in force (packed for the kernels, its per-plan signals made once)."""
        st = self._state
        assert st is not None
        st.plan = plan
        st.PL = pack_plan(plan) if packed is None else packed
        st.plan_signals = {}
        if plan is not None:
            sl: Any = 0 if self.batch is None else slice(None)
            st.plan_signals = {'anticipation_mode': plan.mode[sl].astype(float),
                               'inertia_hat': plan.inertia[sl],
                               'model_error': plan.model_error[sl]}

    def _plan_at(self, t: float) -> Optional[Tuple[np.ndarray, np.ndarray, np.ndarray, int]]:
        """Return ``(e, ed, w, cell)`` of the plan in force at ``t``, or None outside it."""
        st = self._state
        assert st is not None
        e, ed, w = (np.empty(st.shape) for _ in range(3))
        j = self._pk.plan_eval(st.PL, float(t), e.size, e.reshape(-1), ed.reshape(-1),
                               w.reshape(-1))
        if j < 0:
            return None
        return e, ed, w, j

    def _log_copy(self, arr: np.ndarray) -> np.ndarray:
        """Return the logged cells of ``arr`` in time order (a read-only copy)."""
        st = self._state
        assert st is not None
        start = st.log_head - st.log_len
        if start >= 0:
            out = arr[start:st.log_head].copy()
        else:
            out = np.concatenate([arr[start:], arr[:st.log_head]])
        out.flags.writeable = False
        copy: np.ndarray = out
        return copy

    def _current(self, t_start: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the plan in force's ``(e, ed, w)`` at ``t_start``, ``(B, n)``, read-only."""
        assert self._state is not None
        at = self._plan_at(t_start) if self._state.plan is not None else None
        if at is None:
            return self._zeros_bn, self._zeros_bn, self._zeros_bn
        e, ed, w = (a.reshape(self._zeros_bn.shape) for a in at[:3])
        for arr in (e, ed, w):
            arr.flags.writeable = False
        return e, ed, w

    def _request(self, t: float, k: int) -> None:
        """
        Request a plan at the step ``k`` at ``t``, to install ``install_delay`` later.

        Inline, the plan is computed here.  Otherwise the request is only
        noted: :meth:`take_request` builds it (copies of the logged cells), so
        a real-time loop can publish its command first; the state it is built
        from does not change before the next step, which builds it first if
        nobody took it (:meth:`_keep_due`).
        """
        st = self._state
        assert st is not None
        rid = self._next_request_id
        self._next_request_id += 1
        st.pending = (rid, k + self._install_steps)
        st.stats.requests += 1
        st.due = (t, k, rid)
        if self._inline:
            req = self._build_due()
            assert req is not None
            self.offer(compute_plan(req))

    def _build_due(self) -> Optional[PlanRequest]:
        """Build the noted request (see :meth:`_request`), once; ``None`` when none is due."""
        st = self._state
        if st is None or st.due is None:
            return None
        t, k, rid = st.due
        st.due = None
        t_start = t + self._install_steps * self.period
        e0, ed0, w0 = self._current(t_start)
        return PlanRequest(
            request_id=rid, step=k, install_step=k + self._install_steps, t_start=t_start,
            e0=e0, ed0=ed0, w0=w0, cell_t=self._log_copy(st.log_t),
            cell_u=self._log_copy(st.log_u), cell_acc=self._log_copy(st.log_a),
            cell_q=self._log_copy(st.log_q), cell_qd=self._log_copy(st.log_qd),
            references=self._references, periods=self._periods, mbar=self._mbar_bn,
            lower=self.limits.lower_array, upper=self.limits.upper_array,
            settings=self.params.planner, constants=self._constants,
            previous=None if st.forget else st.plan, learned=self._learned(st))

    def _learned(self, st: AnticipatingState) -> Optional[Plan]:
        """
        Return the newest plan when it is newer than the one in force (``PlanRequest.learned``).

        A plan that came after its install step is dropped, but its fitted
        models are newer than those of the plan in force: a request continues
        from them instead of fitting again (measured: late plans otherwise cost
        the planner twice the CPU, and are later still).  Inline every plan is
        installed, so this is ``None`` there; nothing learned before the last
        :meth:`_forget` is used.
        """
        newest = self._newest
        if newest is None or newest is st.plan or newest.request_id < self._learned_from:
            return None
        return newest

    def _keep_due(self) -> None:
        """Build a noted request now, before the state it reads changes (for take_request)."""
        st = self._state
        if st is not None and st.due is not None:
            st.queued = self._build_due()

    def _go_reactive(self, t: float) -> None:
        """Replace the plan in force by the return plan from its state at ``t`` (bumpless)."""
        st = self._state
        assert st is not None
        if st.pending is not None:
            st.pending = None
            st.stats.late += 1
        st.queued = None
        st.due = None
        if st.plan is None or st.plan.is_zero():
            self._set_plan(None)
            return
        e0, ed0, w0 = self._current(t)
        self._set_plan(return_plan(st.plan, t, e0, ed0, w0, self._constants))

    def _begin(self, t: float) -> AnticipatingState:
        """Before the step at ``t``: back to ``yd`` if the planner is lost, install a due plan."""
        st = self._state
        if st is None:
            raise RuntimeError('controller.step() called before reset()')
        self._keep_due()
        if st.lost and not st.returned:
            self._go_reactive(t)
            st.returned = True
        if st.pending is not None and st.k >= st.pending[1]:
            self._install()
        return st

    def _end(self, st: AnticipatingState, t: float) -> None:
        """After the step ``st.k - 1`` at ``t``: request a plan when one is due."""
        k = st.k - 1
        if self._capacity and not st.lost and st.pending is None \
                and k >= self._first_step and (k - self._first_step) % self._replan_steps == 0:
            self._request(t, k)

    def step(self, t: float, q: Any, qd: Any = None, u_meas: Any = None) -> StepResult:
        """
        One control period on the measurement ``q`` at ``t`` (see :meth:`Controller.step`).

        One robot on the numba kernels with a reference they can evaluate:
        one compiled call (:func:`~tdectl_ros.core.plan_kernels.bound_anticipating_step`)
        checks the inputs, evaluates the reference and the plan, steps the
        tracker and logs the sample; otherwise the checks, the reference and
        :meth:`step_arrays` run as for every law.  The same numbers either way.
        """
        fused = self._fused
        engine: Any = self.tracker.engine          # a numba engine when fused is set
        if fused is None or engine.R is None:
            return super().step(t, q, qd, u_meas)
        t = float(t)
        st = self._begin(t)
        rows, sat = engine.call(fused, t, q, qd, u_meas, 1, st.A, st.V, *st.flat, st.PL,
                                self._scratch)
        n = self.n_joints
        res = _result(rows[:NROWS], sat)
        j = int(st.A[PK.A_J])
        extra = {'plan_offset': rows[NROWS]}
        self._plan_diagnostics(extra, None if j < 0 else j, (n,))
        diag = with_signals(res.diagnostics, extra)
        self._end(st, t)
        return StepResult(res.tau_cmd, res.u, res.saturated, diag)

    def step_arrays(self, t: float, q: np.ndarray, qd: Optional[np.ndarray],
                    yd: np.ndarray, yd_dot: np.ndarray, yd_ddot: np.ndarray,
                    u_meas: Optional[np.ndarray] = None) -> StepResult:
        """One control period: install a due plan, track ``yd + e``, log, maybe request."""
        t = float(t)
        st = self._begin(t)
        at = self._plan_at(t)
        if at is None:
            res = self.tracker.step_arrays(t, q, qd, yd, yd_dot, yd_ddot, u_meas)
            offset = self._constant(0.0, yd.shape)
        else:
            e, ed, w, j = at
            res = self.tracker.step_arrays(t, q, qd, yd + e, yd_dot + ed, yd_ddot + w, u_meas)
            offset = e
        qf = np.ascontiguousarray(q, dtype=float).reshape(-1)
        m = qf.size
        um = qf if u_meas is None else np.ascontiguousarray(u_meas, dtype=float).reshape(-1)
        pk = self._pk
        pk.log_step(st.A, st.V, *st.flat, t, qf, um, int(u_meas is not None), m)
        pk.finish(st.A, st.V, t, qf, np.ascontiguousarray(res.u, dtype=float).reshape(-1), 0, m)
        extra = {'yd': yd, 'yd_dot': yd_dot, 'error': q - yd, 'plan_offset': offset}
        self._plan_diagnostics(extra, None if at is None else at[3], yd.shape)
        # the tracker's other signals as they are: no copy, nothing built per step
        diag = with_signals(res.diagnostics, extra)
        self._end(st, t)
        return StepResult(res.tau_cmd, res.u, res.saturated, diag)

    def _constant(self, value: float, shape: Tuple[int, ...]) -> np.ndarray:
        """Return a read-only array of ``value`` shaped ``shape`` (made once, then reused)."""
        key = (value, shape)
        arr = self._constants_cache.get(key)
        if arr is None:
            arr = np.full(shape, value)
            arr.flags.writeable = False
            self._constants_cache[key] = arr
        return arr

    def _plan_diagnostics(self, diag: Dict[str, Any], cell: Optional[int],
                          shape: Tuple[int, ...]) -> None:
        st = self._state
        assert st is not None
        plan = st.plan
        if plan is None:
            code = MODE_FALLBACK if st.lost else MODE_LEARNING
            diag['anticipation_mode'] = self._constant(float(code), shape)
            return
        diag.update(st.plan_signals)
        if cell is not None:
            if self.batch is None:
                diag['tau_plan'] = plan.tau[0, :, cell]
                diag['demand_hat'] = plan.demand[0, :, cell]
            else:
                diag['tau_plan'] = plan.tau[:, :, cell]
                diag['demand_hat'] = plan.demand[:, :, cell]


def planner_fits_the_period(cfg: Any) -> Optional[str]:
    """Check the planner's timing in control periods: a request installs before the next one."""
    a, L = cfg.anticipation, cfg.control_period
    install = max(1, int(round(a.install_delay / L)))
    replan = max(1, int(round(a.replan_period / L)))
    if replan <= install:
        return (f'anticipation.replan_period: expected more than install_delay '
                f'({a.install_delay} s = {install} periods of {L:g} s), got {a.replan_period} s '
                f'({replan} periods)')
    if a.grid < L:
        return (f'anticipation.grid: expected at least one control period ({L} s), got '
                f'{a.grid} s')
    return None


def _controller(spec: LawSpec, params: Any, reference: Optional[Reference],
                limits: TorqueLimits, period: float, **kwargs: Any) -> AnticipatingController:
    return AnticipatingController(spec, params, reference, limits, period, **kwargs)


LAWS: Tuple[LawSpec, ...] = (
    LawSpec('anticipating', 'the proposed law tracking a feasible reference planned ahead of '
            'the torque limits from its own data (model-free)', 'anticipating',
            params_from_config, backstepping.KERNEL,
            rules=TRACKER.rules + (planner_fits_the_period,), rate_gains=TRACKER.rate_gains,
            tunable=TRACKER.tunable, uses_mbar=True, options=TRACKER.options,
            measured_velocity=TRACKER.measured_velocity,
            reported_effort=TRACKER.reported_effort, controller=_controller, plans=True,
            member_references=True, stack=stack, kernel_groups=('anticipate',)),
)
