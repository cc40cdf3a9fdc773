"""
Memory budgets: refuse a run up front when it would not fit, saying what it would need.

The offline tools keep every step of a run in memory (``tdectl simulate``
and its CSV, the study and tuning batches, the bound's optimisation problem,
the demo's bag when it is analysed).  A duration of ``1e6`` s at ``L = 1 ms``
is ``1e9`` steps: hundreds of GB, which the kernel's OOM killer would end
after minutes of swapping.  :func:`check_memory` compares an estimate with
what this process can still get, the smaller of the memory the system has
available (``MemAvailable`` of ``/proc/meminfo``) and the room left under an
address-space limit (``RLIMIT_AS``), and raises a one-line
:class:`~tdectl_ros.core.errors.ConfigError` with both numbers.

The per-step figures are measured upper estimates (``tdectl simulate``:
~330 bytes per step for the two-link arm, 20 doubles per joint and step).
"""

import math
from typing import Optional

from .errors import ConfigError

__all__ = ['available_bytes', 'check_memory', 'format_bytes', 'run_steps',
           'SIM_BYTES_PER_JOINT_STEP']

#: Bytes ``simulate`` keeps per joint and step (positions, velocities, the 13
#: kernel output rows, torques, the reference and its derivatives: ~20 doubles).
SIM_BYTES_PER_JOINT_STEP = 8 * 20
#: What a run may take of the memory available (the rest: the interpreter, copies).
_SHARE = 0.8


def _meminfo_available() -> Optional[int]:
    try:
        with open('/proc/meminfo') as fh:
            for line in fh:
                if line.startswith('MemAvailable:'):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _address_space_left() -> Optional[int]:
    try:
        import resource
    except ImportError:        # pragma: no cover - not POSIX
        return None
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY:
        return None
    used = 0
    try:
        with open('/proc/self/status') as fh:
            for line in fh:
                if line.startswith('VmSize:'):
                    used = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        pass
    return max(0, soft - used)


def available_bytes() -> Optional[int]:
    """Return the bytes this process can still allocate, or None when unknown."""
    known = [v for v in (_meminfo_available(), _address_space_left()) if v is not None]
    return min(known) if known else None


def format_bytes(n: float) -> str:
    """Return ``n`` bytes as ``1.2 GB`` (powers of 1000)."""
    for unit in ('B', 'kB', 'MB', 'GB', 'TB', 'PB'):
        if abs(n) < 1000.0 or unit == 'PB':
            return f'{n:.3g} {unit}' if unit != 'B' else f'{int(n)} B'
        n /= 1000.0
    return f'{n:.3g} PB'   # pragma: no cover


def check_memory(needed: float, what: str, hint: str = '') -> None:
    """
    Raise if ``needed`` bytes do not fit in what this process can still get.

    Parameters
    ----------
    needed : float
        Estimated bytes (may be huge or infinite).
    what : str
        The run, for the message (``--duration 1e+06 s at L = 0.001 s: 1e+09 steps``).
    hint : str
        What to change, appended to the message.

    Raises
    ------
    ConfigError
        ``<what> needs about <needed> of memory, <available> is available; <hint>``.

    """
    avail = available_bytes()
    limit = None if avail is None else avail * _SHARE
    if not math.isfinite(needed) or (limit is not None and needed > limit):
        shown = format_bytes(needed) if math.isfinite(needed) else 'unbounded memory'
        have = 'an unknown amount' if avail is None else format_bytes(avail)
        tail = f'; {hint}' if hint else ''
        raise ConfigError(f'{what} needs about {shown} of memory, {have} is available{tail}')


def run_steps(duration: float, period: float, name: str = 'duration') -> int:
    """
    Return the number of control steps of a run, checking that both times are finite and > 0.

    Raises
    ------
    ConfigError
        For a duration or period that is not a finite number > 0, or a step
        count beyond 2^53 (no finite memory holds it).

    """
    for label, value in ((name, duration), ('control period', period)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ConfigError(f'{label}: expected a finite number of seconds > 0, got {value!r}')
    steps = duration / period
    if steps > 2.0 ** 53:
        raise ConfigError(f'{name}: {duration:g} s at L = {period:g} s is {steps:.3g} steps, '
                          'more than any memory holds')
    return int(round(steps))
