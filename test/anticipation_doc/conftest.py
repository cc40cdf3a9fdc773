"""
Shared fixture of the tests of ``tdectl anticipation``.

``quick_study`` runs the study of :meth:`Settings.quick_settings` once per
test session (L = 1 ms, T = 2.5 s: two cases with four laws and their bounds,
two ablations, three Monte-Carlo draws with their bounds; ~15 s here); the
tests only read it.
"""

import pytest

from tdectl_ros.anticipation_doc import run_study, Settings


@pytest.fixture(scope='session')
def quick_study():
    """Run the quick study once for all the tests of the document."""
    pytest.importorskip('casadi')
    return run_study(Settings.quick_settings())
