"""
Desired trajectories and external disturbances, both functions of time.

A :class:`Reference` returns ``(yd, yd_dot, yd_ddot)`` with analytic
derivatives; a :class:`Disturbance` returns the torque ``d(t)`` of Eq. (1).
Both accept a scalar time (result ``(n,)``) or a time grid of shape ``(K,)``
(result ``(K, n)``), so the simulator can evaluate them once for a whole run.
"""

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from fractions import Fraction
import math
from typing import cast, List, Optional, Sequence, Tuple, TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .errors import ConfigError

__all__ = [
    'Reference', 'SinusoidReference', 'ConstantReference', 'StepReference',
    'Disturbance', 'SinusoidSumDisturbance', 'NoDisturbance',
    'paper_trajectory', 'paper_simulation_disturbance', 'paper_experiment_disturbance',
]


#: Largest denominator of a frequency ratio for sinusoids to count as commensurate.
MAX_PERIOD_DENOMINATOR = 12


def _vec(value: ArrayLike, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ConfigError(f'{name}: expected a non-empty list of finite numbers, got {value!r}')
    return arr


def _time(t: ArrayLike) -> Tuple[np.ndarray, bool]:
    arr = np.asarray(t, dtype=float)
    return (arr[:, None], True) if arr.ndim == 1 else (arr, False)


def _ref_vector(kind: int, step_time: float, cols: Sequence[np.ndarray]) -> np.ndarray:
    from . import kernels as K
    code = (K.REF_SINUSOID, K.REF_CONSTANT, K.REF_STEP)[kind]
    n = len(cols[0])
    out = np.zeros(K.REF_HDR + K.REF_W * n)
    out[0] = code
    out[1] = step_time
    out[K.REF_HDR:] = np.stack(cols, -1).ravel()
    return out


class Reference(ABC):
    """A desired joint trajectory with analytic first and second derivatives."""

    n_joints: int

    @property
    def period(self) -> Optional[float]:
        """
        Return the smallest ``P > 0`` with ``yd(t + P) = yd(t)`` for all ``t``, s.

        ``None`` when the trajectory is not periodic (or its period is not
        known); a constant has no defined period.
        """
        return None

    @abstractmethod
    def evaluate(self, t: ArrayLike) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return ``(yd [rad], yd_dot [rad/s], yd_ddot [rad/s^2])`` at time ``t`` [s]."""

    def kernel_vector(self) -> Optional[np.ndarray]:
        """
        Return the reference as a kernel vector (:mod:`.kernels`, ``REF_*``), or ``None``.

        ``None``: no scalar kernel evaluates this reference; a controller then
        evaluates it with numpy (:meth:`evaluate`) before each step.
        """
        return None

    def jumps(self, t0: float, t1: float) -> Tuple[Tuple[float, np.ndarray, np.ndarray], ...]:
        """
        Return the discontinuities in ``t0 < t <= t1``: ``(time, dy [rad], dv [rad/s])``.

        At ``time`` the value jumps by ``dy`` and the velocity by ``dv`` (per
        joint); :meth:`evaluate` is right-continuous there.  A smooth
        reference has none (the default).
        """
        return ()


@dataclass(frozen=True)
class SinusoidReference(Reference):
    """``yd_i(t) = offset_i + a_i sin(w_i t) + b_i cos(w_i t)`` (rad, rad/s)."""

    offset: Tuple[float, ...]
    sin_amplitude: Tuple[float, ...]
    cos_amplitude: Tuple[float, ...]
    omega: Tuple[float, ...]

    if TYPE_CHECKING:  # pragma: no cover
        # Set by __post_init__, not dataclass fields (declared for the type checker only).
        _arrs: List[np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        arrs = [_vec(getattr(self, f), f'reference.{f}')
                for f in ('offset', 'sin_amplitude', 'cos_amplitude', 'omega')]
        n = arrs[0].size
        if any(a.size != n for a in arrs):
            raise ConfigError('reference: expected offset, sin_amplitude, cos_amplitude and '
                              f'omega of equal length, got {[a.size for a in arrs]}')
        object.__setattr__(self, '_arrs', arrs)

    @property
    def n_joints(self) -> int:  # type: ignore[override]
        """Return the number of joints."""
        return len(self.offset)

    @property
    def period(self) -> Optional[float]:
        """
        Return the common period of the joints' sinusoids, s (``None``: none).

        Joints with zero amplitude or frequency are constant and do not
        count.  The moving joints' frequencies must be commensurate: each
        ``|w_i| / w_min`` equal to a fraction with denominator at most
        :data:`MAX_PERIOD_DENOMINATOR` to 1e-9 relative; the period is then
        ``2 pi q / w_min`` with ``q`` the least common multiple of the
        denominators.
        """
        _, a, b, w = self._arrs
        moving = (np.abs(w) > 0.0) & ((a != 0.0) | (b != 0.0))
        if not moving.any():
            return None
        freqs = np.abs(w[moving])
        w_min = float(freqs.min())
        lcm = 1
        for f in freqs:
            ratio = float(f) / w_min
            frac = Fraction(ratio).limit_denominator(MAX_PERIOD_DENOMINATOR)
            if abs(float(frac) - ratio) > 1e-9 * ratio:
                return None
            lcm = lcm * frac.denominator // math.gcd(lcm, frac.denominator)
        return 2.0 * math.pi * lcm / w_min

    def evaluate(self, t: ArrayLike) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Analytic value and derivatives."""
        tt, _ = _time(t)
        off, a, b, w = self._arrs
        s, c = np.sin(w * tt), np.cos(w * tt)
        y = off + a * s + b * c
        yd = w * (a * c - b * s)
        ydd = -w * w * (a * s + b * c)
        return y, yd, ydd

    def kernel_vector(self) -> Optional[np.ndarray]:
        """Return ``[REF_SINUSOID, 0]`` then ``(offset, a, b, w)`` per joint."""
        return _ref_vector(0, 0.0, self._arrs)


@dataclass(frozen=True)
class ConstantReference(Reference):
    """``yd(t) = value`` with zero derivatives."""

    value: Tuple[float, ...]

    if TYPE_CHECKING:  # pragma: no cover
        # Set by __post_init__, not dataclass fields (declared for the type checker only).
        _v: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, '_v', _vec(self.value, 'reference.offset'))

    @property
    def n_joints(self) -> int:  # type: ignore[override]
        """Return the number of joints."""
        return len(self.value)

    def evaluate(self, t: ArrayLike) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Constant value, zero derivatives."""
        tt, _ = _time(t)
        y = self._v + 0.0 * tt
        return y, np.zeros_like(y), np.zeros_like(y)

    def kernel_vector(self) -> Optional[np.ndarray]:
        """Return ``[REF_CONSTANT, 0]`` then ``(value, 0, 0, 0)`` per joint."""
        v = self._v
        return _ref_vector(1, 0.0, [v, 0.0 * v, 0.0 * v, 0.0 * v])


@dataclass(frozen=True)
class StepReference(Reference):
    """
    ``yd(t) = initial`` for ``t < step_time``, ``initial + height`` after.

    The derivatives are zero everywhere (the impulse at the step is not
    represented), as a setpoint step is commanded on a real robot.
    """

    initial: Tuple[float, ...]
    height: Tuple[float, ...]
    step_time: float

    if TYPE_CHECKING:  # pragma: no cover
        # Set by __post_init__, not dataclass fields (declared for the type checker only).
        _a: np.ndarray = field(init=False, repr=False, compare=False)
        _h: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        a = _vec(self.initial, 'reference.offset')
        h = _vec(self.height, 'reference.step_height')
        if a.size != h.size:
            raise ConfigError(f'reference.step_height: expected {a.size} values, got {h.size}')
        if not math.isfinite(self.step_time):
            raise ConfigError(f'reference.step_time: expected a finite time, got {self.step_time}')
        object.__setattr__(self, '_a', a)
        object.__setattr__(self, '_h', h)

    @property
    def n_joints(self) -> int:  # type: ignore[override]
        """Return the number of joints."""
        return len(self.initial)

    def evaluate(self, t: ArrayLike) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Piecewise constant value, zero derivatives."""
        tt, _ = _time(t)
        y = self._a + self._h * (tt >= self.step_time)
        return y, np.zeros_like(y), np.zeros_like(y)

    def kernel_vector(self) -> Optional[np.ndarray]:
        """Return ``[REF_STEP, step_time]`` then ``(initial, height, 0, 0)`` per joint."""
        a, h = self._a, self._h
        return _ref_vector(2, float(self.step_time), [a, h, 0.0 * a, 0.0 * a])

    def jumps(self, t0: float, t1: float) -> Tuple[Tuple[float, np.ndarray, np.ndarray], ...]:
        """Return the step if ``t0 < step_time <= t1``."""
        if t0 < self.step_time <= t1:
            h = self._h.copy()
            return ((float(self.step_time), h, np.zeros_like(h)),)
        return ()


def paper_trajectory(n: int = 2) -> SinusoidReference:
    """
    Desired trajectory of Sec. 5 (and Sec. 6 for joints 1 and 3).

    ``y1d = 0.4 sin(pi t) + 0.4 cos(pi t)``, ``y2d = 0.6 sin(pi t) + 0.6 cos(pi t)``.
    """
    amp = (0.4, 0.6)[:n]
    return SinusoidReference((0.0,) * n, amp, amp, (math.pi,) * n)


class Disturbance(ABC):
    """External joint torque ``d(t)`` of Eq. (1), N m."""

    n_joints: int

    @abstractmethod
    def __call__(self, t: ArrayLike) -> np.ndarray:
        """Disturbance torque at time ``t`` [s]: ``(n,)`` or ``(K, n)``."""

    def kernel_vector(self) -> Optional[np.ndarray]:
        """Return the disturbance as a kernel vector (``DIST_*``), or ``None`` (numpy only)."""
        return None


@dataclass(frozen=True)
class NoDisturbance(Disturbance):
    """``d(t) = 0``."""

    n_joints: int = 2

    def __call__(self, t: ArrayLike) -> np.ndarray:
        """Zero torque."""
        tt, _ = _time(t)
        return np.zeros(np.shape(tt)[:-1] + (self.n_joints,)) if np.ndim(tt) else \
            np.zeros(self.n_joints)

    def kernel_vector(self) -> Optional[np.ndarray]:
        """Return ``[DIST_NONE, 0, 0]``."""
        from . import kernels as K
        return np.array([float(K.DIST_NONE), 0.0, 0.0])


@dataclass(frozen=True)
class SinusoidSumDisturbance(Disturbance):
    """
    ``d_i(t) = scale * (bias_i + sum_k A_ik sin(w_ik t + phi_ik))``, N m.

    ``terms`` is a tuple, one entry per joint, of ``(A, w, phi)`` triples.
    """

    bias: Tuple[float, ...]
    terms: Tuple[Tuple[Tuple[float, float, float], ...], ...]
    scale: float = 1.0

    if TYPE_CHECKING:  # pragma: no cover
        # Set by __post_init__, not dataclass fields (declared for the type checker only).
        _amp: np.ndarray = field(init=False, repr=False, compare=False)
        _w: np.ndarray = field(init=False, repr=False, compare=False)
        _ph: np.ndarray = field(init=False, repr=False, compare=False)
        _bias: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.terms) != len(self.bias):
            raise ConfigError('disturbance: expected one term list per joint')
        if not math.isfinite(self.scale):
            raise ConfigError(f'disturbance.scale: expected a finite number, got {self.scale}')
        width = max(len(t) for t in self.terms) if self.terms else 0
        amp = np.zeros((len(self.bias), width))
        w = np.zeros_like(amp)
        ph = np.zeros_like(amp)
        for i, joint_terms in enumerate(self.terms):
            for k, (a_, w_, p_) in enumerate(joint_terms):
                amp[i, k], w[i, k], ph[i, k] = a_, w_, p_
        object.__setattr__(self, '_amp', amp)
        object.__setattr__(self, '_w', w)
        object.__setattr__(self, '_ph', ph)
        object.__setattr__(self, '_bias', np.asarray(self.bias, dtype=float))

    @property
    def n_joints(self) -> int:  # type: ignore[override]
        """Return the number of joints."""
        return len(self.bias)

    def __call__(self, t: ArrayLike) -> np.ndarray:
        """Evaluate the sum of sinusoids."""
        tt = np.asarray(t, dtype=float)[..., None, None]
        s = np.sum(self._amp * np.sin(self._w * tt + self._ph), axis=-1)
        return cast(np.ndarray, self.scale * (self._bias + s))

    def kernel_vector(self) -> Optional[np.ndarray]:
        """Return ``[DIST_SINSUM, scale, width]`` then per joint ``bias, (A, w, phi) x width``."""
        from . import kernels as K
        amp, w, ph = self._amp, self._w, self._ph
        n, width = amp.shape
        blocks = np.concatenate([self._bias[:, None],
                                 np.stack([amp, w, ph], -1).reshape(n, -1)], 1)
        return np.concatenate([[float(K.DIST_SINSUM), float(self.scale), float(width)],
                               blocks.ravel()])


def paper_simulation_disturbance(*, as_printed: bool = False,
                                 scale: float = 1.0) -> SinusoidSumDisturbance:
    """
    Disturbance of Sec. 5, N m.

    ``d = 2 [2.5 sin(2 pi t) + 4 sin(3 pi t) + 1.3;
    5 sin(2 pi t - pi/2) + 0.6 sin(5 pi t) + 1.4]``.  The paper prints
    ``4 sin(3 Pi)``, which is the constant 0; ``as_printed=True`` keeps it.
    """
    pi = math.pi
    joint1: Sequence[Tuple[float, float, float]] = ((5.0, 2 * pi, 0.0),)
    if not as_printed:
        joint1 = ((5.0, 2 * pi, 0.0), (8.0, 3 * pi, 0.0))
    joint2 = ((10.0, 2 * pi, -pi / 2), (1.2, 5 * pi, 0.0))
    return SinusoidSumDisturbance((2.6, 2.8), (tuple(joint1), joint2), scale)


def paper_experiment_disturbance(n: int = 2, *, scale: float = 1.0) -> SinusoidSumDisturbance:
    """Disturbance of Sec. 6: ``d_i = 3 sin(2 t + 0.785)`` on each controlled joint."""
    return SinusoidSumDisturbance((0.0,) * n, (((3.0, 2.0, 0.785),),) * n, scale)
