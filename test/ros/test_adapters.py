"""Output adapters and driver presets: frames, sign conventions, name mapping."""

import itertools
import math

import numpy as np
import pytest

from tdectl_ros.core import load_config, load_params_file
from tdectl_ros.core.omni import (joint_to_raw_angles, joint_torque_from_force,
                                  OMNI_COMMON_AXES, raw_to_joint_angles,
                                  raw_torque_from_joint_torque)
from tdectl_ros.ros.adapters import (axes_matrix, base_angles_from_joint_state,
                                     cartesian_force_command, CartesianForceAdapter,
                                     expand_to_base, fake_omni_common_joint_state,
                                     ForceMapping, from_driver_frame,
                                     joint_torque_from_driver_force, to_driver_frame)
from tdectl_ros.ros.convert import ConversionError, joint_state_to_arrays, JointMap

PRESETS = ['omni_common', 'touch_alebarte', 'kinisi', 'saw_phantom']
NAMES6 = ('waist', 'shoulder', 'elbow', 'yaw', 'pitch', 'roll')


def _signed_permutations():
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((-1.0, 1.0), repeat=3):
            a = np.zeros((3, 3))
            a[range(3), perm] = signs
            yield a


@pytest.mark.parametrize('a', list(_signed_permutations()))
def test_axes_round_trip_for_every_signed_permutation(a):
    axes = axes_matrix(a.ravel())
    f = np.array([0.3, -1.2, 2.5])
    np.testing.assert_allclose(from_driver_frame(axes, to_driver_frame(axes, f)), f)


def test_omni_common_axes_match_the_driver_swap():
    # omni_state.cpp: HD_CURRENT_FORCE = (F.x, F.z, -F.y) of the ROS force, so a
    # device-frame force (1, 2, 3) must be sent as ROS (1, -3, 2).
    np.testing.assert_allclose(to_driver_frame(OMNI_COMMON_AXES, [1.0, 2.0, 3.0]),
                               [1.0, -3.0, 2.0])


@pytest.mark.parametrize('bad', [[1.0] * 9, [1.0, 0, 0, 0, 1, 0, 0, 0],
                                 [2.0, 0, 0, 0, 1, 0, 0, 0, 1]])
def test_axes_matrix_rejects_non_permutations(bad):
    with pytest.raises(ConversionError, match='output.axes'):
        axes_matrix(bad)


def _preset(name):
    return load_params_file(f'config/presets/{name}.yaml')


def _mapping(name):
    """Return the force mapping of preset ``name``, built as the nodes build it."""
    return ForceMapping.from_output(load_config(f'config/presets/{name}.yaml').output)


def _jmap(params):
    return JointMap(names=tuple(params['joints']), signs=params['input.signs'],
                    offsets=params['input.offsets'],
                    position_scale=params['input.position_scale'],
                    effort_scale=params['input.effort_scale'])


def _driver_message(name, q_ctrl3):
    """Positions a driver publishes for omni_common angles ``q_ctrl3`` (raw for kinisi/saw)."""
    raw = joint_to_raw_angles(q_ctrl3)
    base = q_ctrl3 if not _preset(name)['output.raw_angles'] else raw
    gimbal = [0.1, -0.2, 0.3]
    values = dict(zip(NAMES6, list(base) + gimbal))
    # shuffled order, one extra joint, NaN velocity
    order = ['roll', 'elbow', 'extra_joint', 'waist', 'pitch', 'shoulder', 'yaw']
    values['extra_joint'] = 9.0
    pos = [values[n] for n in order]
    return order, pos, [math.nan] * len(order), []


@pytest.mark.parametrize('name', PRESETS)
def test_preset_maps_a_recorded_style_message_to_the_controller_vector(name):
    params = _preset(name)
    q_ctrl3 = np.array([0.3, 0.5, -0.4])   # shoulder at the presets' locked 0.5 rad
    names, pos, vel, eff = _driver_message(name, q_ctrl3)
    sample = joint_state_to_arrays(names, pos, vel, eff, _jmap(params))
    np.testing.assert_allclose(sample.q, q_ctrl3[[0, 2]], atol=1e-12)
    assert sample.qd is None      # NaN velocity: estimate it
    assert params['options.velocity_source'] == 'difference'
    cfg = _mapping(name)
    np.testing.assert_allclose(base_angles_from_joint_state(names, pos, cfg), q_ctrl3,
                               atol=1e-12)


def test_omni_common_driver_round_trip_raw_angles_to_controller_and_torque_back():
    # raw device angles -> what omni_state.cpp publishes -> preset JointMap -> q
    raw = np.array([-0.25, 0.5, 0.9])
    published = raw_to_joint_angles(raw)          # waist=-raw0, shoulder=raw1, elbow=raw2-raw1
    np.testing.assert_allclose(published, [0.25, 0.5, 0.4])
    names, pos = fake_omni_common_joint_state(published)
    params = _preset('omni_common')
    q = joint_state_to_arrays(names, pos, [], [], _jmap(params)).q
    np.testing.assert_allclose(q, [0.25, 0.4])
    # torque back: the raw joint torque must do the same virtual work on the raw angles
    tau = np.array([0.02, 0.0, -0.01])
    tau_raw = raw_torque_from_joint_torque(tau)
    dq = np.array([1e-3, -2e-3, 0.5e-3])
    dtheta = joint_to_raw_angles(published + dq) - joint_to_raw_angles(published)
    assert np.dot(tau, dq) == pytest.approx(np.dot(tau_raw, dtheta), abs=1e-15)


@pytest.mark.parametrize('name', PRESETS)
def test_preset_force_path_gives_back_the_clipped_torque(name):
    params = _preset(name)
    cfg = _mapping(name)
    q_base = np.array([0.3, 0.5, -0.4])
    tau = np.array([0.02, -0.015])          # waist, elbow, N m
    cmd = cartesian_force_command(q_base, tau, params['joints'], cfg)
    assert not cmd.limited
    # the simulated driver takes the message back through the same math
    back = joint_torque_from_driver_force(q_base, cmd.force, cfg)
    np.testing.assert_allclose(back, [0.02, 0.0, -0.015], atol=1e-12)
    np.testing.assert_allclose(joint_torque_from_force(q_base, cmd.force_base),
                               expand_to_base(params['joints'], tau), atol=1e-12)


def test_cartesian_adapter_flags_and_bounds_near_a_singularity():
    cfg = ForceMapping(axes=np.eye(3), max_force=1.0)
    q_base = np.array([0.1, 0.3, math.pi / 2 - 1e-5])     # arm stretched
    cmd = cartesian_force_command(q_base, [0.0, 0.0, 0.2], ['waist', 'shoulder', 'elbow'], cfg)
    assert cmd.limited and np.linalg.norm(cmd.force) <= 1.0 + 1e-12


def test_adapter_rejects_bad_names_and_missing_base_angles():
    mapping = ForceMapping(axes=np.eye(3))
    with pytest.raises(ConversionError, match='not an Omni base joint'):
        CartesianForceAdapter(['joint1', 'joint2'], mapping)
    adapter = CartesianForceAdapter(['waist', 'elbow'], mapping)
    with pytest.raises(ConversionError, match='q_base'):
        adapter.message([0.0, 0.0])


def test_messages_are_built_with_the_configured_type_and_frame():
    pytest.importorskip('geometry_msgs.msg')
    adapter = CartesianForceAdapter(['waist', 'elbow'], _mapping('touch_alebarte'))
    msg, cmd = adapter.message([0.01, 0.02], answer_ns=1_000_000_000, q_base=[0.0, 0.5, 0.2])
    assert type(msg) is adapter.msg_type() and msg.header.stamp.sec == 1
    np.testing.assert_allclose([msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z],
                               cmd.force)
    zero = adapter.zero_message(stamp_ns=2_000_000_000)
    assert (zero.wrench.force.x, zero.wrench.force.y, zero.wrench.force.z) == (0.0, 0.0, 0.0)
    vec = CartesianForceAdapter(['waist', 'elbow'], _mapping('kinisi'))
    assert type(vec.message([0.01, 0.0], q_base=[0.0, 0.5, 0.2])[0]) is vec.msg_type()


def test_float64_adapter_labels_the_answered_stamp_and_sequence():
    pytest.importorskip('std_msgs.msg')
    from tdectl_ros import wire
    from tdectl_ros.ros.adapters import Float64ArrayAdapter
    from tdectl_ros.ros.convert import JointMap

    adapter = Float64ArrayAdapter(['j1', 'j2'], JointMap(names=('j1', 'j2'),
                                                         effort_scale=(1000.0, 1.0)))
    msg, info = adapter.message([0.5, -2.0], answer_ns=7_000_000, seq=42)
    assert info is None and list(msg.data) == [500.0, -2.0]   # mN m on joint 1
    assert wire.parse_command_label(msg.layout.dim[0].label) == (7_000_000, 42)
    assert msg.layout.dim[0].size == 2
    with pytest.raises(ConversionError, match='finite efforts'):
        adapter.message([float('nan'), 0.0])


def _cdr_padding(label_len: int) -> list:
    """
    Return the offsets of the CDR padding bytes of a serialized one-dim Float64MultiArray.

    Plain CDR aligns each primitive to its size, counted from the end of the 4-byte
    encapsulation header: the label string (4-byte length, the characters, a NUL)
    is followed by padding to 4 for ``size``; the data's 4-byte length by padding to
    8 for the doubles.
    """
    end = 4 + 8 + label_len + 1                  # the header, the count, the string's length
    pad = -(end - 4) % 4
    data = end + pad + 16                        # size, stride, data_offset, the data's length
    return list(range(end, end + pad)) + list(range(data, data + (-(data - 4) % 8)))


def test_the_serialized_float64_command_is_the_message_rclpy_serializes():
    """
    The command's bytes, written directly, are rmw's serialization of the same message.

    Both ways: rclpy deserializes them to the message, and they equal rclpy's own
    serialization byte for byte except the CDR padding (which rmw leaves
    uninitialised and this writes as zeros).
    """
    pytest.importorskip('std_msgs.msg')
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from tdectl_ros import wire
    from tdectl_ros.ros.adapters import Float64ArrayAdapter, float64_multiarray_cdr

    rng = np.random.default_rng(20261225)
    for k in range(400):
        n = int(rng.integers(0, 8))
        label = wire.command_label(int(rng.integers(0, 2**62)),
                                   int(rng.integers(0, 10 ** int(rng.integers(1, 12)))))
        label = label[:int(rng.integers(0, len(label) + 1))]    # every length mod 4 and 8
        data = rng.normal(scale=10.0 ** int(rng.integers(-3, 4)), size=n)
        raw = float64_multiarray_cdr(label.encode('ascii'), data)
        back = deserialize_message(raw, Float64MultiArray)
        assert [(d.label, d.size, d.stride) for d in back.layout.dim] == [(label, n, n)]
        assert back.layout.data_offset == 0 and list(back.data) == data.tolist()
        msg = Float64MultiArray(data=data.tolist())
        msg.layout.dim = [MultiArrayDimension(label=label, size=n, stride=n)]
        theirs = bytearray(serialize_message(msg))
        assert len(theirs) == len(raw)
        pads = _cdr_padding(len(label))
        assert all(raw[i] == 0 for i in pads)
        for i in pads:
            theirs[i] = 0
        assert bytes(theirs) == raw, (label, n)
    # the adapter's payload: the message it builds, serialized; non-finite refused
    adapter = Float64ArrayAdapter(['j1', 'j2'], JointMap(names=('j1', 'j2'),
                                                         effort_scale=(1000.0, 1.0)))
    raw, info = adapter.payload([0.5, -2.0], answer_ns=7_000_000, seq=42)
    back = deserialize_message(raw, Float64MultiArray)
    assert info is None and list(back.data) == [500.0, -2.0]
    assert wire.parse_command_label(back.layout.dim[0].label) == (7_000_000, 42)
    with pytest.raises(ConversionError, match='finite efforts'):
        adapter.payload([0.0, float('inf')])
    with pytest.raises(ConversionError, match='2 finite efforts'):
        adapter.payload([0.0, 1.0, 2.0])


def test_the_last_clip_before_the_wire_is_the_numpy_clip_and_never_leaves_the_limits():
    """``clip_to_limits`` (the node's last clip, floats) equals the numpy path it replaced."""
    from tdectl_ros.core.saturation import TorqueLimits
    from tdectl_ros.ros.adapters import clip_to_limits

    rng = np.random.default_rng(7)
    specials = np.array([np.nan, np.inf, -np.inf, 1e308, -1e308, 0.0, -0.0, 5e-324])
    for k in range(2000):
        n = int(rng.integers(1, 7))
        lo = -rng.uniform(0.1, 50.0, n)
        hi = rng.uniform(0.1, 50.0, n)
        limits = TorqueLimits(tuple(lo), tuple(hi))
        safe = limits.safe_torque()
        u = rng.normal(scale=10.0 ** rng.integers(-2, 4), size=n)
        mask = rng.random(n) < 0.3
        u[mask] = rng.choice(specials, size=int(mask.sum()))
        out = clip_to_limits(u, limits.lower, limits.upper, safe)
        assert all(type(x) is float for x in out)
        expected = limits.clip(np.where(np.isfinite(u), u, safe))
        assert out == expected.tolist()
        assert all(a <= x <= b for x, a, b in zip(out, lo, hi))
        assert clip_to_limits(list(u), limits.lower, limits.upper, safe) == out
        # a vector of the wrong length (not expected from the loop) is the safe torque whole
        assert clip_to_limits(np.append(u, 1.0), limits.lower, limits.upper, safe) \
            == safe.tolist()
