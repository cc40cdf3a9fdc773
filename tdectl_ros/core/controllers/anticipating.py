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
law (:class:`~.proposed.BacksteppingTDE`, unchanged) track ``r`` instead of
``yd``.

What it uses.  Only what a model-free user has: the TDE inertia ``Mbar``,
the torque limits, the measured positions (and the efforts the robot
reports), the reference (evaluated at future times) and the data it logs
itself.  No ``M(q)``, ``C``, ``G``, disturbance model or optimal trajectory.

1. *Logging.*  Every step adds the measured position, velocity and
   acceleration (centred differences of the positions at ``t - L``) and the
   torque applied around them (mean of the two intervals, the reported
   effort when the tracker uses it) to cells of ``Delta`` seconds
   (``anticipation.grid``), in place (no allocation in the control step).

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
computed inline (``inline_planning``); in a node a
:class:`~tdectl_ros.core.planning.worker.PlannerWorker` (or a planner
process receiving the pickled request) computes it and offers it back
(:meth:`AnticipatingTDE.offer_plan`, one reference assignment); a plan that
has not arrived at its install step is counted as late and dropped, and the
plan in force stays.  When the planner is on time the numbers are identical
to the inline ones.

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

import bisect
from dataclasses import dataclass, field
import math
from typing import Any, Optional, Sequence, Tuple

import numpy as np

from .base import Controller, StepResult
from .proposed import BacksteppingParams, BacksteppingTDE
from ..errors import ConfigError
from ..planning.planner import (compute_plan, MODE_LEARNING, Plan, PlannerConstants,
                                PlannerSettings, PlanRequest)
from ..reference import Reference
from ..saturation import TorqueLimits

__all__ = ['AnticipatingParams', 'AnticipatingState', 'AnticipatingTDE', 'PlannerStats']


@dataclass(frozen=True)
class AnticipatingParams:
    """Parameters: the tracker's (the proposed law's) and the planner's."""

    tracker: BacksteppingParams
    planner: PlannerSettings = field(default_factory=PlannerSettings)

    @property
    def velocity_source(self) -> str:
        """Return the tracker's velocity source (read by the simulator)."""
        return self.tracker.velocity_source

    @property
    def u_prev_source(self) -> str:
        """Return the tracker's ``u(t - L)`` source."""
        return self.tracker.u_prev_source

    @property
    def mbar(self) -> np.ndarray:
        """Return the tracker's TDE inertia."""
        return self.tracker.mbar


@dataclass
class PlannerStats:
    """Counters of the plan hand-over since the last reset."""

    requests: int = 0
    installed: int = 0
    late: int = 0
    seconds_total: float = 0.0
    seconds_max: float = 0.0


@dataclass
class AnticipatingState:
    """Mutable state of :class:`AnticipatingTDE` (the tracker keeps its own)."""

    tracker: Any
    k: int
    t_reset: float
    t_1: float
    t_2: float
    q_1: np.ndarray
    q_2: np.ndarray
    u_last: np.ndarray          # torque over the last interval (applied or reported), N m
    u_applied: np.ndarray       # the torque this law returned at the last step, N m
    cell: int                   # index of the cell being accumulated
    acc_t: float
    acc_u: np.ndarray
    acc_a: np.ndarray
    acc_n: int
    log_t: np.ndarray           # ring buffers of completed cells
    log_u: np.ndarray
    log_a: np.ndarray
    log_len: int
    log_head: int
    acc_q: np.ndarray = field(default_factory=lambda: np.zeros(0))
    acc_qd: np.ndarray = field(default_factory=lambda: np.zeros(0))
    log_q: np.ndarray = field(default_factory=lambda: np.zeros(0))
    log_qd: np.ndarray = field(default_factory=lambda: np.zeros(0))
    scratch: np.ndarray = field(default_factory=lambda: np.zeros(0))
    plan: Optional[Plan] = None
    plan_edges: list = field(default_factory=list)   # the plan's cell boundaries after its start
    plan_jumps: list = field(default_factory=list)   # (member, joint, jumps) with jumps
    pending: Optional[Tuple[int, int]] = None        # (request id, install step)
    queued: Optional[PlanRequest] = None             # for take_plan_request()
    forget: bool = False
    stats: PlannerStats = field(default_factory=PlannerStats)


class AnticipatingTDE(Controller):
    """The anticipating law: a planned feasible reference tracked by the proposed law."""

    name = 'anticipating'

    def __init__(self, params: AnticipatingParams, reference: Optional[Reference],
                 limits: TorqueLimits, period: float, *, batch: Optional[int] = None,
                 member_references: Optional[Sequence[Reference]] = None,
                 inline_planning: bool = True, backend: str = 'auto'):
        self._references: Tuple[Reference, ...] = ()
        self._periods: Tuple[Optional[float], ...] = ()
        self._init_done = False
        if batch is not None:
            if member_references is None or len(member_references) != batch:
                got = 0 if member_references is None else len(member_references)
                raise ConfigError(f'anticipating: expected one reference per batch member '
                                  f'({batch}), got {got}')
            self._references = tuple(member_references)
        self._offered: Optional[Plan] = None
        self._next_request_id = 1        # unique over resets: a stale plan never matches
        self.inline_planning = bool(inline_planning)
        self.tracker = BacksteppingTDE(params.tracker, reference, limits, period, batch=batch,
                                       backend=backend)
        super().__init__(params, reference, limits, period, batch=batch)
        # the law's steps are the tracker's (the planner is numpy): report its backend
        self.backend = self.tracker.backend
        if batch is None and reference is not None:
            self._references = (reference,)
        self._set_periods()
        self._init_done = True

    # ----------------------------------------------------------- parameters
    def _check_params(self, params: Any) -> None:
        if not isinstance(params, AnticipatingParams):
            raise ConfigError(f'expected AnticipatingParams, got {type(params).__name__}')
        s = params.planner
        L = self.period
        self._install_steps = max(1, int(round(s.install_delay / L)))
        self._replan_steps = max(1, int(round(s.replan_period / L)))
        if self._replan_steps <= self._install_steps:
            raise ConfigError(f'anticipation.replan_period: expected more than '
                              f'install_delay ({s.install_delay} s), got {s.replan_period} s')
        if s.grid < L:
            raise ConfigError(f'anticipation.grid: expected at least one control period '
                              f'({L} s), got {s.grid} s')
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
        self.tracker.set_params(params.tracker)
        changed = params.planner != self.params.planner
        self._check_params(params)
        self.params = params
        self._set_periods()
        if changed:
            self._forget()

    # ----------------------------------------------------------- reference
    @property  # type: ignore[override]
    def reference(self) -> Optional[Reference]:
        """Return the desired trajectory (single robot)."""
        return self._reference

    @reference.setter
    def reference(self, value: Optional[Reference]) -> None:
        self._reference = value
        if getattr(self, 'tracker', None) is not None:
            self.tracker.reference = value
        if not getattr(self, '_init_done', False):
            return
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
        st = self.state
        if st is None:
            return
        B = 1 if self.batch is None else self.batch
        cap = self._capacity
        st.log_t = np.zeros(cap)
        st.log_u, st.log_a, st.log_q, st.log_qd = (np.zeros((cap, B, self.n_joints))
                                                   for _ in range(4))
        st.log_len = st.log_head = 0
        st.acc_n = 0
        st.acc_t = 0.0
        for arr in (st.acc_u, st.acc_a, st.acc_q, st.acc_qd):
            arr.fill(0.0)
        st.forget = True

    @property
    def periods(self) -> Tuple[Optional[float], ...]:
        """Return the reference period of each member (``None``: not periodic)."""
        return self._periods

    # ----------------------------------------------------------- state
    def _initial_state(self, t, q, qd, u_prev):
        self.tracker.reset(t, q, qd, u_prev)
        shape = q.shape
        B = 1 if self.batch is None else self.batch
        n = self.n_joints
        cap = self._capacity
        self._offered = None
        return AnticipatingState(
            tracker=self.tracker.state, k=0, t_reset=float(t), t_1=float(t), t_2=float(t),
            q_1=q.copy(), q_2=q.copy(), u_last=u_prev.copy(), u_applied=u_prev.copy(),
            cell=0, acc_t=0.0, acc_u=np.zeros(shape), acc_a=np.zeros(shape), acc_n=0,
            log_t=np.zeros(cap), log_u=np.zeros((cap, B, n)), log_a=np.zeros((cap, B, n)),
            log_len=0, log_head=0, acc_q=np.zeros(shape), acc_qd=np.zeros(shape),
            log_q=np.zeros((cap, B, n)), log_qd=np.zeros((cap, B, n)),
            scratch=np.zeros((2,) + shape))

    @property
    def stats(self) -> PlannerStats:
        """Return the hand-over counters (requests, installed, late, planner time)."""
        if self.state is None:
            return PlannerStats()
        return self.state.stats

    # ----------------------------------------------------------- plan hand-over
    def take_plan_request(self) -> Optional[PlanRequest]:
        """
        Return the plan request made at the last step, once (worker mode).

        ``None`` when there is none, or in inline mode (the law computes its
        plans itself).  Pass it to :class:`PlannerWorker`; the plan must be
        offered back before the request's ``install_step``.
        """
        if self.state is None:
            return None
        req, self.state.queued = self.state.queued, None
        return req

    def offer_plan(self, plan: Plan) -> None:
        """
        Offer a finished plan (callable from another thread).

        The hand-over is one reference assignment; the law reads it once, at
        the install step of the pending request, and uses it only if it
        answers that request.
        """
        self._offered = plan

    # ----------------------------------------------------------- one step
    def _log(self, t: float, q: np.ndarray, u_meas: Optional[np.ndarray]) -> None:
        st = self.state
        reported = u_meas is not None and self.params.tracker.u_prev_source == 'measured'
        u_now: np.ndarray = u_meas if reported and u_meas is not None else st.u_applied
        if self._capacity and st.k >= 2:
            h1 = t - st.t_1
            h2 = st.t_1 - st.t_2
            if h1 > 0.0 and h2 > 0.0:
                cell = int(math.floor((st.t_1 - st.t_reset) / self.params.planner.grid + 1e-9))
                if cell != st.cell:
                    self._flush()
                    st.cell = cell
                # in place, no allocation: the position, velocity and acceleration at
                # t - L (centred differences) and the torque applied around it
                d1, d2 = st.scratch[0], st.scratch[1]
                np.subtract(q, st.q_1, out=d1)
                np.subtract(st.q_1, st.q_2, out=d2)
                d1 *= 1.0 / h1
                d2 *= 1.0 / h2
                np.subtract(d1, d2, out=d2)
                d2 *= 2.0 / (h1 + h2)
                st.acc_a += d2
                np.subtract(q, st.q_2, out=d1)
                d1 *= 1.0 / (h1 + h2)
                st.acc_qd += d1
                st.acc_q += st.q_1
                np.add(st.u_last, u_now, out=d1)
                d1 *= 0.5
                st.acc_u += d1
                st.acc_t += st.t_1
                st.acc_n += 1
        st.u_last = u_now

    def _flush(self) -> None:
        st = self.state
        if st.acc_n == 0:
            return
        cap = self._capacity
        i = st.log_head
        inv = 1.0 / st.acc_n
        st.log_t[i] = st.acc_t * inv
        for acc, log in ((st.acc_u, st.log_u), (st.acc_a, st.log_a), (st.acc_q, st.log_q),
                         (st.acc_qd, st.log_qd)):
            np.multiply(acc.reshape(log.shape[1:]), inv, out=log[i])
            acc.fill(0.0)
        st.log_head = (i + 1) % cap
        st.log_len = min(st.log_len + 1, cap)
        st.acc_t = 0.0
        st.acc_n = 0

    def _install(self) -> None:
        st = self.state
        assert st.pending is not None
        rid = st.pending[0]
        st.pending = None
        plan = self._offered
        if plan is not None and plan.request_id == rid:
            st.plan = plan
            st.plan_edges = plan.edges.tolist()
            st.plan_jumps = [(b, i, jumps) for b, member in enumerate(plan.jumps)
                             for i, jumps in enumerate(member) if jumps]
            st.forget = False
            st.stats.installed += 1
            st.stats.seconds_total += plan.compute_seconds
            st.stats.seconds_max = max(st.stats.seconds_max, plan.compute_seconds)
        else:
            st.stats.late += 1

    def _plan_at(self, t: float):
        """Return ``(e, ed, w, cell)`` of the plan in force at ``t``, or None outside it."""
        plan = self.state.plan
        if plan is None:
            return None
        rel = t - plan.t_start
        j = bisect.bisect_right(self.state.plan_edges, rel + 1e-9) - 1
        if rel < -1e-9 or j >= plan.w.shape[-1]:
            return None
        tau = rel - self.state.plan_edges[j]
        w = plan.w[:, :, j]
        e = plan.e[:, :, j] + plan.ed[:, :, j] * tau + 0.5 * w * tau * tau
        ed = plan.ed[:, :, j] + w * tau
        for b, i, jumps in self.state.plan_jumps:     # a step of the reference in the plan
            for tj, dy, dv in jumps:
                if t >= tj:
                    e[b, i] -= dy + dv * (t - tj)
                    ed[b, i] -= dv
        if self.batch is None:
            return e[0], ed[0], w[0], j
        return e, ed, w, j

    def _log_copy(self, arr: np.ndarray) -> np.ndarray:
        """Return the logged cells of ``arr`` in time order (a read-only copy)."""
        st = self.state
        start = st.log_head - st.log_len
        if start >= 0:
            out = arr[start:st.log_head].copy()
        else:
            out = np.concatenate([arr[start:], arr[:st.log_head]])
        out.flags.writeable = False
        return out

    def _request(self, t: float) -> None:
        st = self.state
        install = st.k + self._install_steps
        t_start = t + self._install_steps * self.period
        plan = st.plan
        at = self._plan_at(t_start) if plan is not None else None
        if at is None:
            e0 = ed0 = w0 = self._zeros_bn
        else:
            e0, ed0, w0 = (a.reshape(self._zeros_bn.shape).copy() for a in at[:3])
            for arr in (e0, ed0, w0):
                arr.flags.writeable = False
        req = PlanRequest(
            request_id=self._next_request_id, step=st.k, install_step=install, t_start=t_start,
            e0=e0, ed0=ed0, w0=w0, cell_t=self._log_copy(st.log_t),
            cell_u=self._log_copy(st.log_u), cell_acc=self._log_copy(st.log_a),
            cell_q=self._log_copy(st.log_q), cell_qd=self._log_copy(st.log_qd),
            references=self._references, periods=self._periods, mbar=self._mbar_bn,
            lower=self.limits.lower_array, upper=self.limits.upper_array,
            settings=self.params.planner, constants=self._constants,
            previous=None if st.forget else plan)
        self._next_request_id += 1
        st.pending = (req.request_id, install)
        st.stats.requests += 1
        if self.inline_planning:
            self._offered = compute_plan(req)
        else:
            st.queued = req

    def step_arrays(self, t: float, q: np.ndarray, qd: Optional[np.ndarray],
                    yd: np.ndarray, yd_dot: np.ndarray, yd_ddot: np.ndarray,
                    u_meas: Optional[np.ndarray] = None) -> StepResult:
        """One control period: log, install a due plan, track ``yd + e``, maybe request."""
        st = self.state
        self._log(t, q, u_meas)
        if st.pending is not None and st.k >= st.pending[1]:
            self._install()
        at = self._plan_at(t)
        if at is None:
            res = self.tracker.step_arrays(t, q, qd, yd, yd_dot, yd_ddot, u_meas)
            offset = np.zeros_like(yd)
        else:
            e, ed, w, j = at
            res = self.tracker.step_arrays(t, q, qd, yd + e, yd_dot + ed, yd_ddot + w, u_meas)
            offset = e
        diag = dict(res.diagnostics)
        diag['yd'] = yd
        diag['yd_dot'] = yd_dot
        diag['error'] = q - yd
        diag['plan_offset'] = offset
        self._plan_diagnostics(diag, None if at is None else at[3], yd.shape)
        st.u_applied = res.u
        st.t_2, st.t_1 = st.t_1, float(t)
        st.q_2, st.q_1 = st.q_1, q
        if self._capacity and st.pending is None and st.k >= self._first_step \
                and (st.k - self._first_step) % self._replan_steps == 0:
            self._request(float(t))
        st.k += 1
        return StepResult(res.tau_cmd, res.u, res.saturated, diag)

    def _plan_diagnostics(self, diag: dict, cell: Optional[int], shape) -> None:
        plan = self.state.plan
        if plan is None:
            mode = np.full(max(len(self._references), 1), float(MODE_LEARNING))
            diag['anticipation_mode'] = np.broadcast_to(
                mode[:, None] if self.batch is not None else mode, shape)
            return
        sl = 0 if self.batch is None else slice(None)
        diag['anticipation_mode'] = plan.mode[sl].astype(float)
        diag['inertia_hat'] = plan.inertia[sl]
        diag['model_error'] = plan.model_error[sl]
        if cell is not None:
            diag['tau_plan'] = plan.tau[sl, :, cell] if self.batch is not None \
                else plan.tau[0, :, cell]
            diag['demand_hat'] = plan.demand[sl, :, cell] if self.batch is not None \
                else plan.demand[0, :, cell]
