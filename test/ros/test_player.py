"""
Tests of the player: schedule (filter, remap, offset, rate), wall timing, ``/clock``.

The timing test is about wall time, so it measures it: the bag has irregular
intervals (1 ms, 5 ms and 2 ms runs); at rate 1.0 the interval between two
publications may differ from the recorded one by less than 2 ms at the 95th
percentile (publish side) on this loaded 2-core machine; the subscriber,
which adds the executor's latency, gets 4 ms.  Measured values are printed.
"""

import os
import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('rosbags')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from tdectl_ros.ros.player_node import parse_remaps, Player, PlayerError  # noqa: E402
from tdectl_ros.ros.player_node import PlayerNode  # noqa: E402

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))

T0 = 1_700_000_000 * 10**9   # ns, an epoch-like log time


def _intervals_ms():
    return [1.0] * 500 + [5.0] * 100 + [2.0] * 250


def _write_bag(path, *, clock: bool = False):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    ts = get_typestore(Stores.ROS2_JAZZY)
    MA = ts.types['std_msgs/msg/Float64MultiArray']
    Layout = ts.types['std_msgs/msg/MultiArrayLayout']
    CLK = ts.types['rosgraph_msgs/msg/Clock']
    Time = ts.types['builtin_interfaces/msg/Time']
    times = T0 + np.round(np.concatenate([[0.0], np.cumsum(_intervals_ms())]) * 1e6).astype(
        np.int64)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        data = w.add_connection('/data', 'std_msgs/msg/Float64MultiArray', typestore=ts)
        other = w.add_connection('/other', 'std_msgs/msg/Float64MultiArray', typestore=ts)
        clk = w.add_connection('/clock', 'rosgraph_msgs/msg/Clock', typestore=ts) \
            if clock else None
        for k, t in enumerate(times):
            raw = ts.serialize_cdr(MA(layout=Layout(dim=[], data_offset=0),
                                      data=np.array([float(k)])),
                                   'std_msgs/msg/Float64MultiArray')
            if clk is not None:   # sim time 1000 s + k ms
                w.write(clk, int(t), ts.serialize_cdr(CLK(clock=Time(sec=1000 + k // 1000,
                        nanosec=(k % 1000) * 10**6)), 'rosgraph_msgs/msg/Clock'))
            w.write(data, int(t), raw)
            if k % 100 == 0:
                w.write(other, int(t), raw)
    return times


@pytest.fixture
def node():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    n = rclpy.create_node('player_test', context=ctx)
    yield n
    n.destroy_node()
    rclpy.try_shutdown(context=ctx)
    ctx.destroy()   # the DDS participant too, not at garbage collection


def test_schedule_filter_remap_offset_rate(node, tmp_path):
    times = _write_bag(tmp_path / 'bag')
    p = Player(node, tmp_path / 'bag', topics=['/data'], remap={'/data': '/replayed'},
               start_offset=0.1, rate=2.0, publish_clock=False)
    assert p.topics == {'/data': '/replayed'}
    sched = p.schedule()
    # 0.1 s offset at 1 ms spacing skips messages 0..99; rate 2 halves the offsets.
    kept = times[times >= T0 + 100_000_000]
    assert len(sched) == kept.size
    np.testing.assert_allclose([s for s, _ in sched], (kept - kept[0]) * 1e-9 / 2.0)
    assert {topic for _, topic in sched} == {'/replayed'}


def test_bad_parameters(node, tmp_path):
    _write_bag(tmp_path / 'bag')
    with pytest.raises(PlayerError, match='rate'):
        Player(node, tmp_path / 'bag', rate=0.0)
    with pytest.raises(PlayerError, match='no metadata.yaml'):
        Player(node, tmp_path)
    with pytest.raises(PlayerError, match='no messages'):
        Player(node, tmp_path / 'bag', start_offset=100.0)
    with pytest.raises(PlayerError, match='from:=to'):
        parse_remaps(['nope'])
    assert parse_remaps(['a:=/b']) == {'/a': '/b'}


def test_player_node_parameters(tmp_path):
    _write_bag(tmp_path / 'bag')
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        pn = PlayerNode(context=ctx, parameter_overrides=[
            rclpy.parameter.Parameter('player.bag', value=str(tmp_path / 'bag')),
            rclpy.parameter.Parameter('player.topics', value=['/other']),
            rclpy.parameter.Parameter('player.remap', value=['/other:=/x'])])
        assert pn.get_name() == 'player'
        assert pn.player.topics == {'/other': '/x'}
        assert pn.player.message_count == 9
        pn.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        ctx.destroy()   # the DDS participant too, not at garbage collection


def _replay(node, bag, spin_until, **kwargs):
    """Play ``bag`` in a thread while a listener spins here; return (player, rx)."""
    rx = {'/data': [], '/clock': []}
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(Float64MultiArray, '/data',
                             lambda m: rx['/data'].append((time.monotonic(), m.data[0])), qos)
    node.create_subscription(Clock, '/clock', lambda m: rx['/clock'].append(
        m.clock.sec * 10**9 + m.clock.nanosec), qos)
    player = Player(node, bag, log_times=True, topics=['/data'], **kwargs)
    ex = SingleThreadedExecutor(context=node.context)
    ex.add_node(node)
    # Every publisher of the player (its /data, a recorded or its own /clock) is
    # matched with the listener before the first message goes out.
    pubs = [*player._pubs.values(), *([player._clock_pub] if player._clock_pub else [])]
    assert spin_until(ex, lambda: node.count_publishers('/data') > 0 and
                      all(p.get_subscription_count() > 0 for p in pubs))
    thread = threading.Thread(target=player.play)
    thread.start()
    n = sum(1 for _, topic in player.schedule() if topic == '/data')
    # /clock: one per message played when the player makes it, else the recorded ones
    n_clock = (player.message_count if player._clock_pub is not None else
               sum(1 for _, topic in player.schedule() if topic == '/clock'))
    spin_until(ex, lambda: len(rx['/data']) >= n and len(rx['/clock']) >= n_clock)
    spin_until(ex, lambda: not thread.is_alive())
    ex.shutdown()
    return player, rx


def test_timing_rate_1_and_clock_follows_log_time(node, tmp_path, spin_until):
    times = _write_bag(tmp_path / 'bag')
    player, rx = _replay(node, tmp_path / 'bag', spin_until)
    want = np.diff(times) * 1e-9
    pub_t = np.array([p[0] for p in player.published if p[2] == '/data'])
    assert pub_t.size == times.size
    err_pub = np.abs(np.diff(pub_t) - want) * 1e3
    rx_t = np.array([t for t, _ in rx['/data']])
    assert [v for _, v in rx['/data']] == [float(k) for k in range(times.size)]
    err_rx = np.abs(np.diff(rx_t) - want) * 1e3
    total = (pub_t[-1] - pub_t[0]) / (want.sum())
    print(f'\nplayer timing, {times.size} messages over {want.sum():.3f} s: publish '
          f'|interval error| p50 {np.percentile(err_pub, 50):.3f} ms, p95 '
          f'{np.percentile(err_pub, 95):.3f} ms, max {err_pub.max():.3f} ms; subscriber p50 '
          f'{np.percentile(err_rx, 50):.3f} ms, p95 {np.percentile(err_rx, 95):.3f} ms, '
          f'max {err_rx.max():.3f} ms; duration ratio {total:.5f}')
    assert np.percentile(err_pub, 95) < 2.0
    assert np.percentile(err_rx, 95) < 4.0
    assert abs(total - 1.0) < 0.01      # no drift: due times are absolute, not cumulative
    # /clock: the log time of each message, published just before it.
    assert rx['/clock'] == [int(t) for t in times]


def test_recorded_clock_is_replayed_as_recorded(node, tmp_path, spin_until):
    times = _write_bag(tmp_path / 'bag', clock=True)
    player, rx = _replay(node, tmp_path / 'bag', spin_until, rate=4.0)
    assert player._clock_pub is None
    k = np.arange(times.size)
    assert rx['/clock'] == [int(10**12 + v * 10**6) for v in k]
    pub_t = np.array([p[0] for p in player.published if p[2] == '/data'])
    assert (pub_t[-1] - pub_t[0]) == pytest.approx((times[-1] - times[0]) * 1e-9 / 4.0,
                                                   abs=0.05)
