"""
The ROS-free control loop: what to do with each joint-state sample and each tick.

:class:`ControlLoop` owns one :class:`~tdectl_ros.core.controller.Controller`
and every rule that decides when the law steps, holds or yields the safe
effort.  A node only converts messages into :class:`Sample` objects, calls
:meth:`ControlLoop.on_sample` and :meth:`ControlLoop.tick`, and publishes the
:class:`Action` it gets back; a test drives the same object with a fake clock.
All times are integer nanoseconds: sample stamps on the robot's clock, ``now``
and receive times on a steady (monotonic) clock.

Rules (real time, ``loop.lockstep: false``)
--------------------------------------------
Samples (:meth:`~ControlLoop.on_sample`) are accepted or rejected before the
law sees them; a rejected sample does not refresh the watchdog:

* time of a sample: its header stamp, or its receive time
  (``loop.stamp_source``; ``auto`` takes the stamp unless the first sample
  after activation is unstamped, and then keeps that choice);
* a zero stamp in header mode is rejected (``zero_stamps``), like a NaN;
* a time equal to the newest accepted one is a duplicate (``duplicates``),
  an older one is out of order (``out_of_order``), unless it lies more than
  ``safety.joint_state_timeout`` back: then the robot's clock was restarted,
  the sample is accepted and the law restarts on the new time base with its
  time continuing (``rebases``);
* a sample implying a joint speed above ``safety.max_joint_speed`` from the
  newest accepted sample (``|q - q_last| > v_max max(dt, L)``) is rejected
  (``implausible``: an encoder wrap or a glitch); ``safety.implausible_latch``
  of them in a row latch a fault: the safe effort until :meth:`request_reset`
  or a new activation.  After a long silence the allowance grows with ``dt``
  (the arm may have moved), so a wrap that coincides with a gap longer than
  ``2 pi / v_max`` is not caught by this rule.

Each :meth:`~ControlLoop.tick` (timer, or a new sample with ``loop.trigger:
sample``) returns one action:

* ``NONE``: nothing to publish (inactive before the first activation, no
  sample yet, or in sample mode nothing new);
* ``SAFE``: the safe effort, with the reason: inactive, stale input (no
  accepted sample for ``safety.joint_state_timeout`` on the steady clock),
  a latched or external fault (e.g. two joint-state publishers), or a failed
  step.  Every way out of ``SAFE`` re-initialises the law from the next
  sample with ``u_prev`` = the safe effort that was applied (bumpless);
* ``HOLD``: no new sample since the last step (timer mode): the last command
  again, without stepping the law (a repeated sample would feed Eq. (8) a zero
  velocity);
* ``STEP``: the law stepped on the newest sample.

The law's time is ``(sample time - anchor)``, anchored once per activation at
its first sample, so the reference starts at ``t = 0`` after each activation
and never runs on a wall-clock epoch.  With ``loop.jitter_tolerance = a``, an
interval within ``a L`` of a whole number ``m >= 1`` of periods advances the
law's time by exactly ``m L`` (stamp jitter of a normal PC is not fed to the
finite differences); an interval longer than ``loop.max_gap_periods`` periods
(a stalled process, a frozen driver) restarts the law bumplessly instead of
integrating across it (``gaps``).

Lock-step (``loop.lockstep: true``)
------------------------------------
Exactly one step per new stamp, at ``t = stamp - anchor`` (no jitter
rule, no watchdog: time only moves with the simulator); a repeated stamp is
answered with the same command (``RESEND``), an older one is dropped.

Runtime changes
---------------
:meth:`request_update` stores a validated :class:`~tdectl_ros.core.config.Config`;
it is applied at the top of the next tick.  The law says how its parameters
change (:meth:`Controller.change <tdectl_ros.core.controller.Controller.change>`):
numbers are ramped over ``safety.gain_ramp_time`` (the law's own
interpolation), a change of a discrete option is applied at once with a
bumpless re-initialisation of the law, an unchanged law is left alone.

Planning
--------
A law that plans (:attr:`Controller.planning <tdectl_ros.core.controller.Controller.planning>`)
plans inside its step unless the loop is given a ``planner``: then the loop
hands every request of the law to it after the step (the node passes a
:class:`~tdectl_ros.core.planning.process.PlannerProcess`, whose plans never
hold this process's interpreter lock).
"""

from dataclasses import dataclass, field, fields
from enum import Enum
import math
from typing import Any, Callable, Dict, List, Optional, Set, Tuple

import numpy as np

from .stamps import StampGrid
from ..core.build import build_controller, build_reference
from ..core.config import Config
from ..core.controller import Controller, Planning, StepResult
from ..core.errors import CoreError
from ..core.laws import law_params
from ..core.laws.spec import ChangeKind
from ..core.modes import StampSource, Trigger

__all__ = ['Action', 'ActionKind', 'ControlLoop', 'LoopSettings', 'LoopState', 'Sample',
           'Status', 'SampleVerdict']


#: How far back (in periods) a sample may lie to rebuild the delay line from it.
_HISTORY_PERIODS = 3
#: rad: what the plausibility rule allows beyond the predicted position (sensor noise).
_POSITION_MARGIN = 1e-3


class ActionKind(Enum):
    """What a tick asks the node to publish."""

    NONE = 'none'
    STEP = 'step'
    HOLD = 'hold'
    SAFE = 'safe'
    RESEND = 'resend'


class SampleVerdict(Enum):
    """What :meth:`ControlLoop.on_sample` did with a sample."""

    ACCEPTED = 'accepted'
    ZERO_STAMP = 'zero_stamp'
    DUPLICATE = 'duplicate'
    OUT_OF_ORDER = 'out_of_order'
    IMPLAUSIBLE = 'implausible'
    INACTIVE = 'inactive'


@dataclass(frozen=True, eq=False)
class Sample:
    """
    One joint-state measurement, in controller order and units.

    Attributes
    ----------
    q : numpy.ndarray, (n,)
        Positions, rad (finite: the node rejects non-finite messages).
    qd, effort : numpy.ndarray or None
        Measured velocity (rad/s) and reported torque (N m), None if absent.
    stamp_ns : int
        Header stamp, robot clock.
    received_ns : int
        Arrival time on the steady clock.
    extra : object
        Whatever the node's output adapter needs from the message (e.g. the
        Omni base angles), passed back in the action.

    """

    q: np.ndarray
    qd: Optional[np.ndarray]
    effort: Optional[np.ndarray]
    stamp_ns: int
    received_ns: int
    extra: Any = None


@dataclass(frozen=True, eq=False)
class Action:
    """
    The outcome of one tick.

    ``u`` is the torque to publish (already inside the limits; the safe effort
    for ``SAFE``), ``stamp_ns`` the stamp of the sample it answers (0 when it
    answers none), ``t`` the law time of a step (NaN otherwise), ``result``
    the law's output for ``STEP``, ``sample`` the sample it answers.
    """

    kind: ActionKind
    reason: str
    u: np.ndarray
    stamp_ns: int = 0
    t: float = float('nan')
    result: Optional[StepResult] = None
    sample: Optional[Sample] = None

    @property
    def publishes(self) -> bool:
        """Whether the node publishes a command for this action."""
        return self.kind is not ActionKind.NONE


@dataclass(frozen=True)
class LoopSettings:
    """The loop's part of the configuration (all read-only after start)."""

    period_ns: int
    timeout_ns: int
    lockstep: bool
    trigger: Trigger
    stamp_source: StampSource
    jitter_tolerance: float
    max_gap_periods: int
    # per joint, plain floats: the checks of every sample loop over a few joints, where
    # Python is several times faster than numpy's small-array calls
    max_joint_speed: Tuple[float, ...]
    max_joint_acceleration: Tuple[float, ...]
    effort_low: Tuple[float, ...]   # below this a reported effort is implausible, N m
    effort_high: Tuple[float, ...]
    implausible_latch: int
    gain_ramp_steps: int

    @classmethod
    def from_config(cls, cfg: Config) -> 'LoopSettings':
        """Take the loop settings from a validated configuration."""
        period_ns = int(round(cfg.control_period * 1e9))
        lo = np.asarray(cfg.limits.effort_min, dtype=float)
        hi = np.asarray(cfg.limits.effort_max, dtype=float)
        margin = cfg.safety.effort_margin * (hi - lo)
        return cls(
            period_ns=period_ns,
            timeout_ns=int(round(cfg.safety.joint_state_timeout * 1e9)),
            lockstep=cfg.loop.lockstep, trigger=Trigger(cfg.loop.trigger),
            stamp_source=StampSource(cfg.loop.stamp_source),
            jitter_tolerance=float(cfg.loop.jitter_tolerance),
            max_gap_periods=int(cfg.loop.max_gap_periods),
            max_joint_speed=_floats(cfg.safety.max_joint_speed, cfg.n_joints),
            max_joint_acceleration=_floats(cfg.safety.max_joint_acceleration, cfg.n_joints),
            effort_low=tuple((lo - margin).tolist()), effort_high=tuple((hi + margin).tolist()),
            implausible_latch=int(cfg.safety.implausible_latch),
            gain_ramp_steps=int(round(cfg.safety.gain_ramp_time / cfg.control_period)))


def _floats(value: Any, n: int) -> Tuple[float, ...]:
    """Return a per-joint setting as ``n`` floats."""
    return tuple(np.broadcast_to(np.asarray(value, dtype=float), (n,)).tolist())


@dataclass
class Counters:
    """Event counts since the loop was created (the node adds its own to diagnostics)."""

    steps: int = 0
    held: int = 0
    safe: int = 0
    timeouts: int = 0
    zero_stamps: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    implausible: int = 0
    rebases: int = 0
    forward_jumps: int = 0
    gaps: int = 0
    step_errors: int = 0
    nonfinite_outputs: int = 0
    implausible_efforts: int = 0
    missing_efforts: int = 0
    saturated_steps: int = 0
    resends: int = 0
    updates: int = 0
    update_errors: int = 0

    def as_dict(self) -> Dict[str, int]:
        """Return the counters by name."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass
class LoopState:
    """
    Everything the loop remembers between calls (inspectable, resettable).

    ``None`` means "no data yet", never a zero that looks like a measurement.
    """

    active: bool = False
    stamp_mode: Optional[StampSource] = None   # resolved stamp source of this activation
    latest: Optional[Sample] = None            # newest accepted sample
    latest_time_ns: Optional[int] = None       # its time per stamp_mode
    before: Optional[Tuple[int, np.ndarray]] = None   # (time, q) of the accepted one before
    stepped: Optional[Sample] = None           # sample of the last law step
    stepped_time_ns: Optional[int] = None      # its time per stamp_mode
    law_ns: Optional[int] = None               # law time of the last step, ns since anchor
    history: List[Tuple[int, np.ndarray]] = field(default_factory=list)  # (law_ns, q), last 2
    anchor_ns: Optional[int] = None            # sample time at law time 0
    rebase: bool = False                       # the robot's clock restarted: continue time
    needs_reset: bool = True
    reset_u: Optional[np.ndarray] = None       # u_prev of the pending reset
    stale: bool = False
    implausible_run: int = 0
    fault: Optional[str] = None                # latched: cleared by reset / activation
    external_fault: Optional[str] = None       # set and cleared by the node
    last_u: Optional[np.ndarray] = None        # torque of the last command
    last_stamp_ns: int = 0                     # stamp the last command answered
    last_step_ns: Optional[int] = None         # steady time of the last step
    mailbox: Optional[Sample] = None           # lock-step: the state to answer
    last_error: str = ''
    last_effort_issue: str = ''
    effort_source: str = ''                    # of the newest sample: see ControlLoop.status
    notices: List[Tuple[str, str]] = field(default_factory=list)   # (level, text), once each
    announced: Set[str] = field(default_factory=set)                # kinds of notice given
    counters: Counters = field(default_factory=Counters)


@dataclass(frozen=True)
class Status:
    """The loop's health, for diagnostics."""

    level: str        # 'OK', 'WARN' or 'ERROR'
    message: str
    values: Dict[str, Any]


@dataclass
class _Ramp:
    start: Any        # law parameters at the start of the ramp
    target: Any       # law parameters at the end
    steps: int
    done: int = 0


class ControlLoop:
    """
    The rules between joint-state samples and published efforts, without ROS.

    Parameters
    ----------
    config : Config
        The validated configuration (law, limits, loop and safety settings).
    controller : Controller, optional
        The law; by default built from ``config``.
    planner : callable, optional
        For a law that plans (its ``planning`` capability): ``planner(planning)``
        returns a started planner (``submit(request)``, ``stop()``,
        ``status()``) that computes the law's plans outside its step, e.g. a
        :class:`~tdectl_ros.core.planning.process.PlannerProcess` in a real-time
        node.  Without one the law plans inline at the same defined steps,
        which is what lock-step and the offline simulation do; with a planner
        that answers within the law's ``anticipation.install_delay`` the
        numbers are the same.  Ignored for a law that does not plan.

    """

    def __init__(self, config: Config, controller: Optional[Controller] = None, *,
                 planner: Optional[Callable[[Planning], Any]] = None):
        self.config = config
        self.settings = LoopSettings.from_config(config)
        self.controller = build_controller(config) if controller is None else controller
        self.limits = config.torque_limits
        self.safe_u = self.limits.safe_torque()
        self.period = config.control_period
        self.state = LoopState()
        self._grid = StampGrid(self.settings.period_ns, self.settings.jitter_tolerance)
        self._pending: Optional[Config] = None
        self._backend_request: Optional[str] = None
        self._ramp: Optional[_Ramp] = None
        self._status_prev: Optional[Tuple[int, int]] = None
        self.planning: Optional[Planning] = self.controller.planning
        self.planner: Any = None
        if planner is not None and self.planning is not None:
            self.planning.inline = False
            self.planner = planner(self.planning)

    def close(self) -> None:
        """Stop the planner, if any (the loop steps no more afterwards)."""
        if self.planner is not None:
            self.planner.stop(timeout=2.0)
            self.planner = None

    # ------------------------------------------------------------------ lifecycle
    def activate(self) -> None:
        """Start closing the loop: the law restarts from the next sample at ``t = 0``."""
        s = self.state
        s.active = True
        s.anchor_ns = None
        s.law_ns = None
        s.stamp_mode = None
        s.latest = s.stepped = None
        s.latest_time_ns = s.stepped_time_ns = None
        s.before = None
        s.fault = None
        s.implausible_run = 0
        s.stale = False
        s.rebase = False
        s.mailbox = None
        s.last_step_ns = None
        s.history = []
        self._grid.reset()
        self._reset_from_applied()

    def deactivate(self) -> None:
        """Stop closing the loop: every tick yields the safe effort."""
        self.state.active = False
        self.state.needs_reset = True

    def request_reset(self) -> bool:
        """
        Re-initialise the law from the next sample, keeping the applied torque.

        Also clears a latched plausibility fault (the next sample is taken as
        the new position).  Returns False when there is no sample to reset from.
        """
        s = self.state
        if not s.active or s.latest is None:
            return False
        if s.fault is not None:
            s.fault = None
            s.implausible_run = 0
            s.latest = None          # accept the next sample whatever its position
            s.latest_time_ns = None
            s.before = None
        self._reset_from_applied()
        return True

    def set_external_fault(self, reason: Optional[str]) -> None:
        """Hold the safe effort while ``reason`` is not None (e.g. two publishers)."""
        s = self.state
        if reason is None and s.external_fault is not None:
            self._reset_from_applied()
        s.external_fault = reason

    def request_backend(self, backend: str) -> None:
        """
        Switch the law to ``backend`` at the top of the next tick (callable from any thread).

        The kernels of ``backend`` must be compiled or loaded already (a node
        waits for :class:`~tdectl_ros.core.backend.BackgroundCompile`); both
        backends run the same kernels, so the switch changes no number.
        """
        self._backend_request = backend

    @property
    def next_config(self) -> Config:
        """Return the configuration the next tick runs: a queued update, else the current one."""
        return self._pending if self._pending is not None else self.config

    def request_update(self, new: Config) -> None:
        """Queue a validated configuration; it is applied at the top of the next tick."""
        self._pending = new

    def _reset_from_applied(self) -> None:
        s = self.state
        s.needs_reset = True
        s.reset_u = None if s.last_u is None else np.array(s.last_u)

    # ------------------------------------------------------------------ samples
    def _sample_time(self, sample: Sample) -> Optional[int]:
        """
        Time of ``sample`` per the stamp source; None for a zero stamp in header mode.

        ``auto`` decides on the first non-zero stamp (header) or on a second
        zero stamp in a row (receive: the publisher does not stamp; the law
        then restarts on the receive-time base).  A first stamp of zero alone
        is taken as the time 0 of a simulator's clock.
        """
        s = self.state
        mode = s.stamp_mode
        if mode is None:
            mode = self.settings.stamp_source
            if mode is StampSource.AUTO:
                if sample.stamp_ns != 0:
                    mode = StampSource.HEADER
                elif s.latest is None:
                    return 0                       # undecided: the first sample, stamp 0
                else:
                    mode = StampSource.RECEIVE
                    s.latest = s.stepped = None    # a new time base: start over
                    s.latest_time_ns = s.stepped_time_ns = None
                    s.anchor_ns = None
                    s.law_ns = None
                    s.history = []
                    self._grid.reset()
                    self._reset_from_applied()
            s.stamp_mode = mode
        if mode is StampSource.RECEIVE:
            return sample.received_ns
        return sample.stamp_ns if sample.stamp_ns != 0 else None

    def prefilter(self, stamp_ns: int) -> Optional[SampleVerdict]:
        """
        Return the verdict on a sample from its stamp alone, or ``None`` to look further.

        What a node asks before it converts a message, so that a flood of
        samples the loop would refuse anyway (a driver that publishes each
        state twice, zero stamps on the header clock, an inactive loop) costs
        a comparison each: counted as :meth:`on_sample` would count them.
        """
        s = self.state
        if self.settings.lockstep:
            return None
        if not s.active:
            return SampleVerdict.INACTIVE
        if s.stamp_mode is StampSource.HEADER:
            if stamp_ns == 0:
                s.counters.zero_stamps += 1
                return SampleVerdict.ZERO_STAMP
            if s.latest_time_ns is not None and stamp_ns == s.latest_time_ns:
                s.counters.duplicates += 1
                return SampleVerdict.DUPLICATE
        return None

    def on_sample(self, sample: Sample) -> SampleVerdict:
        """Check a new sample and keep it for the next tick (or reject it, counted)."""
        s = self.state
        c = s.counters
        if self.settings.lockstep:
            s.mailbox = sample       # answered even when inactive (safe), so the sim goes on
            s.latest = sample
            return SampleVerdict.ACCEPTED
        if not s.active:
            return SampleVerdict.INACTIVE
        time_ns = self._sample_time(sample)
        if time_ns is None:
            c.zero_stamps += 1
            return SampleVerdict.ZERO_STAMP
        rebase = False
        if s.latest_time_ns is not None and time_ns <= s.latest_time_ns:
            if time_ns == s.latest_time_ns:
                c.duplicates += 1
                return SampleVerdict.DUPLICATE
            if s.latest_time_ns - time_ns <= self.settings.timeout_ns:
                c.out_of_order += 1
                return SampleVerdict.OUT_OF_ORDER
            rebase = True
        elif s.latest is not None and s.latest_time_ns is not None and \
                (time_ns - s.latest_time_ns) - (sample.received_ns - s.latest.received_ns) \
                > self.settings.timeout_ns:
            # the stamps ran ahead of the arrivals by more than the timeout: the robot's
            # clock jumped forward (or one sample is an outlier); as for a jump back, the
            # law's time goes on from where it was, so the reference does not jump
            rebase = True
            c.forward_jumps += 1
        if s.latest is not None and not rebase and not self._plausible(sample, time_ns):
            c.implausible += 1
            s.implausible_run += 1
            if s.implausible_run >= self.settings.implausible_latch and s.fault is None:
                s.fault = (f'{s.implausible_run} implausible joint states in a row (jump '
                           f'{self._jump_text(sample)} from the last accepted sample); '
                           'call ~/reset to accept the new position')
            return SampleVerdict.IMPLAUSIBLE
        s.implausible_run = 0
        if rebase:
            c.rebases += 1
            s.rebase = True
        sample = self._checked_effort(sample)
        if s.latest is not None and s.latest_time_ns is not None and not rebase:
            s.before = (s.latest_time_ns, s.latest.q)
        else:
            s.before = None
        s.latest = sample
        s.latest_time_ns = time_ns
        self._grid.observe(time_ns)
        return SampleVerdict.ACCEPTED

    def _checked_effort(self, sample: Sample) -> Sample:
        """
        Drop a reported effort outside the limits by more than the margin (counted).

        A law that takes ``u(t - L)`` from the reported effort falls back on a
        sample without a usable one (see ``options.effort_fallback_hz``); each
        kind of fallback is announced once (:meth:`take_notices`) and the
        source of the newest sample is in :meth:`status`.
        """
        s = self.state
        effort = sample.effort
        wants = self.controller.reported_effort
        if effort is None:
            s.counters.missing_efforts += 1
            s.effort_source = 'fallback: none reported' if wants else 'not used'
            if wants and 'missing_effort' not in s.announced:
                self._announce('missing_effort', 'WARN', (
                    'the joint states carry no effort (or a NaN) but the law takes u(t-L) '
                    'from it (options.u_prev: measured): it takes the applied command, '
                    f'low-passed {self._fallback_text()}; options.u_prev: applied says so '
                    'and silences this'))
            return sample
        st = self.settings
        bounds = zip(effort.tolist(), st.effort_low, st.effort_high)
        if all(lo <= e <= hi for e, lo, hi in bounds):
            s.effort_source = 'reported' if wants else 'not used'
            return sample
        s.counters.implausible_efforts += 1
        s.last_effort_issue = (
            f'reported effort {np.round(effort, 3).tolist()} N m outside the limits by more '
            'than safety.effort_margin (units? a glitch?): the law takes the torque it '
            'commanded instead')
        s.effort_source = 'fallback: implausible' if wants else 'not used'
        if wants and 'implausible_effort' not in s.announced:
            self._announce('implausible_effort', 'WARN', (
                f'{s.last_effort_issue}, low-passed {self._fallback_text()} (counted in '
                'implausible_efforts)'))
        return Sample(sample.q, sample.qd, None, sample.stamp_ns, sample.received_ns,
                      sample.extra)

    def _fallback_text(self) -> str:
        o = self.config.options
        if np.any(np.asarray(o.accel_filter_hz)):
            return f'at options.accel_filter_hz = {o.accel_filter_hz} Hz'
        if np.any(np.asarray(o.effort_fallback_hz)):
            return f'at options.effort_fallback_hz = {o.effort_fallback_hz} Hz'
        return 'not at all (options.effort_fallback_hz = 0: expect chatter in real time)'

    def _announce(self, kind: str, level: str, text: str) -> None:
        """Queue a notice of ``kind`` unless one was given since the loop was built."""
        s = self.state
        if kind not in s.announced:
            s.announced.add(kind)
            s.notices.append((level, text))

    def take_notices(self) -> List[Tuple[str, str]]:
        """Return the one-time notices queued since the last call, ``(level, text)`` each."""
        s = self.state
        out, s.notices = s.notices, []
        return out

    def _plausible(self, sample: Sample, time_ns: int) -> bool:
        """
        Tell whether ``sample`` is a position the robot can have reached.

        With a velocity from the two accepted samples before (``before`` and
        ``latest``): the position must lie within ``a dt^2 + 1 mrad`` of the one
        that velocity predicts (``a``: ``safety.max_joint_acceleration``; a
        motion of constant acceleration ``a`` misses the secant prediction by
        ``a dt^2`` at equal intervals), so real motion passes however fast it
        is.  Without one (the first
        sample after a start or a restart): the motion from the last accepted
        sample must be slower than ``safety.max_joint_speed``.
        """
        s = self.state
        assert s.latest is not None and s.latest_time_ns is not None
        st = self.settings
        dt = max(time_ns - s.latest_time_ns, st.period_ns) * 1e-9
        q, last = sample.q.tolist(), s.latest.q.tolist()
        if s.before is not None and 0 < s.latest_time_ns - s.before[0] <= st.timeout_ns:
            r = dt / ((s.latest_time_ns - s.before[0]) * 1e-9)
            dt2 = dt * dt
            for x, a, b, acc in zip(q, last, s.before[1].tolist(), st.max_joint_acceleration):
                if not abs(x - (a + (a - b) * r)) <= acc * dt2 + _POSITION_MARGIN:
                    return False
            return True
        for x, a, v in zip(q, last, st.max_joint_speed):
            if not abs(x - a) <= v * dt:
                return False
        return True

    def _jump_text(self, sample: Sample) -> str:
        latest = self.state.latest
        if latest is None:
            return '?'
        return '[' + ', '.join(f'{v:.3f}' for v in (sample.q - latest.q)) + '] rad'

    # ------------------------------------------------------------------ ticks
    def tick(self, now_ns: int, *, from_sample: bool = False) -> Action:
        """
        Decide and, if due, step the law; return what to publish.

        ``now_ns`` is the steady-clock time.  ``from_sample`` marks a tick run
        on the arrival of a sample (``loop.trigger: sample``); timer ticks then
        only watch for stale input and do not re-publish held commands.
        """
        if self._backend_request is not None:
            backend, self._backend_request = self._backend_request, None
            self.controller.switch_backend(backend)
        if self._pending is not None:
            self._apply_pending()
        if self._ramp is not None:
            self._advance_ramp()
        if self.settings.lockstep:
            return self._lockstep_tick(now_ns)
        return self._realtime_tick(now_ns, from_sample)

    def _safe(self, reason: str, stamp_ns: int = 0) -> Action:
        s = self.state
        s.counters.safe += 1
        s.needs_reset = True
        s.reset_u = self.safe_u
        s.last_u = self.safe_u
        s.last_stamp_ns = stamp_ns
        return Action(ActionKind.SAFE, reason, self.safe_u, stamp_ns)

    def safe_action(self, reason: str) -> Action:
        """Return a ``SAFE`` action now (what the node publishes on deactivate or exit)."""
        return self._safe(reason, self.state.last_stamp_ns if self.settings.lockstep else 0)

    def _realtime_tick(self, now_ns: int, from_sample: bool) -> Action:
        s = self.state
        sample_mode = self.settings.trigger is Trigger.SAMPLE
        if not s.active:
            return Action(ActionKind.NONE, 'inactive', self.safe_u)
        latest = s.latest
        if latest is None:
            if s.fault is not None:
                return self._safe(s.fault)
            return Action(ActionKind.NONE, 'waiting for the first valid joint state',
                          self.safe_u)
        age = now_ns - latest.received_ns
        if age > self.settings.timeout_ns:
            if not s.stale:
                s.stale = True
                s.counters.timeouts += 1
            return self._safe(f'no valid joint state for {age * 1e-9:.3f} s (timeout '
                              f'{self.settings.timeout_ns * 1e-9:g} s)')
        s.stale = False
        if s.fault is not None:
            return self._safe(s.fault)
        if s.external_fault is not None:
            return self._safe(s.external_fault)
        if latest is s.stepped:
            if sample_mode or s.last_u is None:
                return Action(ActionKind.NONE, 'no new sample', self.safe_u)
            s.counters.held += 1
            return Action(ActionKind.HOLD, 'no new sample since the last step', s.last_u,
                          s.last_stamp_ns, sample=latest)
        time_ns = s.latest_time_ns
        assert time_ns is not None
        if sample_mode and s.stepped_time_ns is not None and not s.rebase:
            early = time_ns - s.stepped_time_ns < self.settings.period_ns * (
                1.0 - self.settings.jitter_tolerance)
            if early:
                return Action(ActionKind.NONE, 'rate limit: sample earlier than one period',
                              self.safe_u)
        return self._step(latest, time_ns, now_ns)

    def _law_time_ns(self, time_ns: int) -> int:
        """Law time of a sample (ns since the anchor), with the restart, gap and jitter rules."""
        s = self.state
        period = self.settings.period_ns
        if s.anchor_ns is None:
            s.anchor_ns = time_ns
            return self._grid.law_time(0)
        if self.settings.lockstep:
            return time_ns - s.anchor_ns
        if s.rebase:
            s.rebase = False
            last = 0 if s.law_ns is None else s.law_ns
            s.anchor_ns = time_ns - (last + period)
            s.history = []          # positions before the restart are another time base
            self._reset_from_applied()
        law_ns = self._grid.law_time(time_ns - s.anchor_ns)
        if s.law_ns is not None and law_ns - s.law_ns > self.settings.max_gap_periods * period:
            s.counters.gaps += 1
            self._reset_from_applied()
        return law_ns

    def _step(self, sample: Sample, time_ns: int, now_ns: int) -> Action:
        s = self.state
        law_ns = self._law_time_ns(time_ns)
        if s.law_ns is not None and law_ns <= s.law_ns and not s.needs_reset:
            s.counters.out_of_order += 1
            s.stepped = sample
            s.stepped_time_ns = time_ns
            if s.last_u is None:
                return Action(ActionKind.NONE, 'sample not after the last step', self.safe_u)
            return Action(ActionKind.HOLD, 'sample not after the last step', s.last_u,
                          s.last_stamp_ns, sample=sample)
        t = law_ns * 1e-9
        self.submit_plan_request()        # one the node did not take after its publish
        try:
            if s.needs_reset:
                if not self._reset_law(sample, law_ns, t):
                    return self._prime(sample, time_ns, law_ns)
            res = self.controller.step(t, sample.q, sample.qd, sample.effort)
            if not all(map(math.isfinite, res.tau_cmd.tolist())):
                s.counters.nonfinite_outputs += 1
                s.fault = (f'the law computed a non-finite torque {res.tau_cmd.tolist()} (its '
                           'state diverged): safe effort until ~/reset')
                s.last_error = s.fault
                s.stepped = sample
                s.stepped_time_ns = time_ns
                s.history = []
                return self._safe(s.fault, sample.stamp_ns)
        except CoreError as err:
            s.counters.step_errors += 1
            s.last_error = f'control step failed: {err}'
            s.stepped = sample
            s.stepped_time_ns = time_ns
            s.history = []
            return self._safe(s.last_error, sample.stamp_ns)
        self._remember(law_ns, sample.q)
        s.counters.steps += 1
        if res.saturated.any():
            s.counters.saturated_steps += 1
        s.stepped = sample
        s.stepped_time_ns = time_ns
        s.law_ns = law_ns
        s.last_step_ns = now_ns
        s.last_u = res.u
        s.last_stamp_ns = sample.stamp_ns
        return Action(ActionKind.STEP, 'stepped', res.u, sample.stamp_ns, t, res, sample)

    def submit_plan_request(self) -> None:
        """
        Hand the plan request of the last step, if any, to the planner.

        A real-time node calls this after publishing the step's command: the
        request (copies of the law's logged cells) is built here, not in the
        step, so the command goes out first.  The next step calls it too, before
        stepping, for a request nobody took.
        """
        if self.planner is not None and self.planning is not None:
            request = self.planning.take_request()
            if request is not None:
                self.planner.submit(request)

    def _reset_law(self, sample: Sample, law_ns: int, t: float) -> bool:
        """
        Re-initialise the law bumplessly for a step at ``t``; False: prime first.

        The delay line is rebuilt from the samples before this one when they
        are recent (within three periods): with two of them the
        first step sees the true velocity and acceleration, with one the true
        velocity.  Without any (activation, after stale input or a gap) the
        sample only primes the delay line (nothing is published) and the law
        steps from the next.
        Lock-step resets like the offline simulation (at rest, or with the
        measured velocity), so both stay equal.
        """
        s = self.state
        u_prev = s.reset_u
        qd = sample.qd if self.controller.measured_velocity else None
        # samples of the last few periods only: older ones say nothing about now
        recent = [(n, q) for n, q in s.history
                  if 0 < law_ns - n <= _HISTORY_PERIODS * self.settings.period_ns]
        if self.settings.lockstep or qd is not None:
            self.controller.reset(t, sample.q, qd, u_prev=u_prev)
        elif len(recent) >= 2:
            (n2, q2), (n1, q1) = recent[-2], recent[-1]
            v = (q1 - q2) / ((n1 - n2) * 1e-9)
            self.controller.reset(t, q1 + (t - n1 * 1e-9) * v, v, u_prev=u_prev)
        elif len(recent) == 1:
            n1, q1 = recent[-1]
            v = (sample.q - q1) / (t - n1 * 1e-9)
            self.controller.reset(t, sample.q, v, u_prev=u_prev)
        else:
            return False
        s.needs_reset = False
        s.reset_u = None
        return True

    def _prime(self, sample: Sample, time_ns: int, law_ns: int) -> Action:
        s = self.state
        s.stepped = sample
        s.stepped_time_ns = time_ns
        s.law_ns = law_ns
        self._remember(law_ns, sample.q)
        # Nothing is published: the last command, if any, answers a sample from before
        # the silence (a gap, stale input) and must not be re-sent.
        return Action(ActionKind.NONE, 'priming the delay line', self.safe_u)

    def _remember(self, law_ns: int, q: np.ndarray) -> None:
        hist = self.state.history
        hist.append((law_ns, q))
        if len(hist) > 2:
            del hist[0]

    def _lockstep_tick(self, now_ns: int) -> Action:
        s = self.state
        sample = s.mailbox
        if sample is None:
            return Action(ActionKind.NONE, 'no state to answer', self.safe_u)
        s.mailbox = None
        stamp = sample.stamp_ns
        if s.stepped is not None:
            if stamp == s.last_stamp_ns and s.last_u is not None:
                s.counters.resends += 1
                return Action(ActionKind.RESEND, 'state re-sent: same answer', s.last_u,
                              stamp, sample=sample)
            if stamp < s.last_stamp_ns:
                s.counters.out_of_order += 1
                return Action(ActionKind.NONE, 'older than the last state answered',
                              self.safe_u)
        if not s.active:
            s.stepped = sample
            return self._safe('inactive', stamp)
        if s.anchor_ns is None:
            s.anchor_ns = stamp
        return self._step(sample, stamp, now_ns)

    # ------------------------------------------------------------------ updates
    def _apply_pending(self) -> None:
        new = self._pending
        self._pending = None
        assert new is not None
        old = self.config
        try:
            self._apply(old, new)
        except CoreError as err:
            # The configuration was validated, so the law should accept it; if it does
            # not, the loop keeps the running parameters rather than stopping.
            self.config = old
            self._ramp = None
            self.state.counters.update_errors += 1
            self.state.last_error = f'runtime update refused by the law: {err}'

    def _apply(self, old: Config, new: Config) -> None:
        # everything that can refuse comes first: nothing has changed when it raises
        target = law_params(new)
        reference = build_reference(new) if new.reference != old.reference else None
        current = self._ramp.target if self._ramp is not None else self.controller.params
        kind = self.controller.change(current, target)
        if kind is ChangeKind.SWITCH or (kind is ChangeKind.RAMP
                                         and self.settings.gain_ramp_steps < 1):
            self.controller.set_params(target)
            self._ramp = None
            if kind is ChangeKind.SWITCH:
                self._reset_from_applied()
        elif kind is ChangeKind.RAMP:
            self._ramp = _Ramp(self.controller.params, target, self.settings.gain_ramp_steps)
        self.config = new
        self.state.counters.updates += 1
        if reference is not None:
            self.controller.reference = reference

    def _advance_ramp(self) -> None:
        ramp = self._ramp
        assert ramp is not None
        ramp.done += 1
        try:
            if ramp.done >= ramp.steps:
                self._ramp = None
                self.controller.set_params(ramp.target)
                return
            a = ramp.done / ramp.steps
            self.controller.set_params(self.controller.interpolate(ramp.start, ramp.target, a))
        except CoreError as err:      # a point of the ramp the law refuses: stop there
            self._ramp = None
            self.state.counters.update_errors += 1
            self.state.last_error = f'gain ramp stopped by the law: {err}'

    @property
    def ramping(self) -> bool:
        """Whether a gain change is being ramped in."""
        return self._ramp is not None

    # ------------------------------------------------------------------ status
    def status(self, now_ns: int) -> Status:
        """
        Return the loop's health at steady time ``now_ns``.

        The achieved step rate is measured between two calls.
        """
        s = self.state
        c = s.counters
        prev = self._status_prev
        self._status_prev = (now_ns, c.steps)
        rate = float('nan')
        if prev is not None and now_ns > prev[0]:
            rate = (c.steps - prev[1]) / ((now_ns - prev[0]) * 1e-9)
        lockstep = self.settings.lockstep
        if not s.active:
            level, text = 'WARN', 'inactive: publishing the safe effort'
        elif s.latest is None and s.fault is None:
            level, text = 'WARN', 'waiting for the first valid joint state'
        elif s.fault is not None:
            level, text = 'ERROR', f'fault: {s.fault}'
        elif s.external_fault is not None:
            level, text = 'ERROR', s.external_fault
        elif s.stale:
            level, text = 'ERROR', 'joint states stale: publishing the safe effort'
        elif (not lockstep and s.last_step_ns is not None
              and now_ns - s.last_step_ns > self.settings.timeout_ns):
            level, text = 'ERROR', 'enabled but the law is not stepping'
        elif not lockstep and s.last_step_ns is None:
            level, text = 'ERROR', 'enabled but the law has not stepped yet'
        else:
            level, text = 'OK', 'running'
        frac = c.saturated_steps / c.steps if c.steps else 0.0
        values: Dict[str, Any] = {
            'active': s.active, 'law': self.config.law, 'lockstep': lockstep,
            'trigger': self.settings.trigger.value,
            'stamp_source': '' if s.stamp_mode is None else s.stamp_mode.value,
            'rate_hz': rate, 'nominal_rate_hz': 1.0 / self.period,
            'saturated_fraction': frac, 'ramping_gains': self.ramping,
            'last_error': s.last_error, 'effort_source': s.effort_source,
            'last_effort_issue': s.last_effort_issue, **c.as_dict()}
        if self.planning is not None:
            stats = self.planning.stats
            values.update({'planner': 'inline', 'plans_requested': stats.requests,
                           'plans_installed': stats.installed, 'plans_late': stats.late})
            if self.planner is not None:
                values.update(self.planner.status())
        return Status(level, text, values)
