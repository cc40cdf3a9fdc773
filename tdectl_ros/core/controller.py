"""
The interface every control law presents, and the controller that runs a law's kernel.

A controller owns fixed parameters (a frozen dataclass), an explicit state
and one :meth:`Controller.step` per control period ``L``.  Arrays are
``(n,)`` for one robot or ``(B, n)`` for a batch of ``B`` independent closed
loops run in lock-step by the simulator.

:class:`KernelController` runs a law declared by a
:class:`~tdectl_ros.core.laws.spec.LawSpec`: the law's scalar kernel on the
``python`` or ``numba`` backend (:mod:`tdectl_ros.core.backend`), its state
in one flat vector (:meth:`KernelController.snapshot` returns it by name).
A law may offer more than stepping: :attr:`Controller.planning` is the
:class:`Planning` capability of a law that plans ahead (``None`` for the
others); the control loop uses it, nothing probes for attributes.
"""

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Dict, Mapping, Optional, Protocol, Tuple, TYPE_CHECKING

import numpy as np

from ._arrays import as_vector, optional_vector
from .backend import numba_law, numba_step, resolve_backend, warm_up
from .engine import Engine, make_engine, StepResult
from .errors import ConfigError
from .kernels import MODEL_LEN
from .laws.spec import ChangeKind, KernelContext
from .reference import Reference
from .saturation import TorqueLimits
from ..wire import DIAGNOSTIC_SIGNALS

if TYPE_CHECKING:  # pragma: no cover
    from .laws.spec import LawSpec
    from .planning.planner import Plan, PlanRequest

__all__ = ['Controller', 'KernelController', 'LawState', 'Planning', 'PlannerStats',
           'StepResult', 'DIAGNOSTIC_SIGNALS']


@dataclass
class PlannerStats:
    """Counters of the plan hand-over since the last reset."""

    requests: int = 0
    installed: int = 0
    late: int = 0
    seconds_total: float = 0.0
    seconds_max: float = 0.0


class Planning(Protocol):
    """
    The capability of a law that plans ahead (law ``anticipating``).

    Offline the law plans inside its step (``inline`` true: the numbers depend
    on nothing but the configuration).  In a real-time loop the loop sets
    ``inline`` false, takes each request the law makes (:meth:`take_request`),
    has it computed elsewhere and offers the plan back (:meth:`offer`); a plan
    that has not arrived by its install step is dropped and counted as late.
    :meth:`planner_lost` tells the law that no plan will come any more (the
    planner died or hangs): it returns bumplessly to its reactive tracker.
    """

    inline: bool

    def take_request(self) -> Optional['PlanRequest']:
        """Return the plan request made at the last step, once (``None``: none)."""

    def offer(self, plan: 'Plan') -> None:
        """Offer a finished plan (callable from another thread)."""

    def planner_lost(self) -> None:
        """Return to the reactive tracker at the next step, bumplessly: no plan will come."""

    def planner_restored(self) -> None:
        """Resume the plan requests: a planner is back."""

    @property
    def stats(self) -> PlannerStats:
        """Return the hand-over counters."""


@dataclass(frozen=True)
class LawState:
    """
    A copy of a kernel law's state, by slot name (:attr:`~.laws.spec.Kernel.state`).

    ``values[name]`` is a scalar per member for a header slot and an ``(..., n)``
    array for a per-joint slot; ``vector`` the flat state it was read from.
    Changing a copy changes nothing: :meth:`KernelController.load_state` loads one.
    """

    values: Mapping[str, np.ndarray]
    vector: np.ndarray

    def __getitem__(self, name: str) -> np.ndarray:
        """Return slot ``name``."""
        return self.values[name]


class Controller(ABC):
    """
    Base class of all control laws.

    Parameters
    ----------
    params:
        The law's frozen parameter dataclass; per-joint fields have shape
        ``(n,)`` or, for a batch, ``(B, n)``.
    reference:
        Desired trajectory, used by :meth:`step`.
    limits:
        Actuator limits; :meth:`step` returns the clipped torque.
    period:
        Control period ``L`` in s (also the TDE delay).
    batch:
        ``None`` for a single robot, else the batch size ``B``.

    """

    #: Registry name of the law (``law`` parameter).
    name: str = ''
    #: The planning capability (``None``: the law does not plan).
    planning: Optional[Planning] = None
    #: The executor of the steps (``'numba'``, ``'python'``; ``'numpy'`` for the oracle).
    backend: str = ''

    def __init__(self, params: Any, reference: Optional[Reference], limits: TorqueLimits,
                 period: float, *, batch: Optional[int] = None):
        if not (np.isfinite(period) and period > 0):
            raise ConfigError(f'control_period: expected a finite value > 0 s, got {period}')
        self.n_joints = limits.n_joints
        self.limits = limits
        self.period = float(period)
        self.batch = batch
        self.params = params
        self._reference: Optional[Reference] = None
        self._check_reference(reference)
        self._reference = reference

    @property
    def shape(self) -> Tuple[int, ...]:
        """Return ``(n,)`` or ``(B, n)``."""
        return (self.n_joints,) if self.batch is None else (self.batch, self.n_joints)

    def _check_reference(self, reference: Optional[Reference]) -> None:
        if reference is not None and reference.n_joints != self.n_joints:
            raise ConfigError(f'reference: expected {self.n_joints} joints (as the limits), '
                              f'got {reference.n_joints}')

    @property
    def reference(self) -> Optional[Reference]:
        """Return the desired trajectory :meth:`step` evaluates (``None``: use ``step_arrays``)."""
        return self._reference

    @reference.setter
    def reference(self, reference: Optional[Reference]) -> None:
        self._check_reference(reference)
        self._reference = reference
        self._reference_changed(reference)

    def _reference_changed(self, reference: Optional[Reference]) -> None:
        """React to a new reference (a subclass packs it, forgets what it learned, ...)."""

    def _check_shapes(self, params: Any) -> None:
        """Check that every array field of ``params`` broadcasts to the state shape."""
        for name, value in vars(params).items():
            if isinstance(value, np.ndarray) and value.ndim:
                try:
                    np.broadcast_to(value, self.shape)
                except ValueError:
                    raise ConfigError(f'{name}: expected shape broadcastable to '
                                      f'{self.shape}, got {value.shape}') from None

    def warm_up(self) -> float:
        """Compile or load this controller's kernels now; return the seconds it took."""
        return 0.0

    def switch_backend(self, backend: str) -> None:
        """Run the following steps on ``backend`` (a law without kernels keeps its own)."""

    def _vectors(self, q: Any, qd: Any, u_prev: Any
                 ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        batch = self.batch is not None
        q = as_vector(q, self.n_joints, 'q', allow_batch=batch)
        qd = optional_vector(qd, self.n_joints, 'qd', allow_batch=batch)
        u_prev = optional_vector(u_prev, self.n_joints, 'u_prev', allow_batch=batch)
        shape = self.shape
        q = np.broadcast_to(q, shape).copy()
        qd = np.zeros(shape) if qd is None else np.broadcast_to(qd, shape).copy()
        u_prev = np.zeros(shape) if u_prev is None else self.limits.clip(
            np.broadcast_to(u_prev, shape))
        return q, qd, u_prev

    def validate_inputs(self, q: Any, qd: Any = None, u_meas: Any = None
                        ) -> Tuple[np.ndarray, Optional[np.ndarray], Optional[np.ndarray]]:
        """Return the inputs of a step as float arrays of the controller's shape (or raise)."""
        batch = self.batch is not None
        n = self.n_joints
        return (as_vector(q, n, 'q', allow_batch=batch),
                optional_vector(qd, n, 'qd', allow_batch=batch),
                optional_vector(u_meas, n, 'u_meas', allow_batch=batch))

    @abstractmethod
    def reset(self, t: float, q: Any, qd: Any = None, u_prev: Any = None) -> None:
        """
        Re-initialise the internal state from a measurement.

        Parameters
        ----------
        t:
            Time of the measurement, s.  The first :meth:`step` is expected
            with this same measurement at this same time (as the simulator
            and the controller node do).
        q, qd:
            Current position (rad) and, if known, velocity (rad/s); the
            delay line is set at ``t - L`` and ``t - 2L`` so that the first
            velocity estimate is ``qd`` (zero if unknown) and the first
            acceleration estimate 0.
        u_prev:
            The torque currently applied, N m (default 0).  Passing the last
            command makes a reset bumpless.

        """

    @property
    def ready(self) -> bool:
        """Whether the controller has been reset (it may step)."""
        return self.snapshot() is not None

    def step(self, t: float, q: Any, qd: Any = None, u_meas: Any = None) -> StepResult:
        """
        Compute the torque for the measurement ``q`` taken at time ``t``.

        ``t`` is the time of the sample (s); it must increase from step to
        step (the finite differences use the actual intervals).  ``qd`` is the
        measured velocity, used only with ``velocity_source='measured'``;
        ``u_meas`` the torque the robot reports as applied over the last
        interval, used only with ``u_prev_source='measured'``.  Inputs are
        validated (shape and finiteness) before they can reach the state,
        then the reference is evaluated at ``t`` for :meth:`step_arrays`.
        """
        if not self.ready:
            raise RuntimeError('controller.step() called before reset()')
        if self.reference is None:
            raise RuntimeError('controller has no reference; use step_arrays()')
        q, qd, u_meas = self.validate_inputs(q, qd, u_meas)
        yd, yd_dot, yd_ddot = self.reference.evaluate(float(t))
        return self.step_arrays(float(t), q, qd, yd, yd_dot, yd_ddot, u_meas)

    @abstractmethod
    def step_arrays(self, t: float, q: np.ndarray, qd: Optional[np.ndarray],
                    yd: np.ndarray, yd_dot: np.ndarray, yd_ddot: np.ndarray,
                    u_meas: Optional[np.ndarray] = None) -> StepResult:
        """Unchecked step with the reference given (used by the simulator)."""

    @abstractmethod
    def set_params(self, params: Any) -> None:
        """Swap in new parameters of the same law, keeping the state."""

    @abstractmethod
    def snapshot(self) -> Any:
        """Return a copy of the current state (``None`` before :meth:`reset`)."""

    @property
    def measured_velocity(self) -> bool:
        """Whether the law takes the measured velocity (a reset then uses it too)."""
        return False

    @property
    def reported_effort(self) -> bool:
        """Whether the law takes ``u(t - L)`` from the effort the robot reports."""
        return False

    def change(self, old: Any, new: Any) -> ChangeKind:
        """
        Return how this controller goes from parameters ``old`` to ``new`` at run time.

        :attr:`ChangeKind.RAMP <.laws.spec.ChangeKind>`: interpolate
        (:meth:`interpolate`) over the ramp; ``SWITCH``: apply at once with a
        bumpless restart; ``SAME``: nothing to do.  The base class knows no
        law: it switches.
        """
        return ChangeKind.SWITCH

    def interpolate(self, a: Any, b: Any, w: float) -> Any:
        """Return the parameters a fraction ``w`` of the way from ``a`` to ``b``."""
        return b


class KernelController(Controller):
    """
    A law that runs as a scalar kernel (every law of :mod:`tdectl_ros.core.laws`).

    Parameters
    ----------
    spec:
        The law.
    params, reference, limits, period, batch:
        As :class:`Controller`.
    backend:
        ``'auto'`` (default), ``'numba'`` or ``'python'``; the one chosen is
        :attr:`backend`.
    model:
        The robot model, for a law that needs one.

    """

    def __init__(self, spec: 'LawSpec', params: Any, reference: Optional[Reference],
                 limits: TorqueLimits, period: float, *, batch: Optional[int] = None,
                 backend: str = 'auto', model: Any = None):
        super().__init__(params, reference, limits, period, batch=batch)
        self.spec = spec
        self.name = spec.name
        self.kernel = spec.kernel
        self.model = model
        self._ctx = KernelContext(self.period, limits, self.shape, model)
        P, MP = self._pack(params)
        self.backend = resolve_backend(backend, batch=batch is not None)
        self._engine: Engine = make_engine(self.kernel.step, P, MP, self.shape, self.period,
                                           reference, self.backend)

    def _pack(self, params: Any) -> Tuple[np.ndarray, np.ndarray]:
        self._check_shapes(params)
        packed = self.kernel.pack(params, self._ctx)
        if packed is None:
            raise ConfigError(f'law {self.name}: this robot model has no kernel vector '
                              f'({type(self.model).__name__}); use a model of core.model')
        P, MP = packed
        if MP is None:
            MP = np.zeros(self.shape[:-1] + (MODEL_LEN,))
        return P, MP

    def _reference_changed(self, reference: Optional[Reference]) -> None:
        if getattr(self, '_engine', None) is not None:
            self._engine.set_reference(reference)       # packed for the kernel

    def warm_up(self) -> float:
        """Compile or load this controller's kernels now; return the seconds it took."""
        if self.backend != 'numba':
            return 0.0
        return warm_up('numba', ('step',) if self.batch is None else ('batch_step',),
                       (self.kernel.step,))

    def switch_backend(self, backend: str) -> None:
        """
        Run the following steps on ``backend`` (``'python'`` or ``'numba'``), state kept.

        Both backends run the same kernels and give the same numbers, so a
        switch between two steps (a period boundary) changes nothing in the
        trajectory; the numba kernels must be compiled or cached already
        (:func:`~tdectl_ros.core.backend.warm_up`), else the first call
        compiles them here.
        """
        backend = resolve_backend(backend, batch=self.batch is not None)
        if backend == self.backend:
            return
        if backend == 'numba':
            numba_law(self.kernel.step)
            if self.batch is None:
                numba_step(self.kernel.step)
        self._engine = self._engine.converted(backend)
        self.backend = backend

    @property
    def ready(self) -> bool:
        """Whether the controller has been reset (it may step)."""
        return self._engine.S is not None

    def reset(self, t: float, q: Any, qd: Any = None, u_prev: Any = None) -> None:
        """Re-initialise the state from a measurement (see :meth:`Controller.reset`)."""
        q, qd, u_prev = self._vectors(q, qd, u_prev)
        self._engine.load_state(self.kernel.initial_state(self.params, self._ctx, float(t), q,
                                                          qd, u_prev))

    def step(self, t: float, q: Any, qd: Any = None, u_meas: Any = None) -> StepResult:
        """One control period on the measurement ``q`` at ``t`` (see :meth:`Controller.step`)."""
        return self._engine.step(t, q, qd, u_meas)

    def step_arrays(self, t: float, q: np.ndarray, qd: Optional[np.ndarray],
                    yd: np.ndarray, yd_dot: np.ndarray, yd_ddot: np.ndarray,
                    u_meas: Optional[np.ndarray] = None) -> StepResult:
        """Unchecked step with the reference given (used by the simulator)."""
        return self._engine.step_arrays(t, q, qd, yd, yd_dot, yd_ddot, u_meas)

    def set_params(self, params: Any) -> None:
        """Swap in new parameters of the same law, keeping the state (the law may adjust it)."""
        if type(params) is not type(self.params):
            raise ConfigError(f'expected {type(self.params).__name__}, '
                              f'got {type(params).__name__}')
        P, MP = self._pack(params)
        S = self._engine.state_vector()
        if S is not None and self.kernel.retune is not None:
            self.kernel.retune(self.params, params, self._ctx, S)
            self._engine.load_state(S)
        self._engine.store(P, MP)
        self.params = params

    @property
    def measured_velocity(self) -> bool:
        """Whether the law takes the measured velocity (the law says)."""
        return bool(self.spec.measured_velocity(self.params))

    @property
    def reported_effort(self) -> bool:
        """Whether the law takes ``u(t - L)`` from the reported effort (the law says)."""
        return bool(self.spec.reported_effort(self.params))

    @property
    def engine(self) -> Engine:
        """Return what runs the kernel: the law's compiled step, ``P``, ``MP``, the state ``S``."""
        return self._engine

    def change(self, old: Any, new: Any) -> ChangeKind:
        """Return how this controller goes from ``old`` to ``new`` (the law says)."""
        return self.spec.change(old, new)

    def interpolate(self, a: Any, b: Any, w: float) -> Any:
        """Return the parameters a fraction ``w`` from ``a`` to ``b`` (the law's ramp)."""
        return self.spec.interpolate(a, b, w)

    def snapshot(self) -> Optional[LawState]:
        """Return a copy of the state by slot name (``None`` before :meth:`reset`)."""
        S = self._engine.state_vector()
        if S is None:
            return None
        return LawState(self.kernel.state.view(S, self.n_joints), S)

    def state_vector(self) -> Optional[np.ndarray]:
        """Return a copy of the flat state (``None`` before :meth:`reset`)."""
        return self._engine.state_vector()

    def load_state(self, state: Any) -> None:
        """Load a state (a :class:`LawState`, a flat vector, or ``None`` to clear it)."""
        if isinstance(state, LawState):
            state = state.vector
        self._engine.load_state(None if state is None else np.asarray(state, dtype=float))

    @property
    def time_of_last_sample(self) -> float:
        """Return the time of the last stepped sample (the state's ``t``; NaN before a reset)."""
        S = self._engine.state_vector()
        if S is None:
            return float('nan')
        return float(np.reshape(S, (-1, S.shape[-1]))[0, 0])


def state_slots(controller: Controller) -> Dict[str, Any]:
    """Return the state of ``controller`` by name (for messages and tests)."""
    snap = controller.snapshot()
    if isinstance(snap, LawState):
        return dict(snap.values)
    return {} if snap is None else dict(vars(snap))
