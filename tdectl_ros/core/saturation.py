"""Per-joint asymmetric actuator saturation ``u = clip(tau, tau_min, tau_max)``."""

from dataclasses import dataclass, field
from typing import cast, Sequence, Tuple, TYPE_CHECKING

import numpy as np

from .errors import ConfigError, ShapeError

__all__ = ['TorqueLimits']


@dataclass(frozen=True)
class TorqueLimits:
    """
    Per-joint torque limits ``lower_i < upper_i`` in N m.

    The paper's Sec. 2 uses symmetric limits ``+-v_i``; its Sec. 5 uses
    ``[-16, +15]``.  Only boundedness of ``sat(tau) - tau`` matters to the
    proof, so asymmetric limits are the general case.
    """

    lower: Tuple[float, ...]
    upper: Tuple[float, ...]

    if TYPE_CHECKING:  # pragma: no cover
        # Set by __post_init__, not dataclass fields (declared for the type checker only).
        _lo: np.ndarray = field(init=False, repr=False, compare=False)
        _hi: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lo = np.asarray(self.lower, dtype=float)
        hi = np.asarray(self.upper, dtype=float)
        if lo.ndim != 1 or hi.shape != lo.shape or lo.size == 0:
            raise ConfigError(f'limits: expected effort_min and effort_max of equal length >= 1, '
                              f'got {lo.shape} and {hi.shape}')
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ConfigError(f'limits: expected finite values, got effort_min={lo.tolist()}, '
                              f'effort_max={hi.tolist()}')
        bad = np.nonzero(lo >= hi)[0]
        if bad.size:
            i = int(bad[0])
            raise ConfigError(f'limits: expected effort_min < effort_max for every joint, '
                              f'joint {i} has {lo[i]} >= {hi[i]}')
        object.__setattr__(self, 'lower', tuple(lo.tolist()))
        object.__setattr__(self, 'upper', tuple(hi.tolist()))
        object.__setattr__(self, '_lo', lo)
        object.__setattr__(self, '_hi', hi)

    @classmethod
    def symmetric(cls, bound: Sequence[float]) -> 'TorqueLimits':
        """Limits ``[-v_i, +v_i]``."""
        v = np.asarray(bound, dtype=float)
        return cls(tuple((-v).tolist()), tuple(v.tolist()))

    @property
    def n_joints(self) -> int:
        """Return the number of joints."""
        return len(self.lower)

    @property
    def lower_array(self) -> np.ndarray:
        """Lower limits as a read-only ``(n,)`` array."""
        return self._lo

    @property
    def upper_array(self) -> np.ndarray:
        """Upper limits as a read-only ``(n,)`` array."""
        return self._hi

    def clip(self, tau: np.ndarray) -> np.ndarray:
        """
        Apply the saturation: ``min(max(tau, lower), upper)`` per joint.

        NaN entries become the torque closest to zero inside the limits, so a
        non-finite command can never reach the wire.
        """
        tau = np.asarray(tau, dtype=float)
        if tau.shape[-1:] != (self.n_joints,):
            raise ShapeError(f'tau: expected shape (..., {self.n_joints}), got {tau.shape}')
        u: np.ndarray = np.minimum(np.maximum(tau, self._lo), self._hi)
        if np.isnan(u).any():
            u = np.where(np.isnan(u), self.safe_torque(), u)
        return u

    def safe_torque(self) -> np.ndarray:
        """Torque closest to zero inside the limits (zero when 0 is inside)."""
        return cast(np.ndarray, np.clip(0.0, self._lo, self._hi))

    def saturated(self, tau: np.ndarray) -> np.ndarray:
        """Boolean mask of joints whose command lies outside the limits."""
        tau = np.asarray(tau, dtype=float)
        return cast(np.ndarray, (tau > self._hi) | (tau < self._lo))
