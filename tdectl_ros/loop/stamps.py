"""
Law time from jittery stamps: samples taken on a period grid, stamped with noise.

A robot driver samples its joints on a fixed servo period, but the stamps a
normal PC puts on them carry a few hundred microseconds of jitter.  Fed to the
finite differences of Eq. (8)/(9) as they are, a 0.3 ms error on a 1 ms
interval is a 30 % error of the velocity and far more of the acceleration:
the TDE then chatters.  :class:`StampGrid` recovers the grid:

* the mean sample interval is tracked (exponential average of the intervals
  shorter than 1.5 periods between accepted samples, so that a lost sample does
  not read as a slower rate, ``observe``); only when it is within
  ``rate_tolerance`` of the control period ``L`` is the stream taken to be on
  the grid;
* on the grid, a sample's law time is the previous law time plus a whole
  number ``m >= 1`` of periods, ``m = round((raw - phase - previous) / L)``
  (``m = 2`` for a skipped sample), and ``phase`` (the constant offset of the
  stamps from the grid, plus any slow drift of the robot's clock) is tracked
  from the residuals that lie within ``tolerance * L`` of the grid;
* off the grid (a driver at another rate, irregular samples) the law time is
  the raw time minus the phase: the real intervals.

Everything is integer nanoseconds except the phase and the interval average.
"""

from typing import Optional

__all__ = ['StampGrid']


class StampGrid:
    """
    Map sample times to law times on the control-period grid.

    Parameters
    ----------
    period_ns : int
        Control period ``L``, ns.
    tolerance : float
        Residuals within ``tolerance * L`` of the grid update the phase;
        0 disables the grid (law time = raw time).
    rate_tolerance : float
        Relative deviation of the mean sample interval from ``L`` up to
        which the stream counts as sampled on the grid.
    smoothing : float
        Weight of a new residual in the phase average (after the first
        ``1 / smoothing`` samples, which are plainly averaged).
    rate_smoothing : float
        The same for the mean interval (slow: with 0.3 ms of jitter on 1 ms
        intervals a fast average would wander out of ``rate_tolerance``).  The
        stream starts on the grid (a driver normally samples at the control
        rate); from 20 intervals on it leaves the grid when their average is
        more than twice ``rate_tolerance`` from ``L``, and comes back within
        ``rate_tolerance``.

    """

    def __init__(self, period_ns: int, tolerance: float, *, rate_tolerance: float = 0.05,
                 smoothing: float = 0.05, rate_smoothing: float = 0.005):
        self.period_ns = int(period_ns)
        self.tolerance = float(tolerance)
        self.rate_tolerance = float(rate_tolerance)
        self.smoothing = float(smoothing)
        self.rate_smoothing = float(rate_smoothing)
        self.reset()

    def reset(self) -> None:
        """Forget the grid (a new activation or time base)."""
        self.law_ns: Optional[int] = None
        self.phase = 0.0
        self._phase_n = 0
        self.interval: Optional[float] = None
        self._interval_n = 0
        self._last_seen: Optional[int] = None
        # A driver normally samples at the control rate: start on the grid and leave
        # it once the measured rate says otherwise.
        self._on_grid = self.tolerance > 0.0

    @property
    def on_grid(self) -> bool:
        """Whether the stream is taken to be sampled on the period grid."""
        return self._on_grid

    def observe(self, time_ns: int) -> None:
        """Take in the time of an accepted sample (for the mean interval)."""
        last = self._last_seen
        self._last_seen = time_ns
        if last is None:
            return
        d = time_ns - last
        # Only intervals of about one period count: a lost sample (about two), a gap
        # or a restart says nothing about the rate.  A stream slower than 2/3 of the
        # rate never counts and so is never taken to be on the grid.
        if not 0 < d < 1.5 * self.period_ns:
            return
        self._interval_n += 1
        w = max(1.0 / self._interval_n, self.rate_smoothing)
        self.interval = float(d) if self.interval is None else self.interval + w * (
            d - self.interval)
        # Hysteresis: enter the grid within rate_tolerance, leave it beyond twice that,
        # so that the noise of the average cannot flip the mode sample by sample.
        off = abs(self.interval - self.period_ns) / self.period_ns
        if self.tolerance <= 0.0 or self._interval_n < 20:
            return
        if self._on_grid:
            self._on_grid = off <= 2.0 * self.rate_tolerance
        else:
            self._on_grid = off <= self.rate_tolerance

    def law_time(self, raw_ns: int) -> int:
        """
        Return the law time (ns) of a sample at ``raw_ns`` since the anchor.

        Call once per stepped sample, in increasing order.
        """
        if self.law_ns is None:
            self.law_ns = raw_ns
            return raw_ns
        period = self.period_ns
        dev = raw_ns - self.phase - self.law_ns
        if self.on_grid:
            m = max(1, int(round(dev / period)))
            new = self.law_ns + m * period
            residual = raw_ns - new
            if abs(residual - self.phase) <= self.tolerance * period:
                self._phase_n += 1
                w = max(1.0 / self._phase_n, self.smoothing)
                self.phase += w * (residual - self.phase)
        else:
            new = int(round(raw_ns - self.phase))
        self.law_ns = new
        return new
