"""
Shared fixtures of the reproduction tests.

``quick_study`` runs the main batches of ``tdectl reproduce --quick``
(L = 1 ms, T = 2 s: 4 batches of 2000 steps, a few seconds) once per test
session; the tests only read it.
"""

import pytest

from tdectl_ros.reproduce import run_study, Settings


@pytest.fixture(scope='session')
def quick_study():
    """Run the quick study once for all reproduction tests."""
    return run_study(Settings.quick_settings())
