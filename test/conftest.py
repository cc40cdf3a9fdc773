"""
Fixtures of every test: each test on its own ROS domain, Fast DDS over UDP only.

``.ci/run`` exports a ``ROS_DOMAIN_ID`` per run (and the node tests derive one
from the process id otherwise); every test then gets the next domain id after
it, in 1..100, so a node or a process that outlives its test (a slow shutdown,
a child still exiting) cannot publish into the next test's topics.  The
private contexts and the subprocesses of a test both read the variable.

Fast DDS runs over UDP only (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``). With its
default shared-memory transport, a reader in a stopped or killed process on the
same host can hold a writer's buffers, and the writes then wait (up to Fast
DDS's 100 ms ``max_blocking_time`` each). Full runs of this suite, whose tests
kill processes and leave their segments in /dev/shm, showed it: 0-6 simulator
ticks during a 0.5 s SIGSTOP of the controller instead of ~500. The tests are
about the nodes, not that transport; README ("Safety") says what it means for a
deployment.
"""

import itertools
import os

import pytest

_BASE = int(os.environ.get('ROS_DOMAIN_ID') or os.getpid() % 100 + 1)
_NEXT = itertools.count()


@pytest.fixture(autouse=True)
def _own_ros_domain(monkeypatch):
    """Set ``ROS_DOMAIN_ID`` and the transport (autouse: before the test's other fixtures)."""
    domain = (_BASE - 1 + next(_NEXT)) % 100 + 1
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')
    return domain
