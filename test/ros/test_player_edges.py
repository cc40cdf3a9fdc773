"""
The player on degenerate bags: no playable topic, and ``loop`` on a bag with no span.

Before: a bag whose only topic had a type this install cannot import ended in
an ``IndexError`` traceback, and ``loop`` on a one-message bag published as
fast as it could (3 846 msg/s at 102 % CPU).  Now the first is one line and
exit code 2 (the ``player`` executable, its own process); a loop pass lasts
the recorded span plus one mean interval (a bag without span: one second of
log time), measured on wall time and CPU time in process (a private Context).
"""

import subprocess
import sys
import threading
import time

import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('rosbags')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402, I100
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from tdectl_ros.ros.player_node import PlayerNode  # noqa: E402

T0 = 1_700_000_000 * 10**9


def _bag(path, times_ms, *, msgtype='std_msgs/msg/Float64MultiArray'):
    import numpy as np
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    ts = get_typestore(Stores.ROS2_JAZZY)
    if msgtype not in ts.types:
        ts.register(get_types_from_msg('float64 x', msgtype))
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection('/data', msgtype, typestore=ts)
        for k, t in enumerate(times_ms):
            if msgtype == 'std_msgs/msg/Float64MultiArray':
                MA = ts.types[msgtype]
                Layout = ts.types['std_msgs/msg/MultiArrayLayout']
                raw = ts.serialize_cdr(MA(layout=Layout(dim=[], data_offset=0),
                                          data=np.array([float(k)])), msgtype)
            else:
                raw = ts.serialize_cdr(ts.types[msgtype](x=float(k)), msgtype)
            w.write(conn, T0 + int(t * 1e6), raw)
    return path


def test_a_bag_with_no_playable_topic_is_one_line_and_exit_2(tmp_path):
    bag = _bag(tmp_path / 'bag', [0.0, 1.0, 2.0], msgtype='nosuch_pkg/msg/Thing')
    out = subprocess.run([sys.executable, '-m', 'tdectl_ros.ros.player_node', '--ros-args',
                          '-p', f'player.bag:={bag}'], capture_output=True, text=True,
                         timeout=60, cwd=tmp_path)
    assert out.returncode == 2, out.stderr[-2000:]
    lines = [ln for ln in out.stderr.splitlines() if 'not playing' not in ln]
    assert len(lines) == 1 and 'Traceback' not in out.stderr, out.stderr
    assert lines[0].startswith('player: error: bag: ')
    assert 'none of its topics can be played' in lines[0]
    assert '/data nosuch_pkg/msg/Thing' in lines[0]


def _loop(ctx, bag, seconds, rate=1.0):
    """Play ``bag`` with loop for ``seconds`` of wall time; return (arrivals, CPU s of play)."""
    node = PlayerNode(context=ctx, parameter_overrides=[
        Parameter('player.bag', value=str(bag)), Parameter('player.loop', value=True),
        Parameter('player.rate', value=rate), Parameter('player.publish_clock', value=False)])
    peer = rclpy.create_node('listener', context=ctx)
    got = []
    peer.create_subscription(Float64MultiArray, '/data', lambda m: got.append(time.monotonic()),
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(peer)
    pub = node.player._pubs['/data']
    deadline = time.monotonic() + 60.0
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.01)
    stop = threading.Event()
    cpu = []

    def play():
        start = time.thread_time()
        node.play(stop.is_set)
        cpu.append(time.thread_time() - start)

    thread = threading.Thread(target=play)
    thread.start()
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
    stop.set()
    thread.join(timeout=30.0)
    ex.spin_once(timeout_sec=0.05)
    ex.shutdown()
    peer.destroy_node()
    node.destroy_node()
    return got, cpu[0]


def test_loop_on_a_one_message_bag_keeps_a_period(ctx, tmp_path):
    got, cpu = _loop(ctx, _bag(tmp_path / 'one', [0.0]), 2.5)
    # one pass per second of log time: t = 0, 1, 2 s (not thousands per second)
    assert 2 <= len(got) <= 4, len(got)
    gaps = [b - a for a, b in zip(got, got[1:])]
    assert all(0.8 < g < 1.3 for g in gaps), gaps
    assert cpu < 0.5, cpu
    print(f'one-message bag, loop: {len(got) / 2.5:.2f} msg/s, {cpu:.3f} s CPU in 2.5 s')


def test_loop_keeps_the_recorded_rhythm_across_the_wrap(ctx, tmp_path):
    # 5 messages 50 ms apart: a pass is 250 ms (the span, 200 ms, plus one interval)
    got, _ = _loop(ctx, _bag(tmp_path / 'five', [0.0, 50.0, 100.0, 150.0, 200.0]), 1.3)
    gaps = [b - a for a, b in zip(got, got[1:])]
    assert len(got) >= 15, len(got)
    assert all(0.02 < g < 0.09 for g in gaps), gaps     # 50 ms each, the wrap included
