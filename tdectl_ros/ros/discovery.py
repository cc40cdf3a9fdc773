"""
The DDS discovery profile of tdectl_ros's executables.

Fast DDS announces a new participant 5 times 100 ms apart, then every 3 s, and a
participant that learns of a newer one does not answer at once: two processes
whose bursts miss each other meet at the next periodic announcement.  Measured
(``bench/bench_startup.py``, docs/benchmarks.md): ``sim_robot`` + ``controller``
launched together got their first command 1.0-2.4 s after launch in most
launches and 4.7 s in one; a controller started beside a running ``sim_robot``
waited for the simulator's next announcement (2.2 s).  :data:`PROFILE` announces
for 3 s after start and every second after that.  :func:`use_discovery_profile`
points Fast DDS at it before the process's first participant exists, unless the
deployment chose:

- ``FASTRTPS_DEFAULT_PROFILES_FILE`` or ``FASTDDS_DEFAULT_PROFILES_FILE`` is set,
  or a ``DEFAULT_FASTRTPS_PROFILES.xml`` is in the working directory (Fast DDS
  reads that one by itself);
- ``RMW_IMPLEMENTATION`` names another middleware;
- ``TDECTL_DDS_PROFILE=none`` (or ``0``, ``off``) asks for Fast DDS's defaults.

:data:`LOOPBACK_UDP` is a second profile, not used unless named: one host, UDP on
the loopback interface only, no shared memory.  With
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, rmw_fastrtps of Jazzy adds a
shared-memory and a UDP transport bound to every interface to whatever the
profile or ``FASTDDS_BUILTIN_TRANSPORTS`` says (measured: Fast DDS's segments
mapped and sockets on 0.0.0.0 with ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``); with
``SYSTEM_DEFAULT`` and this profile, none mapped and every socket on 127.0.0.1.
The test suite runs on it (``test/conftest.py``).

Only the standard library is used; nothing here imports ROS.
"""

import os
from pathlib import Path
from typing import Mapping, MutableMapping, Optional

__all__ = ['ENV', 'LOOPBACK_UDP', 'PROFILE', 'chosen_profile', 'use_discovery_profile']

PROFILE = Path(__file__).resolve().parent / 'fastdds_discovery.xml'
LOOPBACK_UDP = Path(__file__).resolve().parent / 'fastdds_loopback_udp.xml'
#: The variable Fast DDS 2.x (ROS 2 Jazzy) reads its XML profiles from.
ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
_OWN = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def chosen_profile(environ: Mapping[str, str], cwd: Optional[Path] = None) -> Optional[str]:
    """
    Return why the deployment's own choice stands (a phrase for the log), or None.

    None: nothing was chosen, :data:`PROFILE` applies.
    """
    for name in _OWN:
        if environ.get(name):
            return f'{name} is set'
    rmw = environ.get('RMW_IMPLEMENTATION', '')
    if rmw and not rmw.startswith('rmw_fastrtps'):
        return f'RMW_IMPLEMENTATION is {rmw}'
    if environ.get('TDECTL_DDS_PROFILE', '').strip().lower() in ('none', '0', 'off'):
        return 'TDECTL_DDS_PROFILE asks for none'
    if ((cwd or Path.cwd()) / 'DEFAULT_FASTRTPS_PROFILES.xml').is_file():
        return 'DEFAULT_FASTRTPS_PROFILES.xml is in the working directory'
    return None


def use_discovery_profile(environ: Optional[MutableMapping[str, str]] = None) -> Optional[str]:
    """
    Point Fast DDS at :data:`PROFILE` unless the deployment chose; return the path set or None.

    Call before the process makes its first ROS node: Fast DDS reads its
    profiles once, when the first participant is created.
    """
    env = os.environ if environ is None else environ
    if chosen_profile(env) is not None or not PROFILE.is_file():
        return None
    env[ENV] = str(PROFILE)
    return str(PROFILE)
