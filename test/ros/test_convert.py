"""Tests of tdectl_ros.ros.convert on plain sequences (no ROS needed)."""

import array
import importlib.util
import math

import numpy as np
import pytest

from tdectl_ros.ros.convert import ConversionError
from tdectl_ros.ros.convert import joint_state_to_arrays
from tdectl_ros.ros.convert import JointMap

OMNI_NAMES = ['waist', 'shoulder', 'elbow', 'yaw', 'pitch', 'roll']


def test_shuffled_order_maps_by_name():
    jmap = JointMap(names=('a', 'b', 'c'))
    sample = joint_state_to_arrays(
        ['c', 'a', 'b'], [3.0, 1.0, 2.0], [30.0, 10.0, 20.0], [0.3, 0.1, 0.2], jmap)
    np.testing.assert_array_equal(sample.q, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(sample.qd, [10.0, 20.0, 30.0])
    np.testing.assert_array_equal(sample.effort, [0.1, 0.2, 0.3])
    assert sample.q.shape == (3,)


def test_omni_extra_joints_are_ignored():
    # Omni driver publishes 6 joints, position only; the paper uses waist and elbow.
    jmap = JointMap(names=('waist', 'elbow'))
    positions = array.array('d', [0.1, 0.2, 0.3, float('nan'), 0.5, 0.6])
    sample = joint_state_to_arrays(OMNI_NAMES, positions, array.array('d'), [], jmap)
    np.testing.assert_array_equal(sample.q, [0.1, 0.3])
    # A NaN in an unconfigured joint (yaw) does not matter.
    assert sample.qd is None
    assert sample.effort is None


def test_nan_velocity_of_selected_joint_gives_none():
    jmap = JointMap(names=('waist', 'elbow'))
    vel = [0.0, 1.0, float('nan'), 0.0, 0.0, 0.0]
    sample = joint_state_to_arrays(OMNI_NAMES, [0.0] * 6, vel, [], jmap)
    assert sample.qd is None


def test_nan_velocity_of_ignored_joint_keeps_velocity():
    jmap = JointMap(names=('waist', 'elbow'))
    vel = [1.0, float('nan'), 3.0, float('nan'), 0.0, 0.0]
    sample = joint_state_to_arrays(OMNI_NAMES, [0.0] * 6, vel, [], jmap)
    np.testing.assert_array_equal(sample.qd, [1.0, 3.0])


def test_empty_velocity_and_effort_give_none():
    jmap = JointMap(names=('a',))
    sample = joint_state_to_arrays(['a'], [0.5], [], array.array('d'), jmap)
    assert sample.qd is None
    assert sample.effort is None
    np.testing.assert_array_equal(sample.q, [0.5])


def test_missing_joint_lists_missing_and_present_names():
    jmap = JointMap(names=('waist', 'elbow', 'wrist'))
    with pytest.raises(ConversionError, match=r"\['wrist'\] missing.*'waist', 'shoulder'"):
        joint_state_to_arrays(OMNI_NAMES, [0.0] * 6, [], [], jmap)


def test_configured_joint_repeated_in_message_is_rejected():
    jmap = JointMap(names=('a',))
    with pytest.raises(ConversionError, match=r"\['a'\] appear more than once"):
        joint_state_to_arrays(['a', 'b', 'a'], [0.0, 0.0, 0.0], [], [], jmap)


@pytest.mark.parametrize(('positions', 'velocities', 'efforts', 'match'), [
    ([0.0, 0.0], [], [], r'JointState\.position: expected 3 values .*got 2'),
    ([0.0] * 4, [], [], r'JointState\.position: expected 3 values .*got 4'),
    ([0.0] * 3, [0.0], [], r'JointState\.velocity: expected 0 or 3 values .*got 1'),
    ([0.0] * 3, [], [0.0] * 5, r'JointState\.effort: expected 0 or 3 values .*got 5'),
])
def test_wrong_lengths(positions, velocities, efforts, match):
    jmap = JointMap(names=('a', 'c'))
    with pytest.raises(ConversionError, match=match):
        joint_state_to_arrays(['a', 'b', 'c'], positions, velocities, efforts, jmap)


@pytest.mark.parametrize('bad', [float('nan'), float('inf'), -float('inf')])
def test_non_finite_position_names_the_joint(bad):
    jmap = JointMap(names=('waist', 'elbow'))
    positions = [0.0, 0.0, bad, 0.0, 0.0, 0.0]
    with pytest.raises(ConversionError, match=r"non-finite value for joint\(s\) \{'elbow'"):
        joint_state_to_arrays(OMNI_NAMES, positions, [], [], jmap)


def test_sign_offset_scale_applied_to_each_field():
    # Joint a: sign -1, offset 0.5 rad, degrees on the wire, mN m on the wire.
    # q   = -1 * 90 deg * (pi/180) + 0.5 = 0.5 - pi/2
    # qd  = -1 * 180 deg/s * (pi/180)    = -pi
    # tau = -1 * 200 mN m / 1000         = -0.2 N m
    # Joint b: identity.
    jmap = JointMap(names=('a', 'b'), signs=(-1.0, 1.0), offsets=(0.5, 0.0),
                    position_scale=(math.pi / 180.0, 1.0), effort_scale=(1000.0, 1.0))
    sample = joint_state_to_arrays(
        ['b', 'a'], [2.0, 90.0], [3.0, 180.0], [4.0, 200.0], jmap)
    np.testing.assert_allclose(sample.q, [0.5 - math.pi / 2.0, 2.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(sample.qd, [-math.pi, 3.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(sample.effort, [-0.2, 4.0], rtol=0, atol=1e-15)


def test_round_trips():
    jmap = JointMap(names=('a', 'b', 'c'), signs=(-1.0, 1.0, -1.0), offsets=(0.3, -1.2, 0.0),
                    position_scale=(0.01, 2.0, 1.0), effort_scale=(1000.0, 0.5, 1.0))
    q = np.array([0.4, -2.5, 1.0])
    np.testing.assert_allclose(
        jmap.positions_to_controller(jmap.positions_to_message(q)), q, rtol=1e-12)
    tau = np.array([0.2, -0.35, 0.1])
    wire = jmap.efforts_to_message(tau)
    # Command side: sign * effort_scale * tau.
    np.testing.assert_allclose(wire, [-200.0, -0.175, -0.1], rtol=1e-12)
    np.testing.assert_allclose(jmap.efforts_to_controller(wire), tau, rtol=1e-12)
    # The message path agrees with the JointMap methods.
    q_msg = jmap.positions_to_message(q)
    sample = joint_state_to_arrays(['a', 'b', 'c'], q_msg, [], wire, jmap)
    np.testing.assert_allclose(sample.q, q, rtol=1e-12)
    np.testing.assert_allclose(sample.effort, tau, rtol=1e-12)


def test_index_is_cached_per_name_tuple():
    jmap = JointMap(names=('waist', 'elbow'))
    first = jmap.index_in(OMNI_NAMES)
    assert jmap.index_in(list(OMNI_NAMES)) is first
    np.testing.assert_array_equal(first, [0, 2])
    reordered = jmap.index_in(['elbow', 'waist'])
    assert reordered is not first
    np.testing.assert_array_equal(reordered, [1, 0])
    # The new order replaced the cache entry, and results stay correct.
    sample = joint_state_to_arrays(['elbow', 'waist'], [5.0, 6.0], [], [], jmap)
    np.testing.assert_array_equal(sample.q, [6.0, 5.0])


def test_jointmap_defaults_and_equality():
    jmap = JointMap(names=['a', 'b'])
    assert jmap.names == ('a', 'b')
    assert jmap.signs == (1.0, 1.0)
    assert jmap.offsets == (0.0, 0.0)
    assert jmap.position_scale == (1.0, 1.0)
    assert jmap.effort_scale == (1.0, 1.0)
    jmap.index_in(['b', 'a'])  # the cache must not change identity
    assert jmap == JointMap(names=('a', 'b'), signs=[1, 1])
    assert hash(jmap) == hash(JointMap(names=('a', 'b')))
    with pytest.raises(AttributeError):
        jmap.names = ('c',)


@pytest.mark.parametrize(('kwargs', 'match'), [
    ({'names': ()}, r'JointMap\.names: expected at least one'),
    ({'names': 'waist'}, r'JointMap\.names: expected a tuple'),
    ({'names': ('a', '')}, r'JointMap\.names\[1\]: expected a non-empty string'),
    ({'names': ('a', 3)}, r'JointMap\.names\[1\]: expected a non-empty string'),
    ({'names': ('a', 'b', 'a')}, r"JointMap\.names: expected unique.*\['a'\]"),
    ({'names': ('a', 'b'), 'signs': (1.0,)}, r'JointMap\.signs: expected 2 values'),
    ({'names': ('a',), 'signs': (0.5,)}, r'JointMap\.signs\[0\]: expected \+1\.0 or -1\.0'),
    ({'names': ('a',), 'signs': (float('nan'),)}, r'JointMap\.signs\[0\]'),
    ({'names': ('a',), 'offsets': (0.0, 1.0)}, r'JointMap\.offsets: expected 1 values'),
    ({'names': ('a',), 'offsets': (float('inf'),)}, r'JointMap\.offsets\[0\]: expected a finite'),
    ({'names': ('a',), 'offsets': ('x',)}, r'JointMap\.offsets: expected a sequence'),
    ({'names': ('a',), 'position_scale': (0.0,)},
     r'JointMap\.position_scale\[0\]: expected a finite value > 0'),
    ({'names': ('a',), 'position_scale': (float('nan'),)}, r'JointMap\.position_scale\[0\]'),
    ({'names': ('a', 'b'), 'effort_scale': (1.0, -1000.0)},
     r'JointMap\.effort_scale\[1\]: expected a finite value > 0, got -1000\.0'),
    ({'names': ('a',), 'effort_scale': 1000.0}, r'JointMap\.effort_scale: expected a sequence'),
])
def test_invalid_jointmap(kwargs, match):
    with pytest.raises(ConversionError, match=match):
        JointMap(**kwargs)


def test_conversion_error_is_a_value_error():
    assert issubclass(ConversionError, ValueError)


def test_controller_vector_shape_is_checked():
    jmap = JointMap(names=('a', 'b'))
    with pytest.raises(ConversionError, match=r'tau: expected shape \(2,\)'):
        jmap.efforts_to_message([1.0, 2.0, 3.0])


def test_message_helpers_with_ros_messages():
    if importlib.util.find_spec('sensor_msgs') is None:
        pytest.skip('ROS message packages (pip extra "ros") not installed')
    from sensor_msgs.msg import JointState

    from tdectl_ros import wire
    from tdectl_ros.ros.adapters import Float64ArrayAdapter, JointStateEffortAdapter
    from tdectl_ros.ros.convert import from_joint_state_msg

    jmap = JointMap(names=('waist', 'elbow'), signs=(-1.0, 1.0), effort_scale=(1000.0, 1000.0))
    msg = JointState()
    msg.name = list(OMNI_NAMES)
    msg.position = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    sample = from_joint_state_msg(msg, jmap)
    np.testing.assert_allclose(sample.q, [-0.1, 0.3])
    assert sample.qd is None

    # The command messages, through the output adapters the controller publishes with.
    cmd, info = Float64ArrayAdapter(jmap.names, jmap).message(np.array([0.2, -0.1]))
    assert info is None
    assert list(cmd.data) == pytest.approx([-200.0, -100.0])
    # a flat vector: one dimension of all the joints, labelled with the wire's command label
    assert [(d.size, d.stride) for d in cmd.layout.dim] == [(2, 2)]
    assert wire.parse_command_label(cmd.layout.dim[0].label) == (0, 0)
    plain = Float64ArrayAdapter(['a', 'b'])
    assert list(plain.message([1.5, 2.5])[0].data) == [1.5, 2.5]
    with pytest.raises(ConversionError, match='finite'):
        plain.message([0.0, float('nan')])
    with pytest.raises(ConversionError, match='expected 2 finite efforts'):
        plain.message([[0.0, 1.0]])

    js, info = JointStateEffortAdapter(jmap.names, jmap).message([0.2, -0.1],
                                                                 answer_ns=12_000_000_034)
    assert info is None
    assert js.header.stamp.sec == 12 and js.header.stamp.nanosec == 34
    assert list(js.name) == ['waist', 'elbow']
    assert list(js.effort) == pytest.approx([-200.0, -100.0])
    assert len(js.position) == 0 and len(js.velocity) == 0
    with pytest.raises(ConversionError, match='expected 1 finite efforts'):
        JointStateEffortAdapter(['waist']).message([0.2, -0.1])
