"""
Warnings of a flood that cost microseconds: count first, log at most once per interval.

rclpy's ``throttle_duration_sec`` decides after the Python side has found
the caller's frame and read its source line (``inspect.getframeinfo``, to key
the call site): a fraction of a millisecond a call even when nothing is
printed, so a node that warns once per refused message at 1-2 kHz spends its
period logging (``bench/bench_flood.py`` measures both).  :class:`RareLog` decides in Python with
one clock read and a dictionary lookup, builds the text only when it logs,
and says how many it left out.
"""

import time
from typing import Any, Callable, Dict, Optional, Tuple, Union

__all__ = ['RareLog']

Text = Union[str, Callable[[], str]]


class RareLog:
    """
    Log each kind of message at most once per ``interval`` seconds (steady clock).

    ``logger`` is an rclpy logger (anything with ``warning``, ``error`` and
    ``info`` taking a string).  ``text`` may be a callable, called only when
    the message is logged.  A message logged after others of its kind were
    left out ends with how many.
    """

    def __init__(self, logger: Any, interval: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._logger = logger
        self._interval = float(interval)
        self._clock = clock
        self._seen: Dict[str, Tuple[float, int]] = {}   # kind -> (time logged, left out)

    # Each severity calls the logger from its own line: rclpy keys a logging call by its
    # call site and refuses a second severity from one site.
    def warning(self, kind: str, text: Text) -> bool:
        """Log ``text`` as a warning unless ``kind`` was logged within the interval."""
        message = self._due(kind, text)
        if message is not None:
            self._logger.warning(message)
        return message is not None

    def error(self, kind: str, text: Text) -> bool:
        """Log ``text`` as an error unless ``kind`` was logged within the interval."""
        message = self._due(kind, text)
        if message is not None:
            self._logger.error(message)
        return message is not None

    def info(self, kind: str, text: Text) -> bool:
        """Log ``text`` as information unless ``kind`` was logged within the interval."""
        message = self._due(kind, text)
        if message is not None:
            self._logger.info(message)
        return message is not None

    def _due(self, kind: str, text: Text) -> Optional[str]:
        """Return the message to log now, or ``None`` (counted) within the interval."""
        now = self._clock()
        seen = self._seen.get(kind)
        if seen is not None and now - seen[0] < self._interval:
            self._seen[kind] = (seen[0], seen[1] + 1)
            return None
        message = text() if callable(text) else text
        if seen is not None and seen[1]:
            message += f' ({seen[1]} more like it in the last {now - seen[0]:.1f} s)'
        self._seen[kind] = (now, 0)
        return message
