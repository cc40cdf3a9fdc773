"""
A model-free law that anticipates the torque limits (law ``anticipating``).

Method
======

A reactive law (every TDE law, the proposed one included) learns that the
torque is short only once the actuator saturates; the error then builds up
during the saturation and is recovered afterwards.  When the reference is
known in advance and repeats, the shortfall can be seen coming: this law
plans a reference ``r`` that the actuators can follow, spreading the
unavoidable error over the time around the saturation, and lets the TDE
backstepping law (law ``proposed``, :mod:`.backstepping`, unchanged) track
``r`` instead of ``yd``.

What it uses.  Only what a model-free user has: the TDE inertia ``Mbar``,
the torque limits, the measured positions (and the efforts the robot
reports), the reference (evaluated at future times) and the data it logs
itself.  No ``M(q)``, ``C``, ``G``, disturbance model or optimal trajectory.

1. *Logging.*  Every step adds the measured acceleration (second difference
   of the positions, centred at ``t - L``) and the torque applied around it
   (mean of the two intervals, the reported effort when the tracker uses it)
   to cells of ``Delta`` seconds (``anticipation.grid``).

2. *Demand model* (:mod:`~tdectl_ros.core.planning.demand`).  Per joint, a
   linear least-squares regression of the applied torque on the accelerations
   of all joints and a Fourier series in time with the reference period ``P``
   (``w = 2 pi / P``)::

       u_i = sum_j M_ij a_j + c_i0 + sum_{k=1..N_i} (c_ik cos(k w t) + s_ik sin(k w t))

   over the last ``memory_periods`` periods of cells.  ``M`` is an effective
   inertia (identified from whatever in the accelerations is not periodic:
   the start-up transient, saturation episodes, changes of plan; pulled
   weakly towards its previous estimate where the data do not excite it).
   The Fourier series carries everything else that repeats with the
   reference: gravity, Coriolis and friction along the path, and disturbances
   whose periods divide ``P``.  The torque that following ``yd`` needs, the
   *demand*, is then::

       D_i(t) = sum_j M_ij yd_ddot_j(t) + c_i0 + sum_k (c_ik cos(k w t) + s_ik sin(k w t))

   ``N_i`` (0 .. ``max_harmonics``) is chosen by forward validation: fit on
   the cells older than ``lead`` seconds, predict the torque of the last
   ``lead`` seconds from their accelerations, keep the ``N`` with the smallest
   RMS error ``sigma_i`` (N m).  The model of joint ``i`` is *credible* when
   at least ``min_data`` seconds are logged, ``sigma_i <= max_model_error``
   times the joint's torque range, ``M_ii >= Mbar_i / 2`` and the predicted
   demand stays within one torque range of the limits.

3. *Plan* (:mod:`~tdectl_ros.core.planning.planner`).  A deviation
   ``e = r - yd`` per joint with piecewise-constant acceleration ``w_j`` on
   cells of ``Delta`` over ``horizon`` seconds, starting from the deviation,
   velocity and acceleration of the plan in force (plans join continuously)
   and minimising::

       Delta sum_j e_j^2 + rho_a Delta sum_j w_j^2 + rho_j / Delta sum_j (w_j - w_{j-1})^2

   (``accel_weight``, ``jerk_weight``; the end is free), subject, in every
   cell where the model of a credible joint is trusted, to::

       effort_min + m - (D_min - b) <= M_ii w_j <= effort_max - m - (D_max - b)

   where ``D_min``, ``D_max`` bound the demand over the cell (sampled
   ``sub_samples`` times), ``m`` is ``margin`` times the torque range and
   ``b = deadband * sigma_i``: the plan acts only on limit violations the
   model is sure of, and leaves the smaller ones to the tracker, which
   handles them as it would without a plan.  A cell is *trusted* when some
   logged time with the same phase (modulo ``P``) lies within ``lead``
   seconds of it; in the first period this restricts the plan to where the
   extrapolation of the Fourier series has been validated, afterwards every
   cell is trusted.  Each joint is one bound-constrained strictly convex QP
   (:mod:`~tdectl_ros.core.planning.boxqp`, solved exactly).  A joint without
   a credible model gets no bounds: its plan returns smoothly to ``yd`` (and
   is exactly zero once there).

4. *Tracking.*  The TDE law tracks ``r``, ``r_dot``, ``r_ddot``.  Its torque
   is ``u(t - L)`` plus a correction, so an error of the learned demand acts
   like a disturbance it corrects.  The model is refitted on data logged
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

* The reference has a period (:attr:`Reference.period`: sinusoids with
  commensurate frequencies).  Otherwise the law *is* the tracker (mode
  ``reactive``: the same torques, bit for bit).
* The lumped term repeats with ``P``: the plant along the path, and
  disturbances whose periods divide ``P``.  If it does not, the validation
  error stays large, the model is not credible and the law does not
  anticipate (mode ``learning``, or ``fallback`` once a model had been
  credible); a plan in progress returns smoothly to ``yd``.  In the first
  period this cannot be told yet: early plans rest on the extrapolation
  having been validated over the last ``lead`` seconds.
* The demand along ``r`` is the demand along ``yd`` plus ``M_ii w``: valid
  for small deviations (gravity and coupling change with ``e``).  A plan
  that would need ``|e| > max_deviation`` is not used (``fallback``).
* Joints are planned independently: the plan of joint ``i`` trades only its
  own error (the optimal-control bound also moves the other joints to help
  a saturated one; this law does not, so that it never degrades a joint
  that does not saturate).
* Lemma 1 must hold for the tracker (``tdectl check-gains``), as for the
  proposed law.

Diagnostics (per joint): ``plan_offset`` (``r - yd``), ``tau_plan`` (torque
the plan expects), ``demand_hat`` (learned demand along ``yd``),
``inertia_hat`` (learned ``M_ii``), ``model_error`` (``sigma_i``) and
``anticipation_mode`` (0 reactive, 1 learning, 2 active, 3 fallback);
``yd``, ``yd_dot`` and ``error`` refer to the desired trajectory, the other
signals are the tracker's (relative to ``r``).
"""
from dataclasses import dataclass, field, fields
import math
from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

from . import backstepping
from .backstepping import BacksteppingParams
from .spec import ChangeKind, LawSpec, stack_flat
from ..controller import Controller, KernelController, PlannerStats, StepResult
from ..errors import ConfigError
from ..modes import UPrevSource
from ..planning.planner import (compute_plan, MODE_FALLBACK, MODE_LEARNING, MODE_REACTIVE, Plan,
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


@dataclass
class AnticipatingState:
    """Mutable state of :class:`AnticipatingController` (the tracker keeps its own)."""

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
    plan: Optional[Plan] = None
    pending: Optional[Tuple[int, int]] = None        # (request id, install step)
    queued: Optional[PlanRequest] = None             # for take_request()
    forget: bool = False
    lost: bool = False                               # no planner: reactive from now on
    returned: bool = False                           # the return plan has replaced the plan
    stats: PlannerStats = field(default_factory=PlannerStats)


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
        self._offered: Optional[Plan] = None
        self._next_request_id = 1        # unique over resets: a stale plan never matches
        self._inline = True
        self._state: Optional[AnticipatingState] = None
        self.tracker = KernelController(TRACKER, params.tracker, reference, limits, period,
                                        batch=batch, backend=backend)
        super().__init__(params, reference, limits, period, batch=batch)
        self._derive(params)
        # the law's steps are the tracker's (the planner is numpy): report its backend
        self.backend = self.tracker.backend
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
        self._derive(params)
        self.tracker.set_params(params.tracker)
        self.params = params
        self._set_periods()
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

    def warm_up(self) -> float:
        """Compile or load the tracker's kernels now; return the seconds it took."""
        return self.tracker.warm_up()

    def switch_backend(self, backend: str) -> None:
        """Run the tracker's following steps on ``backend`` (same numbers)."""
        self.tracker.switch_backend(backend)
        self.backend = self.tracker.backend

    # ----------------------------------------------------------- reference
    def _reference_changed(self, value: Optional[Reference]) -> None:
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
        window = min(s.memory_periods * max(known), s.max_memory) if known else 0.0
        self._capacity = int(math.ceil(window / s.grid)) + 2 if known else 0

    def _forget(self) -> None:
        """Drop the logged data and the models (not the plan in force)."""
        st = self._state
        if st is None:
            return
        B = 1 if self.batch is None else self.batch
        cap = self._capacity
        st.log_t = np.zeros(cap)
        st.log_u = np.zeros((cap, B, self.n_joints))
        st.log_a = np.zeros((cap, B, self.n_joints))
        st.log_len = st.log_head = 0
        st.acc_n = 0
        st.acc_t = 0.0
        st.acc_u = np.zeros_like(st.acc_u)
        st.acc_a = np.zeros_like(st.acc_a)
        st.forget = True

    @property
    def periods(self) -> Tuple[Optional[float], ...]:
        """Return the reference period of each member (``None``: not periodic)."""
        return self._periods

    # ----------------------------------------------------------- state
    def reset(self, t: float, q: Any, qd: Any = None, u_prev: Any = None) -> None:
        """Reset the tracker and the law's own state (logs, plans) from a measurement."""
        q, qd, u_prev = self._vectors(q, qd, u_prev)
        self.tracker.reset(t, q, qd, u_prev)
        shape = q.shape
        B = 1 if self.batch is None else self.batch
        n = self.n_joints
        cap = self._capacity
        self._offered = None
        lost = self._state.lost if self._state is not None else False
        self._state = AnticipatingState(
            k=0, t_reset=float(t), t_1=float(t), t_2=float(t), q_1=q.copy(), q_2=q.copy(),
            u_last=u_prev.copy(), u_applied=u_prev.copy(), cell=0, acc_t=0.0,
            acc_u=np.zeros(shape), acc_a=np.zeros(shape), acc_n=0, log_t=np.zeros(cap),
            log_u=np.zeros((cap, B, n)), log_a=np.zeros((cap, B, n)), log_len=0, log_head=0,
            lost=lost)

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
        if self._state is None:
            return None
        req, self._state.queued = self._state.queued, None
        return req

    def offer(self, plan: Plan) -> None:
        """
        Offer a finished plan (callable from another thread).

        The hand-over is one reference assignment; the law reads it once, at
        the install step of the pending request, and uses it only if it
        answers that request.
        """
        self._offered = plan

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
    def _log(self, t: float, q: np.ndarray, u_meas: Optional[np.ndarray]) -> None:
        st = self._state
        assert st is not None
        reported = u_meas is not None and \
            self.params.tracker.u_prev_source is UPrevSource.MEASURED
        u_now = u_meas if reported else st.u_applied
        if self._capacity and st.k >= 2:
            h1 = t - st.t_1
            h2 = st.t_1 - st.t_2
            if h1 > 0.0 and h2 > 0.0:
                acc = 2.0 * ((q - st.q_1) / h1 - (st.q_1 - st.q_2) / h2) / (h1 + h2)
                u_avg = 0.5 * (st.u_last + u_now)
                cell = int(math.floor((st.t_1 - st.t_reset) / self.params.planner.grid + 1e-9))
                if cell != st.cell:
                    self._flush()
                    st.cell = cell
                st.acc_t += st.t_1
                st.acc_u = st.acc_u + u_avg
                st.acc_a = st.acc_a + acc
                st.acc_n += 1
        st.u_last = u_now  # type: ignore[assignment]

    def _flush(self) -> None:
        st = self._state
        assert st is not None
        if st.acc_n == 0:
            return
        cap = self._capacity
        i = st.log_head
        inv = 1.0 / st.acc_n
        st.log_t[i] = st.acc_t * inv
        st.log_u[i] = (st.acc_u * inv).reshape(st.log_u.shape[1:])
        st.log_a[i] = (st.acc_a * inv).reshape(st.log_a.shape[1:])
        st.log_head = (i + 1) % cap
        st.log_len = min(st.log_len + 1, cap)
        st.acc_t = 0.0
        st.acc_u = np.zeros_like(st.acc_u)
        st.acc_a = np.zeros_like(st.acc_a)
        st.acc_n = 0

    def _install(self) -> None:
        st = self._state
        assert st is not None and st.pending is not None
        rid = st.pending[0]
        st.pending = None
        plan = self._offered
        if plan is not None and plan.request_id == rid:
            st.plan = plan
            st.forget = False
            st.stats.installed += 1
            st.stats.seconds_total += plan.compute_seconds
            st.stats.seconds_max = max(st.stats.seconds_max, plan.compute_seconds)
        else:
            st.stats.late += 1

    def _plan_at(self, t: float) -> Optional[Tuple[np.ndarray, np.ndarray, np.ndarray, int]]:
        """Return ``(e, ed, w, cell)`` of the plan in force at ``t``, or None outside it."""
        assert self._state is not None
        plan = self._state.plan
        if plan is None:
            return None
        j = int(math.floor((t - plan.t_start) / plan.grid + 1e-9))
        if j < 0 or j >= plan.w.shape[-1]:
            return None
        tau = t - plan.t_start - j * plan.grid
        w = plan.w[:, :, j]
        e = plan.e[:, :, j] + plan.ed[:, :, j] * tau + 0.5 * w * tau * tau
        ed = plan.ed[:, :, j] + w * tau
        if self.batch is None:
            return e[0], ed[0], w[0], j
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
        return out

    def _current(self, t_start: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the plan in force's ``(e, ed, w)`` at ``t_start``, ``(B, n)``, read-only."""
        assert self._state is not None
        at = self._plan_at(t_start) if self._state.plan is not None else None
        if at is None:
            return self._zeros_bn, self._zeros_bn, self._zeros_bn
        out = tuple(a.reshape(self._zeros_bn.shape).copy() for a in at[:3])
        for arr in out:
            arr.flags.writeable = False
        return out  # type: ignore[return-value]

    def _request(self, t: float) -> None:
        st = self._state
        assert st is not None
        install = st.k + self._install_steps
        t_start = t + self._install_steps * self.period
        plan = st.plan
        e0, ed0, w0 = self._current(t_start)
        req = PlanRequest(
            request_id=self._next_request_id, step=st.k, install_step=install, t_start=t_start,
            e0=e0, ed0=ed0, w0=w0, cell_t=self._log_copy(st.log_t),
            cell_u=self._log_copy(st.log_u), cell_acc=self._log_copy(st.log_a),
            references=self._references, periods=self._periods, mbar=self._mbar_bn,
            lower=self.limits.lower_array, upper=self.limits.upper_array,
            settings=self.params.planner, constants=self._constants,
            previous=None if st.forget else plan)
        self._next_request_id += 1
        st.pending = (req.request_id, install)
        st.stats.requests += 1
        if self._inline:
            self._offered = compute_plan(req)
        else:
            st.queued = req

    def _go_reactive(self, t: float) -> None:
        """Replace the plan in force by the return plan from its state at ``t`` (bumpless)."""
        st = self._state
        assert st is not None
        if st.pending is not None:
            st.pending = None
            st.stats.late += 1
        st.queued = None
        if st.plan is None or st.plan.is_zero():
            st.plan = None
            return
        e0, ed0, w0 = self._current(t)
        st.plan = return_plan(st.plan, t, e0, ed0, w0, self._constants)

    def step_arrays(self, t: float, q: np.ndarray, qd: Optional[np.ndarray],
                    yd: np.ndarray, yd_dot: np.ndarray, yd_ddot: np.ndarray,
                    u_meas: Optional[np.ndarray] = None) -> StepResult:
        """One control period: log, install a due plan, track ``yd + e``, maybe request."""
        st = self._state
        if st is None:
            raise RuntimeError('controller.step() called before reset()')
        if st.lost and not st.returned:
            self._go_reactive(t)
            st.returned = True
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
        if self._capacity and not st.lost and st.pending is None \
                and st.k >= self._first_step \
                and (st.k - self._first_step) % self._replan_steps == 0:
            self._request(float(t))
        st.k += 1
        return StepResult(res.tau_cmd, res.u, res.saturated, diag)

    def _plan_diagnostics(self, diag: Dict[str, Any], cell: Optional[int],
                          shape: Tuple[int, ...]) -> None:
        assert self._state is not None
        plan = self._state.plan
        if plan is None:
            if self._state.lost:
                codes = [MODE_REACTIVE if p is None else MODE_FALLBACK for p in self._periods]
            else:
                codes = [MODE_REACTIVE if p is None else MODE_LEARNING for p in self._periods]
            mode = np.array(codes, dtype=float)
            diag['anticipation_mode'] = np.broadcast_to(
                mode[:, None] if self.batch is not None else mode, shape)
            return
        sl: Any = 0 if self.batch is None else slice(None)
        diag['anticipation_mode'] = plan.mode[sl].astype(float)
        diag['inertia_hat'] = plan.inertia[sl]
        diag['model_error'] = plan.model_error[sl]
        if cell is not None:
            diag['tau_plan'] = plan.tau[sl, :, cell] if self.batch is not None \
                else plan.tau[0, :, cell]
            diag['demand_hat'] = plan.demand[sl, :, cell] if self.batch is not None \
                else plan.demand[0, :, cell]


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
            member_references=True, stack=stack),
)
