"""Describe the machine a benchmark or a generated document was run on."""

import os
import platform

import numpy as np

__all__ = ['cpu_model', 'describe']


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
