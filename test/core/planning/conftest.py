"""Fixtures of the planning tests."""

from anticipation_loop import CONFIG, Loop
import pytest

from tdectl_ros.core import load_config


@pytest.fixture
def paper_cfg():
    """Return ``config/anticipating.yaml``."""
    return load_config(CONFIG)


@pytest.fixture
def make_loop():
    """Return the :class:`Loop` class."""
    return Loop
