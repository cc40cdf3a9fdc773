"""
In-process tests of the recorder node: round trip at 1 kHz, parameters, QoS matching.

Every test uses a private rclpy Context and spins a SingleThreadedExecutor in
waits bounded by wall-clock time (``spin_until``, ``spin_for`` of the conftest).
"""

import os

import numpy as np
import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('rosbags')
pytest.importorskip('mcap_ros2')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from tdectl_ros.ros.recorder_node import RecorderError, RecorderNode  # noqa: E402
from tdectl_ros.ros.recorder_node import unique_bag_path  # noqa: E402


def mcap_file(bag):
    """Return the single ``.mcap`` file of a bag directory."""
    files = sorted(bag.glob('*.mcap'))
    assert len(files) == 1, files
    return files[0]


N_MSG = 3000          # 3 s at 1 kHz
JOINTS = ['joint1', 'joint2']


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)
    ctx.destroy()   # the DDS participant too, not at garbage collection


def _joint_state(k: int) -> JointState:
    msg = JointState()
    msg.header.stamp.sec = k // 1000
    msg.header.stamp.nanosec = (k % 1000) * 1_000_000
    msg.name = JOINTS
    msg.position = [1e-3 * k, -2e-3 * k]
    msg.velocity = [0.5 * k, 0.25]
    msg.effort = [float(k), -float(k)]
    return msg


def _command(k: int) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.data = [float(k), 2.0 * k, 0.5 * k]
    return msg


def _recorder(context, tmp_path, **params):
    overrides = [rclpy.parameter.Parameter(f'recorder.{k}', value=v) for k, v in {
        'topics': ['/joint_states', '/effort_controller/commands'],
        'output_dir': str(tmp_path), 'bag_name': 'run', 'discovery_period': 0.05,
        **params}.items()]
    return RecorderNode(context=context, parameter_overrides=overrides)


def test_round_trip_1khz_no_drops(context, tmp_path, spin_until):
    pub_node = rclpy.create_node('talker', context=context)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    js_pub = pub_node.create_publisher(JointState, '/joint_states', qos)
    cmd_pub = pub_node.create_publisher(Float64MultiArray, '/effort_controller/commands', qos)
    rec = _recorder(context, tmp_path)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(pub_node)
    ex.add_node(rec)
    # Discovery: the recorder subscribes once it sees both publishers, and the
    # publishers see the subscription (so nothing published is lost to matching).
    assert spin_until(ex, lambda: len(rec.subscribed) == 2 and
                      js_pub.get_subscription_count() == 1 and
                      cmd_pub.get_subscription_count() == 1)
    sent = [0]

    def tick():
        k = sent[0]
        if k < N_MSG:
            js_pub.publish(_joint_state(k))
            cmd_pub.publish(_command(k))
            sent[0] += 1

    pub_node.create_timer(0.001, tick)
    assert spin_until(ex, lambda: sent[0] == N_MSG)
    assert spin_until(ex, lambda: min(rec.counts.values()) == N_MSG), rec.counts
    path = rec.close()
    assert rec.close() == path            # idempotent
    ex.shutdown()
    rec.destroy_node()
    pub_node.destroy_node()

    # 1) the independent mcap + mcap_ros2 readers
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    got = {'/joint_states': [], '/effort_controller/commands': []}
    with mcap_file(path).open('rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(log_time_order=False):
            got[channel.topic].append(msg)
    assert [len(v) for v in got.values()] == [N_MSG, N_MSG]
    # every chunk carries a CRC-32 (mcap's reader validates them when asked)
    from tdectl_ros.bagio import McapScan
    scan = McapScan(mcap_file(path))
    assert sum(1 for _ in scan) == 2 * N_MSG
    assert scan.report.chunks > 1 and scan.report.chunks_with_crc == scan.report.chunks
    with mcap_file(path).open('rb') as fh:
        assert sum(1 for _ in make_reader(fh, validate_crcs=True).iter_messages()) == 2 * N_MSG
    for k, msg in enumerate(got['/joint_states']):
        ref = _joint_state(k)
        assert list(msg.name) == JOINTS
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == \
            (ref.header.stamp.sec, ref.header.stamp.nanosec)
        assert list(msg.position) == list(ref.position)
        assert list(msg.velocity) == list(ref.velocity)
        assert list(msg.effort) == list(ref.effort)
    for k, msg in enumerate(got['/effort_controller/commands']):
        assert list(msg.data) == [float(k), 2.0 * k, 0.5 * k]

    # 2) rosbags (metadata counts, typestore) and the analysis reader built on it
    from rosbags.rosbag2 import Reader
    from tdectl_ros.analysis.bag import read_bag, typestore
    with Reader(path) as reader:
        assert {t: i.msgcount for t, i in reader.topics.items()} == {
            '/joint_states': N_MSG, '/effort_controller/commands': N_MSG}
        log_times = [t for _, t, _ in reader.messages()]
        first = next(reader.messages())
        msg = typestore().deserialize_cdr(first[2], first[0].msgtype)
        assert list(msg.position) == [0.0, 0.0]
    assert np.all(np.diff(log_times) >= 0)
    bag = read_bag(path, require=())
    k = np.arange(N_MSG)
    np.testing.assert_array_equal(bag.joint_states.position,
                                  np.stack([1e-3 * k, -2e-3 * k], axis=1))
    np.testing.assert_allclose(bag.joint_states.stamp, k * 1e-3, rtol=0.0, atol=1e-12)
    np.testing.assert_array_equal(bag.commands.data, np.stack([k, 2.0 * k, 0.5 * k], axis=1))


def test_best_effort_publisher_is_matched(context, tmp_path, spin_until, spin_for):
    pub_node = rclpy.create_node('talker', context=context)
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    pub = pub_node.create_publisher(JointState, '/joint_states', qos)
    rec = _recorder(context, tmp_path, topics=['/joint_states'])
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(pub_node)
    ex.add_node(rec)
    assert spin_until(ex, lambda: pub.get_subscription_count() == 1)
    sub_qos = rec._subs['/joint_states'].qos_profile
    assert sub_qos.reliability == ReliabilityPolicy.BEST_EFFORT
    for k in range(20):
        pub.publish(_joint_state(k))
        spin_for(ex, 0.01)                  # paced: one message per 10 ms
    assert spin_until(ex, lambda: rec.counts['/joint_states'] >= 15)
    rec.close()
    ex.shutdown()


def test_topic_appearing_later_is_recorded(context, tmp_path, spin_until, spin_for):
    rec = _recorder(context, tmp_path, topics=['/late'])
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(rec)
    spin_for(ex, 0.1)                       # two discovery periods: nothing to subscribe to
    assert rec.subscribed == []
    pub_node = rclpy.create_node('late_talker', context=context)
    ex.add_node(pub_node)
    pub = pub_node.create_publisher(Float64MultiArray, 'late', 10)
    assert spin_until(ex, lambda: pub.get_subscription_count() == 1)
    pub.publish(_command(7))
    assert spin_until(ex, lambda: rec.counts.get('/late') == 1)
    path = rec.close()
    from tdectl_ros.analysis.bag import read_bag
    assert read_bag(path, require=()).topics['/late'].count == 1
    ex.shutdown()


def test_existing_bag_name_is_refused(context, tmp_path):
    (tmp_path / 'run').mkdir()
    with pytest.raises(RecorderError, match='exists already'):
        _recorder(context, tmp_path)


def test_timestamped_names_get_a_suffix(tmp_path):
    first = unique_bag_path(tmp_path, now=0.0)
    assert first.name.startswith('tdectl_') and len(first.name) == len('tdectl_YYYYmmdd_HHMMSS')
    first.mkdir()
    second = unique_bag_path(tmp_path, now=0.0)
    assert second.name == first.name + '_1'
    with pytest.raises(RecorderError, match='plain directory name'):
        unique_bag_path(tmp_path, '../x')
