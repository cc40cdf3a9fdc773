"""
The DDS discovery profile of the executables (tdectl_ros/ros/discovery.py).

The deployment's own choice always stands (an XML named by either environment
variable, another middleware, ``TDECTL_DDS_PROFILE=none``, the working
directory's default file); otherwise the shipped profile is named before rclpy
starts, in the executables' own process; the shipped XML holds the settings its
comment states and Fast DDS takes it (a process that loads it makes a node,
where a broken copy of it is reported); ``tdectl dds-profile`` prints its path.
"""

import os
from pathlib import Path
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from tdectl_ros.ros.discovery import chosen_profile, ENV, LOOPBACK_UDP, PROFILE
from tdectl_ros.ros.discovery import use_discovery_profile

NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


@pytest.mark.parametrize('environ, reason', [
    ({'FASTRTPS_DEFAULT_PROFILES_FILE': '/etc/mine.xml'}, 'FASTRTPS_DEFAULT_PROFILES_FILE is set'),
    ({'FASTDDS_DEFAULT_PROFILES_FILE': '/etc/mine.xml'}, 'FASTDDS_DEFAULT_PROFILES_FILE is set'),
    ({'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}, 'RMW_IMPLEMENTATION is rmw_cyclonedds_cpp'),
    ({'TDECTL_DDS_PROFILE': 'none'}, 'TDECTL_DDS_PROFILE asks for none'),
    ({'TDECTL_DDS_PROFILE': 'OFF'}, 'TDECTL_DDS_PROFILE asks for none'),
])
def test_the_deployments_own_choice_stands(environ, reason, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert chosen_profile(environ) == reason
    env = dict(environ)
    assert use_discovery_profile(env) is None
    assert env == environ                      # nothing written over or added


def test_a_default_profile_file_in_the_working_directory_stands(tmp_path):
    (tmp_path / 'DEFAULT_FASTRTPS_PROFILES.xml').write_text('<profiles/>')
    assert chosen_profile({}, cwd=tmp_path) == \
        'DEFAULT_FASTRTPS_PROFILES.xml is in the working directory'


def test_otherwise_the_shipped_profile_is_named(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for env in ({}, {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}, {'TDECTL_DDS_PROFILE': ''}):
        assert chosen_profile(env) is None
        assert use_discovery_profile(env) == str(PROFILE)
        assert env[ENV] == str(PROFILE)


def test_the_shipped_profile_says_what_its_comment_says():
    participant = ET.parse(PROFILE).getroot().find('f:participant', NS)
    assert participant is not None and participant.get('is_default_profile') == 'true'
    disc = participant.find('f:rtps/f:builtin/f:discovery_config', NS)
    initial = disc.find('f:initialAnnouncements', NS)
    assert initial.find('f:count', NS).text == '30'
    period = initial.find('f:period', NS)
    assert (period.find('f:sec', NS).text, period.find('f:nanosec', NS).text) == \
        ('0', '100000000')
    assert disc.find('f:leaseAnnouncement/f:sec', NS).text == '1'


_LOAD = """
import rclpy
from rclpy.context import Context
from std_msgs.msg import Bool
ctx = Context()
rclpy.init(context=ctx)
node = rclpy.create_node('profile_probe', context=ctx)
node.create_publisher(Bool, 'profile_probe', 1).publish(Bool(data=True))
node.destroy_node()
rclpy.shutdown(context=ctx)
ctx.destroy()
print('made a node')
"""


def test_fast_dds_takes_the_profile(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != 'FASTDDS_DEFAULT_PROFILES_FILE'}
    run = subprocess.run([sys.executable, '-c', _LOAD], env=dict(env, **{ENV: str(PROFILE)}),
                         cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert 'made a node' in run.stdout
    assert 'error' not in run.stderr.lower(), run.stderr
    # a broken copy is reported on stderr (what the check above would have seen)
    bad = tmp_path / 'bad.xml'
    bad.write_text(PROFILE.read_text().replace('<count>30</count>', '<count>thirty</count>'))
    run = subprocess.run([sys.executable, '-c', _LOAD], env=dict(env, **{ENV: str(bad)}),
                         cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert 'error' in (run.stderr + run.stdout).lower(), (run.stdout, run.stderr)


_EXE = """
import os, sys
import rclpy
from tdectl_ros.ros import spin
seen = []
def init(*a, **k):
    seen.append(os.environ.get(sys.argv[1]))
    raise SystemExit(0 if seen[0] == sys.argv[2] else 3)
rclpy.init = init
spin.run_node([], executable='x', table=None, summary='', factory=lambda: None,
              run=lambda node: None, errors=(), node_name='x')
"""


@pytest.mark.parametrize('own', [False, True], ids=['none chosen', 'the deployments own'])
def test_an_executable_names_it_before_rclpy_starts(tmp_path, own):
    env = {k: v for k, v in os.environ.items() if k not in (ENV, 'TDECTL_DDS_PROFILE')}
    if own:
        env[ENV] = '/etc/mine.xml'
    expect = '/etc/mine.xml' if own else str(PROFILE)
    run = subprocess.run([sys.executable, '-c', _EXE, ENV, expect], env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, (run.returncode, run.stderr)


def test_tdectl_prints_the_profiles_path(tmp_path):
    exe = Path(sys.executable).parent / 'tdectl'
    env = {k: v for k, v in os.environ.items() if k not in (ENV, 'TDECTL_DDS_PROFILE')}
    run = subprocess.run([str(exe), 'dds-profile'], capture_output=True, text=True, env=env,
                         cwd=tmp_path, timeout=60)
    assert run.returncode == 0 and run.stdout.strip() == str(PROFILE) and not run.stderr
    run = subprocess.run([str(exe), 'dds-profile'], capture_output=True, text=True,
                         env=dict(env, **{ENV: '/etc/mine.xml'}), cwd=tmp_path, timeout=60)
    assert run.returncode == 0 and 'FASTRTPS_DEFAULT_PROFILES_FILE is set' in run.stderr


_TRANSPORTS = """
import json, os, socket, struct, sys, time
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Int64
me = int(sys.argv[1])
ctx = Context()
rclpy.init(context=ctx)
node = rclpy.create_node(f'transport_probe_{me}', context=ctx)
got = []        # the other process's messages
node.create_subscription(Int64, 'transport_probe',
                         lambda m: got.append(m.data) if m.data != me else None, 10)
pub = node.create_publisher(Int64, 'transport_probe', 10)
ex = SingleThreadedExecutor(context=ctx)
ex.add_node(node)
end = time.monotonic() + float(sys.argv[2])
heard = None     # when 5 had come: go on publishing 1 s for the other process
while time.monotonic() < end and (heard is None or time.monotonic() < heard + 1.0):
    pub.publish(Int64(data=me))
    ex.spin_once(timeout_sec=0.05)
    if heard is None and len(got) >= 5:
        heard = time.monotonic()
inodes = set()
for fd in os.listdir('/proc/self/fd'):
    try:
        target = os.readlink(f'/proc/self/fd/{fd}')
    except OSError:
        continue        # the listing's own descriptor, closed by now
    if target.startswith('socket:['):
        inodes.add(target[8:-1])
addrs = set()
for table in ('/proc/net/udp', '/proc/net/udp6'):
    with open(table) as f:
        for line in list(f)[1:]:
            cols = line.split()
            if cols[9] in inodes:
                hexaddr = cols[1].split(':')[0]
                addrs.add(socket.inet_ntoa(struct.pack('<I', int(hexaddr, 16)))
                          if len(hexaddr) == 8 else 'ipv6')
with open('/proc/self/maps') as f:
    shm = sum('/dev/shm/fast' in line for line in f)     # Fast DDS's segments
print(json.dumps({'shm': shm, 'addrs': sorted(addrs), 'got': len(got)}), flush=True)
os._exit(0)         # what was to be seen is out: no shutdown to wait for
"""


def _transports(tmp_path, domain, count=2, **env_vars):
    """Return what processes on ``env_vars`` map, bind and receive (``count`` at once)."""
    import json
    env = {k: v for k, v in os.environ.items()
           if k not in ('FASTDDS_BUILTIN_TRANSPORTS', 'FASTDDS_DEFAULT_PROFILES_FILE', ENV,
                        'TDECTL_DDS_PROFILE')}
    env.update(env_vars, ROS_DOMAIN_ID=str(domain))
    window = '20' if count > 1 else '1'      # alone: nothing to wait for
    procs = [subprocess.Popen([sys.executable, '-c', _TRANSPORTS, str(i), window], env=env,
                              cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for i in range(count)]
    outs = []
    for p in procs:
        try:
            outs.append(p.communicate(timeout=120))
        except subprocess.TimeoutExpired:
            for q in procs:
                q.kill()
            raise AssertionError(f'a probe on {env_vars} gave no answer in 120 s')
    assert all(p.returncode == 0 for p in procs), (env_vars, [err for _, err in outs])
    return [json.loads(out.splitlines()[-1]) for out, _ in outs]


@pytest.mark.skipif(not Path('/proc/self/maps').is_file(), reason='needs /proc')
def test_the_suites_transport_is_loopback_udp_and_localhost_is_not(tmp_path, _own_ros_domain):
    # What the suite runs on (test/conftest.py): no shared memory, every socket on
    # 127.0.0.1, and two processes reach each other.
    for probe in _transports(tmp_path, _own_ros_domain,
                             ROS_AUTOMATIC_DISCOVERY_RANGE='SYSTEM_DEFAULT',
                             **{ENV: str(LOOPBACK_UDP)}):
        assert probe['shm'] == 0 and probe['addrs'] == ['127.0.0.1'] and probe['got'] >= 5, probe
    # Why not LOCALHOST: rmw_fastrtps adds shared memory (and sockets on every
    # interface) whatever FASTDDS_BUILTIN_TRANSPORTS says (one process is enough).
    for probe in _transports(tmp_path, _own_ros_domain, count=1,
                             ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                             FASTDDS_BUILTIN_TRANSPORTS='UDPv4'):
        assert probe['shm'] > 0, probe
    # SUBNET with the variable and the executables' discovery profile: UDP only (what
    # the network-namespace test of test_safety_e2e runs on)
    for probe in _transports(tmp_path, _own_ros_domain, ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET',
                             FASTDDS_BUILTIN_TRANSPORTS='UDPv4', **{ENV: str(PROFILE)}):
        assert probe['shm'] == 0 and probe['got'] >= 5, probe
