"""
Fixtures of every test: each test on its own ROS domain, Fast DDS over UDP only.

``.ci/run`` exports a ``ROS_DOMAIN_ID`` per run (and the node tests derive one
from the process id otherwise); every test then gets the next domain id after
it, in 1..100, so a node or a process that outlives its test (a slow shutdown,
a child still exiting) cannot publish into the next test's topics.  The
private contexts and the subprocesses of a test both read the variable.

Fast DDS runs over UDP on the loopback interface only, without shared memory:
``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT`` and the package's profile
``tdectl_ros/ros/fastdds_loopback_udp.xml`` (``tdectl dds-profile --loopback-udp``).
With ``LOCALHOST``, rmw_fastrtps of Jazzy adds a shared-memory transport (and a UDP
one bound to every interface) whatever ``FASTDDS_BUILTIN_TRANSPORTS`` says; this
suite used to set ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` under ``LOCALHOST`` and so
ran on shared memory all along (``test/ros/test_discovery_profile.py`` shows both).
With shared memory, a reader in a stopped or killed process on the same host can
hold a writer's buffers, and a killed process leaves its segments and ports in
/dev/shm for a later participant of the same domain (eProsima/Fast-DDS issues
2811, 5053, 5469): full runs of this suite, whose tests kill processes and reuse
the 100 domain ids, showed 0-6 simulator ticks during a 0.5 s SIGSTOP of the
controller instead of ~500.  (The real-time test that lost half its samples with a
busy core had another cause: the compiled kernels loaded while its loop ran,
core.backend.BackgroundCompile.)
The tests are about the nodes, not that transport; README ("Safety") says what it
means for a deployment.  A test that needs other interfaces (the network
namespaces of test_safety_e2e) sets its own environment.
"""

import itertools
import os

import pytest

from tdectl_ros.ros.discovery import ENV, LOOPBACK_UDP

_BASE = int(os.environ.get('ROS_DOMAIN_ID') or os.getpid() % 100 + 1)
_NEXT = itertools.count()


@pytest.fixture(autouse=True)
def _own_ros_domain(monkeypatch):
    """Set ``ROS_DOMAIN_ID`` and the transport (autouse: before the test's other fixtures)."""
    domain = (_BASE - 1 + next(_NEXT)) % 100 + 1
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SYSTEM_DEFAULT')
    monkeypatch.setenv(ENV, str(LOOPBACK_UDP))
    monkeypatch.delenv('FASTDDS_DEFAULT_PROFILES_FILE', raising=False)
    monkeypatch.delenv('FASTDDS_BUILTIN_TRANSPORTS', raising=False)
    return domain
