"""
The interface every control law implements.

A controller owns fixed parameters (a frozen dataclass), an explicit mutable
state (also a dataclass, inspectable and copyable) and one :meth:`step` per
control period ``L``.  Arrays are ``(n,)`` for one robot or ``(B, n)`` for a
batch of ``B`` independent closed loops run in lock-step by the simulator.

Each controller runs on a backend (:mod:`tdectl_ros.core.backend`): the
numpy code of its class (``'numpy'``, the reference implementation) or the
scalar kernels of :mod:`tdectl_ros.core.kernels` (``'python'``, ``'numba'``),
chosen at construction (``backend='auto'``: the fastest available) and
reported by :attr:`Controller.backend`.  On a kernel backend the state lives
in a flat vector; :attr:`Controller.state` then returns a fresh copy as the
law's dataclass (assigning a dataclass loads it), and :meth:`snapshot` is
unchanged.
"""

from abc import ABC, abstractmethod
import copy
from dataclasses import dataclass, fields
from typing import Any, Dict, Mapping, Optional, Tuple

import numpy as np

from .._arrays import as_vector, optional_vector
from ..errors import ConfigError
from ..reference import Reference
from ..saturation import TorqueLimits

__all__ = ['Controller', 'StepResult', 'DIAGNOSTIC_SIGNALS', 'tansig']

#: Per-joint signals every controller reports in :attr:`StepResult.diagnostics`;
#: a law that lacks a quantity reports NaN for it (never a zero that looks real).
DIAGNOSTIC_SIGNALS: Tuple[str, ...] = (
    'yd',          # desired position, rad
    'yd_dot',      # desired velocity, rad/s
    'error',       # q - yd, rad
    'qd_est',      # velocity used by the law, rad/s
    'acc_est',     # delayed acceleration estimate x2dot(t - L), rad/s^2
    'e1',          # backstepping error e1 = q - yd - lambda1, rad
    'e2',          # backstepping error e2 = x2 - alpha - lambda2, rad/s
    'D_hat',       # TDE-error estimate D_hat, rad/s^2
    'lambda1',     # auxiliary state lambda1, rad
    'lambda2',     # auxiliary state lambda2, rad/s
    'theta_hat',   # adaptive saturation-deviation bound
    # law 'anticipating' (controllers/anticipating.py); NaN for the other laws
    'plan_offset',        # planned reference minus yd, rad
    'tau_plan',           # torque the plan expects, N m
    'demand_hat',         # learned torque demand along yd, N m
    'inertia_hat',        # learned effective inertia M_ii, kg m^2
    'model_error',        # forward-validation RMS error of the demand model, N m
    'anticipation_mode',  # 0 reactive, 1 learning, 2 active, 3 fallback
)


def tansig(x: np.ndarray) -> np.ndarray:
    """Eq. (43): ``2 / (1 + exp(-2x)) - 1``, which equals ``tanh(x)``."""
    return np.tanh(x)


@dataclass(frozen=True)
class StepResult:
    """
    Output of one control step.

    Attributes
    ----------
    tau_cmd:
        Commanded torque before saturation, N m.
    u:
        Applied torque ``clip(tau_cmd, lower, upper)``, N m; the only value
        that may be sent to an actuator.
    saturated:
        Boolean mask, true where ``tau_cmd`` lies outside the limits.
    diagnostics:
        The :data:`DIAGNOSTIC_SIGNALS`, each shaped like ``u`` (a mapping;
        on the kernel backends a read-only view of the step's buffer).

    The arrays of one result belong to it: no later step writes into them
    (on the kernel backends they are views into one buffer allocated for
    this step alone), so a caller may keep a result or its ``u`` as long as
    it likes.

    """

    tau_cmd: np.ndarray
    u: np.ndarray
    saturated: np.ndarray
    diagnostics: Mapping[str, np.ndarray]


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
    backend:
        ``'auto'`` (default), ``'numba'``, ``'python'`` or ``'numpy'``
        (:mod:`tdectl_ros.core.backend`); the one chosen is :attr:`backend`.

    """

    #: Registry name of the law (``law`` parameter).
    name: str = ''

    def __init__(self, params: Any, reference: Optional[Reference], limits: TorqueLimits,
                 period: float, *, batch: Optional[int] = None, backend: str = 'auto'):
        self._engine: Any = None
        self._state: Any = None
        if not (np.isfinite(period) and period > 0):
            raise ConfigError(f'control_period: expected a finite value > 0 s, got {period}')
        self.n_joints = limits.n_joints
        self.reference = reference
        self.limits = limits
        self.period = float(period)
        self.batch = batch
        self.params = params
        self._check_params(params)
        from ..fastpath import make_law_engine
        #: The backend this controller runs on: ``'numba'``, ``'python'`` or ``'numpy'``.
        self.backend: str
        self.backend, self._engine = make_law_engine(self, backend)

    @property
    def reference(self) -> Optional[Reference]:
        """Return the desired trajectory :meth:`step` evaluates (``None``: use ``step_arrays``)."""
        return self._reference

    @reference.setter
    def reference(self, reference: Optional[Reference]) -> None:
        if reference is not None and reference.n_joints != self.n_joints:
            raise ConfigError(f'reference: expected {self.n_joints} joints (as the limits), '
                              f'got {reference.n_joints}')
        self._reference = reference
        if self._engine is not None:
            self._engine.set_reference(reference)       # a kernel backend packs it

    @property
    def state(self) -> Any:
        """
        Return the law's state dataclass (``None`` before :meth:`reset`).

        On a kernel backend this is a fresh copy on every access (changing it
        changes nothing; assign a dataclass to load one).
        """
        if self._engine is not None:
            return self._engine.get_state()
        return self._state

    @state.setter
    def state(self, value: Any) -> None:
        if self._engine is not None:
            self._engine.set_state(value)
        else:
            self._state = value

    def warm_up(self) -> float:
        """
        Compile or load this controller's kernels now; return the seconds it took.

        Construction already does it; calling it at configure time makes the
        cost explicit and measurable.  No step compiles anything afterwards.
        """
        from ..backend import warm_up
        return warm_up(self.backend, ('step',) if self.batch is None else ('batch_step',))

    @property
    def _shape(self) -> Tuple[int, ...]:
        return (self.n_joints,) if self.batch is None else (self.batch, self.n_joints)

    def _check_params(self, params: Any) -> None:
        """Check that every array field broadcasts to the state shape."""
        for f in fields(params):
            value = getattr(params, f.name)
            if isinstance(value, np.ndarray) and value.ndim:
                try:
                    np.broadcast_to(value, self._shape)
                except ValueError:
                    raise ConfigError(f'{f.name}: expected shape broadcastable to '
                                      f'{self._shape}, got {value.shape}') from None

    def set_params(self, params: Any) -> None:
        """Swap in new parameters of the same law, keeping the state."""
        if type(params) is not type(self.params):
            raise ConfigError(f'expected {type(self.params).__name__}, '
                              f'got {type(params).__name__}')
        self._check_params(params)
        self.params = params
        if self._engine is not None and not self._engine.repack():
            self._state = self._engine.get_state()     # these parameters need numpy
            self._engine = None
            self.backend = 'numpy'

    def reset(self, t: float, q, qd=None, u_prev=None) -> None:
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
        batch = self.batch is not None
        q = as_vector(q, self.n_joints, 'q', allow_batch=batch)
        qd = optional_vector(qd, self.n_joints, 'qd', allow_batch=batch)
        u_prev = optional_vector(u_prev, self.n_joints, 'u_prev', allow_batch=batch)
        shape = self._shape
        q = np.broadcast_to(q, shape).copy()
        qd = np.zeros(shape) if qd is None else np.broadcast_to(qd, shape).copy()
        u_prev = np.zeros(shape) if u_prev is None else self.limits.clip(
            np.broadcast_to(u_prev, shape))
        self.state = self._initial_state(float(t), q, qd, u_prev)

    @abstractmethod
    def _initial_state(self, t: float, q: np.ndarray, qd: np.ndarray,
                       u_prev: np.ndarray) -> Any:
        """Build the law's state dataclass."""

    def step(self, t: float, q, qd=None, u_meas=None) -> StepResult:
        """
        Compute the torque for the measurement ``q`` taken at time ``t``.

        ``t`` is the time of the sample (s); it must increase from step to
        step (the finite differences use the actual intervals).  ``qd`` is the
        measured velocity, used only with ``velocity_source='measured'``;
        ``u_meas`` the torque the robot reports as applied over the last
        interval, used only with ``u_prev_source='measured'``.  Inputs are
        validated (shape and finiteness) before they can reach the state.
        """
        if self._engine is not None:
            return self._engine.step(t, q, qd, u_meas)
        if self.state is None:
            raise RuntimeError('controller.step() called before reset()')
        if self.reference is None:
            raise RuntimeError('controller has no reference; use step_arrays()')
        batch = self.batch is not None
        q = as_vector(q, self.n_joints, 'q', allow_batch=batch)
        qd = optional_vector(qd, self.n_joints, 'qd', allow_batch=batch)
        u_meas = optional_vector(u_meas, self.n_joints, 'u_meas', allow_batch=batch)
        yd, yd_dot, yd_ddot = self.reference.evaluate(float(t))
        return self.step_arrays(float(t), q, qd, yd, yd_dot, yd_ddot, u_meas)

    @abstractmethod
    def step_arrays(self, t: float, q: np.ndarray, qd: Optional[np.ndarray],
                    yd: np.ndarray, yd_dot: np.ndarray, yd_ddot: np.ndarray,
                    u_meas: Optional[np.ndarray] = None) -> StepResult:
        """Unchecked step with the reference given (used by the simulator)."""

    def snapshot(self) -> Any:
        """Deep copy of the current state (for inspection and tests)."""
        return copy.deepcopy(self.state)

    def _result(self, tau: np.ndarray, u: np.ndarray,
                diag: Dict[str, np.ndarray]) -> StepResult:
        if len(diag) < len(DIAGNOSTIC_SIGNALS):
            nan = np.full(u.shape, np.nan)
            diag = {k: diag.get(k, nan) for k in DIAGNOSTIC_SIGNALS}
        return StepResult(tau, u, self.limits.saturated(tau), diag)
