"""
Fixtures of every test: each test on its own ROS domain.

``.ci/run`` exports a ``ROS_DOMAIN_ID`` per run (and the node tests derive one
from the process id otherwise); every test then gets the next domain id after
it, in 1..100, so a node or a process that outlives its test (a slow shutdown,
a child still exiting) cannot publish into the next test's topics.  The
private contexts and the subprocesses of a test both read the variable.
"""

import itertools
import os

import pytest

_BASE = int(os.environ.get('ROS_DOMAIN_ID') or os.getpid() % 100 + 1)
_NEXT = itertools.count()


@pytest.fixture(autouse=True)
def _own_ros_domain(monkeypatch):
    """Set ``ROS_DOMAIN_ID`` for this test (autouse: before the test's other fixtures)."""
    domain = (_BASE - 1 + next(_NEXT)) % 100 + 1
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    return domain
