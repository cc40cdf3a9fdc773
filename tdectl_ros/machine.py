"""Describe the machine a benchmark or a generated document was run on."""

from dataclasses import dataclass, field
import math
import os
import platform

import numpy as np

__all__ = ['RunInfo', 'cpu_model', 'describe']


def cpu_model() -> str:
    """Return the CPU model name (``/proc/cpuinfo``; the platform's processor elsewhere)."""
    cpu = platform.processor() or 'unknown CPU'
    try:
        with open('/proc/cpuinfo') as fh:
            cpu = next((ln.split(':', 1)[1].strip() for ln in fh
                        if ln.startswith('model name')), cpu)
    except OSError:
        pass
    return cpu


def describe() -> str:
    """Return CPU model, core count, Python and numpy versions and the load average."""
    return (f'machine: {cpu_model()}, {os.cpu_count()} cores, Python '
            f'{platform.python_version()}, numpy {np.__version__}, load average '
            f'{os.getloadavg()[0]:.2f}')


@dataclass(frozen=True)
class RunInfo:
    """
    How a generated document's study was run: the command, its time, the machine.

    The documents' own records (``reproduce``, ``anticipation_doc``) extend it
    with what they measure besides.
    """

    command: str = ''
    wall_time: float = math.nan
    figures: bool = True
    load: float = math.nan                  # 1-minute load average at the start
    machine: str = field(default_factory=platform.machine)
    cpu: str = field(default_factory=cpu_model)
    cpu_count: int = field(default_factory=lambda: os.cpu_count() or 0)
    python: str = field(default_factory=platform.python_version)
    numpy: str = np.__version__
    system: str = field(default_factory=lambda: f'{platform.system()} {platform.release()}')
