"""Describe the machine a benchmark runs on (printed at the top of every result)."""

from tdectl_ros.machine import describe

__all__ = ['describe']
