"""
The recorder as a separate process: SIGINT/SIGTERM close the bag, SIGKILL loses little.

The recorder runs as ``python -m tdectl_ros.ros.recorder_node --ros-args -p ...``
in the same ROS domain as the test, which publishes ``Float64MultiArray``
messages carrying their sequence number at 1 kHz (reliable, depth 1000).
Waits are polls of an observable condition (subscription matched, messages
acknowledged, messages readable in the file) bounded by wall-clock time.
"""

import os
import signal
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('rosbags')
pytest.importorskip('mcap')

from rclpy.duration import Duration  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from tdectl_ros.analysis.bag import read_bag, recover_bag  # noqa: E402
from tdectl_ros.bagio import scan_mcap  # noqa: E402

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))

TOPIC = '/effort_controller/commands'
FLUSH_PERIOD = 0.1    # s, recorder parameter
RATE = 1000.0         # Hz


def _poll(predicate, timeout: float) -> bool:
    """Poll ``predicate()`` every 10 ms until it holds or ``timeout`` s passed (no spinning)."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)                # the pace of the poll, not a wait for anything
    return True


def _mcap_count(bag) -> int:
    files = list(bag.glob('*.mcap'))
    return sum(1 for f in files for _ in scan_mcap(f))


@pytest.fixture
def talker():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('signal_talker', context=ctx)
    pub = node.create_publisher(Float64MultiArray, TOPIC,
                                QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    yield node, pub, ex
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    ctx.destroy()   # the DDS participant too, not at garbage collection


def _start_recorder(tmp_path):
    cmd = [sys.executable, '-m', 'tdectl_ros.ros.recorder_node', '--ros-args',
           '-p', f'recorder.output_dir:={tmp_path}', '-p', 'recorder.bag_name:=run',
           '-p', f'recorder.topics:=[{TOPIC}]', '-p', 'recorder.discovery_period:=0.05',
           '-p', f'recorder.flush_period:={FLUSH_PERIOD}']
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _publish(node, pub, ex, n: int, spin_until, wait) -> None:
    """Publish messages 0..n-1 at RATE from a timer (``n / RATE`` s, plus ``wait`` s)."""
    sent = [0]

    def tick():
        if sent[0] < n:
            msg = Float64MultiArray()
            msg.data = [float(sent[0])]
            pub.publish(msg)
            sent[0] += 1

    timer = node.create_timer(1.0 / RATE, tick)
    assert spin_until(ex, lambda: sent[0] == n, timeout=wait + n / RATE)
    node.destroy_timer(timer)


def _values(bag):
    return [float(v) for v in read_bag(bag, require=(TOPIC,)).commands.data[:, 0]]


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_leaves_complete_bag(talker, tmp_path, sig, spin_until, wait_bounds):
    node, pub, ex = talker
    proc = _start_recorder(tmp_path)
    try:
        # the recorder process just started: its subscription is its first entity
        assert spin_until(ex, lambda: pub.get_subscription_count() == 1,
                          timeout=wait_bounds.first), 'no recorder'
        n = 1000
        _publish(node, pub, ex, n, spin_until, wait_bounds.wait)
        assert pub.wait_for_all_acked(Duration(seconds=wait_bounds.wait))
        bag = tmp_path / 'run'
        # Everything delivered is in the file once a flush has passed.
        assert _poll(lambda: _mcap_count(bag) == n, wait_bounds.wait)
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=wait_bounds.wait)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out
    assert 'Traceback' not in out, out
    assert (bag / 'metadata.yaml').is_file()
    assert _values(bag) == [float(k) for k in range(n)]       # rosbags reads it: complete


def test_sigkill_loses_at_most_the_last_flush_period(talker, tmp_path, spin_until,
                                                     wait_bounds):
    node, pub, ex = talker
    proc = _start_recorder(tmp_path)
    try:
        assert spin_until(ex, lambda: pub.get_subscription_count() == 1,
                          timeout=wait_bounds.first), 'no recorder'
        n = 3000
        _publish(node, pub, ex, n, spin_until, wait_bounds.wait)
        proc.send_signal(signal.SIGKILL)      # right after the last message
        proc.communicate(timeout=wait_bounds.wait)
    finally:
        if proc.poll() is None:
            proc.kill()
    bag = tmp_path / 'run'
    assert not (bag / 'metadata.yaml').exists()
    # Lost at most: one flush period of messages, plus what was still queued
    # or in flight at the kill (allowance 0.3 s at this loaded machine's lag).
    bound = n - int(RATE * (FLUSH_PERIOD + 0.3))
    survived = _mcap_count(bag)
    assert survived >= bound, (survived, bound)
    new, count = recover_bag(bag)
    assert count == survived
    values = _values(new)
    assert values == [float(k) for k in range(count)]         # a gap-free prefix
    print(f'SIGKILL after {n} messages: {count} recovered ({n - count} lost)')
