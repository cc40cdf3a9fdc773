"""Shared fixtures of the tuning tests: the shipped two-link configurations."""

from pathlib import Path

import pytest

from tdectl_ros.core import load_config

CONFIG_DIR = Path(__file__).resolve().parents[2] / 'config'


@pytest.fixture
def recommended():
    """Load ``config/recommended.yaml`` (L = 1 ms)."""
    return load_config(CONFIG_DIR / 'recommended.yaml')


@pytest.fixture
def paper_1ms():
    """Load paper case 1 at recommended.yaml's L = 1 ms (its plant, task, limits, gains)."""
    return load_config(CONFIG_DIR / 'paper_case1.yaml', {'control_period': 0.001})
