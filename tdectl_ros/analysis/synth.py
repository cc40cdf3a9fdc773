"""
Write a rosbag2 MCAP bag from an offline simulation, as the nodes would record it.

Used by the tests and the benchmarks: the result of
:func:`tdectl_ros.core.simulate` becomes the topics of a closed loop
(``/joint_states``, ``/effort_controller/commands``, ``/tde_controller/state``
and ``/clock``), each message stamped and logged at the simulation time of its
control step (``log time = t0_ns + round(t_k * 1e9)``).

Serialising a million messages one by one is slow, so each topic's first
message is serialised by the rosbags typestore and the others are that byte
template with the stamp and the float64 payload overwritten (the layouts are
located by :mod:`tdectl_ros.analysis._cdr`).  A test decodes the result with
the typestore and with the independent ``mcap_ros2`` decoder.
"""

from pathlib import Path
from typing import Dict, Optional, Sequence, Union

import numpy as np

from . import _cdr
from .bag import CLOCK_TOPIC, COMMAND_TOPIC, JOINT_STATE_TOPIC, STATE_TOPIC, typestore
from ..bagio import BagWriter
from ..wire import joint_label, signal_label, STATE_SIGNALS

__all__ = ['state_matrix', 'write_sim_bag']


def state_matrix(result, t0: float = 0.0) -> np.ndarray:
    """
    Return the ``~/state`` rows of a single-run :class:`SimResult`.

    Shape ``(K, len(STATE_SIGNALS), n)``; row order as in
    :data:`tdectl_ros.wire.STATE_SIGNALS`; row ``stamp`` is
    ``t0 + t_k``, s.
    """
    K, n = result.q.shape
    source = dict(result.diagnostics)
    source.update(stamp=np.repeat(t0 + result.t[:, None], n, axis=1), q=result.q,
                  tau_cmd=result.tau_cmd, u=result.u,
                  saturated=result.saturated.astype(np.float64))
    out = np.full((K, len(STATE_SIGNALS), n), np.nan)
    for i, name in enumerate(STATE_SIGNALS):
        if name in source:
            out[:, i, :] = source[name]
    return out


def _stamp_bytes(t_ns: np.ndarray) -> np.ndarray:
    sec = (t_ns // 1_000_000_000).astype('<i4')
    nsec = (t_ns % 1_000_000_000).astype('<u4')
    return np.concatenate([sec.view(np.uint8).reshape(-1, 4),
                           nsec.view(np.uint8).reshape(-1, 4)], axis=1)


def _fill(template: bytes, K: int, blocks: Dict[int, np.ndarray]) -> np.ndarray:
    """Tile ``template`` ``K`` times and write ``blocks`` {byte offset: (K, m) array}."""
    mat = np.tile(np.frombuffer(template, dtype=np.uint8), (K, 1))
    for off, values in blocks.items():
        raw = np.ascontiguousarray(values)
        if raw.dtype != np.uint8:
            raw = np.ascontiguousarray(raw.astype('<f8')).view(np.uint8).reshape(K, -1)
        mat[:, off:off + raw.shape[1]] = raw
    return mat


def write_sim_bag(result, path: Union[str, Path], *, t0_ns: int = 0,
                  topics: Optional[Sequence[str]] = None,
                  limits_metadata: bool = True, chunk_crcs: bool = True) -> Path:
    """
    Write ``result`` (a single-run SimResult) as a new rosbag2 MCAP bag at ``path``.

    Parameters
    ----------
    result:
        A :class:`tdectl_ros.core.SimResult` with ``(K, n)`` arrays.
    path:
        The bag directory to create; it must not exist.
    t0_ns:
        Added to every stamp and log time, ns.
    topics:
        The subset of the four topics to write (default all).
    limits_metadata:
        Store the torque limits in the bag's ``custom_data``.
    chunk_crcs:
        Store each chunk's CRC-32, as the recorder does (``False``: zero, "no
        CRC", as rosbags' writer wrote them).

    """
    if result.q.ndim != 2:
        raise ValueError(f'write_sim_bag: expected a single-run result with q of shape (K, n), '
                         f'got {result.q.shape}')
    ts = typestore()
    K, n = result.q.shape
    joints = list(result.joints)
    t_ns = t0_ns + np.round(np.asarray(result.t) * 1e9).astype(np.int64)
    stamps = _stamp_bytes(t_ns)
    wanted = set(topics) if topics is not None else {
        JOINT_STATE_TOPIC, COMMAND_TOPIC, STATE_TOPIC, CLOCK_TOPIC}

    Time = ts.types['builtin_interfaces/msg/Time']
    Header = ts.types['std_msgs/msg/Header']
    JointState = ts.types['sensor_msgs/msg/JointState']
    MultiArray = ts.types['std_msgs/msg/Float64MultiArray']
    Layout = ts.types['std_msgs/msg/MultiArrayLayout']
    Dim = ts.types['std_msgs/msg/MultiArrayDimension']
    Clock = ts.types['rosgraph_msgs/msg/Clock']
    zeros = np.zeros(n)
    S = len(STATE_SIGNALS)

    mats = {}
    if JOINT_STATE_TOPIC in wanted:
        raw = bytes(ts.serialize_cdr(JointState(
            header=Header(stamp=Time(sec=0, nanosec=0), frame_id=''), name=joints,
            position=zeros, velocity=zeros, effort=zeros), 'sensor_msgs/msg/JointState'))
        tpl = _cdr.parse_joint_state(raw)
        mats[JOINT_STATE_TOPIC] = ('sensor_msgs/msg/JointState', _fill(raw, K, {
            4: stamps, tpl.position[0]: result.q, tpl.velocity[0]: result.qd,
            tpl.effort[0]: result.u}))
    if COMMAND_TOPIC in wanted:
        raw = bytes(ts.serialize_cdr(MultiArray(
            layout=Layout(dim=[], data_offset=0), data=zeros), 'std_msgs/msg/Float64MultiArray'))
        tpl_c = _cdr.parse_multiarray(raw)
        mats[COMMAND_TOPIC] = ('std_msgs/msg/Float64MultiArray',
                               _fill(raw, K, {tpl_c.data[0]: result.u}))
    if STATE_TOPIC in wanted:
        layout = Layout(dim=[Dim(label=signal_label(), size=S, stride=S * n),
                             Dim(label=joint_label(joints), size=n, stride=n)], data_offset=0)
        raw = bytes(ts.serialize_cdr(MultiArray(layout=layout, data=np.zeros(S * n)),
                                     'std_msgs/msg/Float64MultiArray'))
        tpl_s = _cdr.parse_multiarray(raw)
        mats[STATE_TOPIC] = ('std_msgs/msg/Float64MultiArray', _fill(raw, K, {
            tpl_s.data[0]: state_matrix(result, t0_ns * 1e-9).reshape(K, S * n)}))
    if CLOCK_TOPIC in wanted:
        raw = bytes(ts.serialize_cdr(Clock(clock=Time(sec=0, nanosec=0)),
                                     'rosgraph_msgs/msg/Clock'))
        mats[CLOCK_TOPIC] = ('rosgraph_msgs/msg/Clock', _fill(raw, K, {4: stamps}))

    with BagWriter(path, crcs=chunk_crcs, typestore=ts) as writer:
        if limits_metadata:
            writer.set_custom_data('tdectl.effort_min',
                                   ','.join(repr(v) for v in result.limits.lower))
            writer.set_custom_data('tdectl.effort_max',
                                   ','.join(repr(v) for v in result.limits.upper))
        order = [topic for topic in (CLOCK_TOPIC, JOINT_STATE_TOPIC, STATE_TOPIC, COMMAND_TOPIC)
                 if topic in mats]
        for topic, (msgtype, _) in mats.items():
            writer.add_topic(topic, msgtype)
        rows = {topic: mats[topic][1] for topic in order}
        write = writer.write
        for k in range(K):
            stamp = int(t_ns[k])
            for topic in order:
                write(topic, stamp, rows[topic][k].tobytes())
    return writer.path
