"""
Time-delay estimation of the numpy reference laws (the oracle of :mod:`..laws._tde`).

With ``L`` the control period and ``q_k`` the position at ``t = kL``:

* velocity, Eq. (8): ``x2 = (q_k - q_{k-1}) / L`` (or the measured velocity);
* delayed acceleration, Eq. (9) corrected: ``acc = (q_k - 2 q_{k-1} + q_{k-2}) / L^2``,
  which *is* ``x2dot(t - L)`` (the paper divides by ``L``, a typo);
* TDE, Eq. (5): ``S_hat = u_{k-1} - Mbar acc``.

An optional first-order low-pass (cutoff ``fc`` Hz, exact discretisation
``y <- y + a (x - y)``, ``a = 1 - exp(-2 pi fc L)``) is applied to ``acc``
and identically to ``u_{k-1}``, so the two stay time-aligned in Eq. (5).
``u_{k-1}`` is the *applied* (saturated) torque by default; storing the
commanded torque instead (``u_prev_source='commanded'``) is kept only to
show that it winds up under saturation.  ``'measured'`` uses the torque the
robot reports as applied (the ``effort`` of its JointState, when present),
which stays time-aligned with the positions even when commands reach the
robot late.
"""

from dataclasses import dataclass
import math
from typing import cast, Optional, Tuple

import numpy as np
from numpy.typing import ArrayLike

from ..errors import TimingError

__all__ = ['TDEState', 'filter_coefficient', 'sample_interval', 'check_interval']


def filter_coefficient(cutoff_hz: ArrayLike, period: float) -> Optional[np.ndarray]:
    """
    Return the exact ZOH coefficient ``1 - exp(-2 pi fc L)``, or ``None`` for no filter.

    ``fc = 0`` (for every batch member and joint) means no filter; where only
    some members or joints have ``fc = 0``, their coefficient is 0 and
    :meth:`TDEState.estimates` passes their values through unfiltered.
    """
    fc = np.asarray(cutoff_hz, dtype=float)
    if not np.any(fc):
        return None
    return cast(np.ndarray, 1.0 - np.exp(-2.0 * math.pi * fc * period))


def sample_interval(dt: float, period: float) -> float:
    """
    Return the interval between two samples, snapped to ``period`` within 1 ns.

    Stamps are integer nanoseconds on the wire: a difference within 1 ns of the
    nominal period is the nominal period, so uniform sampling gives Eq. (8)
    and (9) exactly.
    """
    return period if abs(dt - period) <= 1e-9 else dt


def check_interval(dt: float, t: float) -> None:
    """Raise :class:`TimingError` unless the sample is newer than the previous one."""
    if not dt > 0.0:
        raise TimingError(f'sample time {t!r} s: expected a time after the previous sample '
                          f'(interval {dt!r} s); a repeated sample must not be stepped')


@dataclass
class TDEState:
    """Delayed values the TDE needs (all ``(n,)`` or ``(B, n)``)."""

    t: float               # time of q_{k-1}, s
    t_2: float             # time of q_{k-2}, s
    q_1: np.ndarray        # q_{k-1}, rad
    q_2: np.ndarray        # q_{k-2}, rad
    u_prev: np.ndarray     # torque applied during the previous period, N m
    acc_f: np.ndarray      # filtered acceleration estimate, rad/s^2
    u_f: np.ndarray        # u_prev through the same filter, N m

    @classmethod
    def initial(cls, t: float, q: np.ndarray, qd: np.ndarray, u_prev: np.ndarray,
                period: float) -> 'TDEState':
        """Delay line at ``t - L``, ``t - 2L`` consistent with ``qd`` and zero acceleration."""
        return cls(t - period, t - 2.0 * period, q - period * qd, q - 2.0 * period * qd,
                   u_prev.copy(), np.zeros_like(q), u_prev.copy())

    def estimates(self, t: float, q: np.ndarray, qd: Optional[np.ndarray], period: float,
                  use_measured: bool, filt: Optional[np.ndarray],
                  u_meas: Optional[np.ndarray] = None,
                  fallback: Optional[np.ndarray] = None
                  ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return ``(x2, acc, u_tde)`` for the sample ``q`` taken at time ``t``.

        The differences use the actual sample intervals
        ``h1 = t_k - t_{k-1}``, ``h2 = t_{k-1} - t_{k-2}``:
        ``x2 = (q_k - q_{k-1}) / h1`` and
        ``acc = 2 ((q_k - q_{k-1}) / h1 - (q_{k-1} - q_{k-2}) / h2) / (h1 + h2)``,
        which are Eq. (8) and the corrected Eq. (9) when ``h1 = h2 = L``; a
        skipped sample then gives the right slope instead of twice it.
        ``u_meas`` is the torque the robot reports as applied over the last
        interval (``u_prev_source='measured'``); without it the stored one is
        used.  ``filt`` is the low-pass coefficient (``None``: no filter).
        ``fallback`` (``None`` unless the law takes the reported effort) is the
        coefficient used without ``u_meas`` where ``filt`` is 0 or ``None``.
        """
        h1 = sample_interval(t - self.t, period)
        check_interval(h1, t)
        h2 = sample_interval(self.t - self.t_2, period)
        if use_measured and qd is not None:
            x2 = qd
        else:
            x2 = (q - self.q_1) / h1
        if h1 == period and h2 == period:
            acc = (q - 2.0 * self.q_1 + self.q_2) / (period * period)
        else:
            acc = 2.0 * ((q - self.q_1) / h1 - (self.q_1 - self.q_2) / h2) / (h1 + h2)
        u_prev = self.u_prev if u_meas is None else u_meas
        if u_meas is None and fallback is not None:
            filt = fallback if filt is None else np.where(filt != 0.0, filt, fallback)
        if filt is not None:
            # fc = 0 for a batch member (or a joint) means no filter there, not a frozen one
            on = filt != 0.0
            self.acc_f = np.where(on, self.acc_f + filt * (acc - self.acc_f), acc)
            self.u_f = np.where(on, self.u_f + filt * (u_prev - self.u_f), u_prev)
            return x2, self.acc_f, self.u_f
        # the filter's state follows the estimates while it is off (bumpless switch-on)
        self.acc_f = np.broadcast_to(acc, np.shape(self.acc_f)).copy()
        self.u_f = np.broadcast_to(u_prev, np.shape(self.u_f)).copy()
        return x2, acc, u_prev

    def advance(self, t: float, q: np.ndarray, u_store: np.ndarray) -> None:
        """Shift the delay line after a step."""
        self.t_2 = self.t
        self.t = t
        self.q_2 = self.q_1
        self.q_1 = q
        self.u_prev = u_store
