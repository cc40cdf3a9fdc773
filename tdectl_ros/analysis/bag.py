"""
Read a tdectl rosbag2 bag into numpy time series (no ROS graph needed).

:func:`read_bag` opens a rosbag2 directory (``metadata.yaml`` plus MCAP or
SQLite storage) with rosbags, and decodes

* ``/joint_states`` (``sensor_msgs/JointState``) into :class:`JointStates`,
  columns by joint name;
* ``/effort_controller/commands`` (``std_msgs/Float64MultiArray``) into
  :class:`Commands`;
* ``/tde_controller/state`` (``std_msgs/Float64MultiArray``, layout in
  :mod:`tdectl_ros.wire`) into :class:`ControllerState`, a
  ``(K, signals, joints)`` array addressed by the labels the bag carries;
* ``/diagnostics`` and ``/clock``.

Times: ``log_ns`` is the recorder's receive time (ns); ``ControllerState``
has its own ``stamp`` row (the control-step time), which is the time axis of
the analysis.  The high-rate topics are decoded in bulk (see
:mod:`tdectl_ros.analysis._cdr`); messages whose layout differs from the
first one of their topic go through the rosbags typestore one by one, so the
result never depends on the fast path.

Every failure to read a bag raises :class:`BagError` (a ``ValueError``) with a
message that names the path and what was expected.  :func:`recover_bag`
rebuilds a readable bag from the MCAP file of a recorder that was killed
before it could write the file's summary and ``metadata.yaml``.
"""

from dataclasses import dataclass, field
from functools import lru_cache
import gc
from pathlib import Path
import struct
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _cdr
from .. import wire
from ..wire import parse_labels

__all__ = [
    'Bag', 'BagError', 'CLOCK_TOPIC', 'COMMAND_TOPIC', 'Commands', 'ControllerState',
    'DIAGNOSTICS_TOPIC', 'Diagnostics', 'JOINT_STATE_TOPIC', 'JointStates', 'STATE_TOPIC',
    'TopicInfo', 'read_bag', 'recover_bag', 'scan_mcap', 'typestore',
]

JOINT_STATE_TOPIC = wire.JOINT_STATES_TOPIC
COMMAND_TOPIC = wire.COMMAND_TOPIC
STATE_TOPIC = wire.STATE_TOPIC
DIAGNOSTICS_TOPIC = wire.DIAGNOSTICS_TOPIC
CLOCK_TOPIC = wire.CLOCK_TOPIC

JOINT_STATE_TYPE = wire.JOINT_STATE_TYPE
MULTIARRAY_TYPE = wire.MULTIARRAY_TYPE
DIAGNOSTICS_TYPE = wire.DIAGNOSTICS_TYPE
CLOCK_TYPE = wire.CLOCK_TYPE


class BagError(ValueError):
    """A bag cannot be read, or lacks what the analysis needs."""


@lru_cache(maxsize=1)
def typestore():
    """Return the rosbags typestore of ROS 2 Jazzy's standard messages (cached)."""
    try:
        from rosbags.typesys import get_typestore, Stores
    except ImportError as err:   # pragma: no cover - depends on the installation
        raise BagError('reading bags needs rosbags: pip install "tdectl_ros[bag]"') from err
    return get_typestore(Stores.ROS2_JAZZY)


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag: its type and message count."""

    msgtype: str
    count: int


@dataclass(frozen=True)
class JointStates:
    """``sensor_msgs/JointState`` samples; arrays ``(K, n)``, NaN where a field is empty."""

    log_ns: np.ndarray
    stamp: np.ndarray      # s, header.stamp
    names: Tuple[str, ...]
    position: np.ndarray   # rad
    velocity: np.ndarray   # rad/s
    effort: np.ndarray     # N m

    def column(self, field_name: str, joint: str) -> np.ndarray:
        """Return one joint's series of ``position``, ``velocity`` or ``effort``."""
        return getattr(self, field_name)[:, self.names.index(joint)]


@dataclass(frozen=True)
class Commands:
    """``std_msgs/Float64MultiArray`` effort commands, ``data`` of shape ``(K, m)``."""

    log_ns: np.ndarray
    data: np.ndarray       # N m


@dataclass(frozen=True)
class ControllerState:
    """The controller's ``~/state`` matrices, ``data`` of shape ``(K, signals, joints)``."""

    log_ns: np.ndarray
    signals: Tuple[str, ...]
    joints: Tuple[str, ...]
    data: np.ndarray

    def __getitem__(self, signal: str) -> np.ndarray:
        """Return signal ``signal`` as a ``(K, joints)`` array."""
        try:
            return self.data[:, self.signals.index(signal), :]
        except ValueError:
            raise KeyError(f'state signal {signal!r} not in the bag '
                           f'(has {", ".join(self.signals)})') from None

    @property
    def t(self) -> np.ndarray:
        """Control-step times ``(K,)``, s (row ``stamp`` of the first joint)."""
        return self['stamp'][:, 0]


@dataclass(frozen=True)
class Diagnostics:
    """``diagnostic_msgs/DiagnosticArray`` statuses, one row per status."""

    log_ns: np.ndarray
    name: Tuple[str, ...]
    level: np.ndarray
    message: Tuple[str, ...]
    values: Tuple[Dict[str, str], ...]


@dataclass(frozen=True)
class Bag:
    """What :func:`read_bag` found in a bag."""

    path: Path
    topics: Dict[str, TopicInfo]
    start_ns: int
    duration_ns: int
    custom_data: Dict[str, str] = field(default_factory=dict)
    joint_states: Optional[JointStates] = None
    commands: Optional[Commands] = None
    state: Optional[ControllerState] = None
    diagnostics: Optional[Diagnostics] = None
    clock: Optional[Tuple[np.ndarray, np.ndarray]] = None   # (log_ns, clock s)

    def limits(self) -> Optional[Tuple[np.ndarray, np.ndarray]]:
        """Return ``(effort_min, effort_max)`` from the bag's custom data, if stored."""
        try:
            lo = np.array([float(v) for v in self.custom_data['tdectl.effort_min'].split(',')])
            hi = np.array([float(v) for v in self.custom_data['tdectl.effort_max'].split(',')])
        except (KeyError, ValueError):
            return None
        return lo, hi


def _reader_errors():
    from rosbags.rosbag2.errors import ReaderError
    return (ReaderError, OSError, EOFError, struct.error, KeyError, IndexError, ValueError,
            UnicodeDecodeError)


def _check_path(path: Path) -> None:
    if not path.exists():
        raise BagError(f'{path}: no such bag (path does not exist)')
    if not path.is_dir():
        raise BagError(f'{path}: not a rosbag2 bag (expected a directory with metadata.yaml '
                       f'and a .mcap file)')
    if not (path / 'metadata.yaml').is_file():
        hint = ''
        if any(path.glob('*.mcap')):
            hint = ('; it has a .mcap file, maybe from a recorder that was killed: '
                    'recover it with tdectl analyze --recover')
        raise BagError(f'{path}: not a rosbag2 bag (no metadata.yaml){hint}')


def _deserialize(raw, msgtype: str):
    return typestore().deserialize_cdr(bytes(raw), msgtype)


def _check_type(topics: Dict[str, TopicInfo], topic: str, expected: str, path: Path) -> bool:
    info = topics.get(topic)
    if info is None:
        return False
    if info.msgtype != expected:
        if info.msgtype not in typestore().types:
            raise BagError(f'{path}: unknown message type {info.msgtype!r} on {topic} '
                           f'(expected {expected})')
        raise BagError(f'{path}: topic {topic} has type {info.msgtype}, expected {expected}')
    return True


def _joint_states(log_ns: np.ndarray, raws: List[bytes], vectorised: bool) -> JointStates:
    K = len(raws)
    names: Tuple[str, ...] = ()
    done = np.zeros(K, dtype=bool)
    if vectorised:
        tpl, idx, stamp_v, pos_v, vel_v, eff_v = _cdr.decode_joint_states(raws)
        names = tpl.names
        n = len(names)
        stamp = np.full(K, np.nan)
        pos, vel, eff = (np.full((K, n), np.nan) for _ in range(3))
        stamp[idx] = stamp_v
        for dst, src in ((pos, pos_v), (vel, vel_v), (eff, eff_v)):
            if src.shape[1] == n:
                dst[idx] = src
        done[idx] = True
    rest = np.nonzero(~done)[0]
    for j, k in enumerate(rest):
        msg = _deserialize(raws[k], JOINT_STATE_TYPE)
        if j == 0 and not names:
            names = tuple(msg.name)
            n = len(names)
            stamp = np.full(K, np.nan)
            pos, vel, eff = (np.full((K, n), np.nan) for _ in range(3))
        stamp[k] = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        cols = [names.index(x) if x in names else -1 for x in msg.name]
        for dst, values in ((pos, msg.position), (vel, msg.velocity), (eff, msg.effort)):
            if len(values) == len(cols):
                for c, v in zip(cols, values):
                    if c >= 0:
                        dst[k, c] = v
    return JointStates(log_ns, stamp, names, pos, vel, eff)


def _layout_key(labels: Tuple[str, ...]) -> Tuple[str, ...]:
    """Labels with a command's per-message ``stamp_ns=<stamp>;seq=<n>`` tag folded."""
    return tuple('stamp_ns=' if wire.parse_command_label(lbl) is not None else lbl
                 for lbl in labels)


def _multiarrays(raws: List[bytes], vectorised: bool):
    """Return ``(labels, data (K, m))``; raises BagError when the length changes."""
    K = len(raws)
    done = np.zeros(K, dtype=bool)
    labels: Optional[Tuple[str, ...]] = None
    data: Optional[np.ndarray] = None
    if vectorised:
        tpl, idx, values = _cdr.decode_multiarrays(raws)
        labels = tpl.labels
        data = np.full((K, tpl.data[1]), np.nan)
        data[idx] = values
        done[idx] = True
    for k in np.nonzero(~done)[0]:
        msg = _deserialize(raws[k], MULTIARRAY_TYPE)
        these = tuple(d.label for d in msg.layout.dim)
        if data is None:
            labels = these
            data = np.full((K, len(msg.data)), np.nan)
        if _layout_key(these) != _layout_key(labels) or len(msg.data) != data.shape[1]:
            raise BagError(f'message {k} has layout {these} with {len(msg.data)} values, '
                           f'the first one {labels} with {data.shape[1]}')
        data[k] = msg.data
    assert labels is not None and data is not None
    return labels, data


def _state(log_ns: np.ndarray, raws: List[bytes], vectorised: bool, path: Path):
    try:
        labels, flat = _multiarrays(raws, vectorised)
    except BagError as err:
        raise BagError(f'{path}: {STATE_TOPIC}: {err}') from err
    if len(labels) != 2:
        raise BagError(f'{path}: {STATE_TOPIC}: expected a 2-D layout labelled '
                       f'signal:... and joint:..., got labels {labels}')
    try:
        signals, joints = parse_labels(*labels)
    except ValueError as err:
        raise BagError(f'{path}: {STATE_TOPIC}: {err}') from err
    S, n = len(signals), len(joints)
    if flat.shape[1] != S * n:
        raise BagError(f'{path}: {STATE_TOPIC}: expected {S} x {n} = {S * n} values per '
                       f'message, got {flat.shape[1]}')
    if 'stamp' not in signals:
        raise BagError(f'{path}: {STATE_TOPIC}: no stamp row in the layout {signals}')
    return ControllerState(log_ns, signals, joints, flat.reshape(-1, S, n))


def _clock(log_ns: np.ndarray, raws: List[bytes]):
    clock = np.empty(len(raws))
    for k, raw in enumerate(raws):
        if len(raw) == 12:
            sec, nsec = struct.unpack_from('<iI', raw, 4)
        else:
            msg = _deserialize(raw, CLOCK_TYPE)
            sec, nsec = msg.clock.sec, msg.clock.nanosec
        clock[k] = sec + 1e-9 * nsec
    return log_ns, clock


def _diagnostics(log_ns: np.ndarray, raws: List[bytes]) -> Diagnostics:
    rows: List[Tuple[int, str, int, str, Dict[str, str]]] = []
    for t, raw in zip(log_ns, raws):
        msg = _deserialize(raw, DIAGNOSTICS_TYPE)
        for st in msg.status:
            level = st.level if isinstance(st.level, int) else int(np.asarray(st.level).ravel()[0])
            rows.append((int(t), st.name, level, st.message,
                         {kv.key: kv.value for kv in st.values}))
    return Diagnostics(np.array([r[0] for r in rows], dtype=np.int64),
                       tuple(r[1] for r in rows), np.array([r[2] for r in rows], dtype=int),
                       tuple(r[3] for r in rows), tuple(r[4] for r in rows))


def read_bag(path: Union[str, Path], *, require: Sequence[str] = (STATE_TOPIC,),
             topics: Optional[Sequence[str]] = None, vectorised: bool = True) -> Bag:
    """
    Read the tdectl topics of the rosbag2 bag at ``path``.

    Parameters
    ----------
    path:
        The bag directory.
    require:
        Topics that must be present with at least one message (default the
        controller state, which the metrics need).
    vectorised:
        Decode the high-rate topics in bulk (default); ``False`` decodes every
        message with the typestore (slower; the reference the fast path is
        tested against).
    topics:
        Decode only these of the known topics (default all five); the others
        are still listed in :attr:`Bag.topics`.

    Raises
    ------
    BagError
        The path is missing or not a bag, the storage is truncated or
        corrupt, a topic has an unknown or unexpected type, or a required
        topic is missing.

    """
    path = Path(path)
    _check_path(path)
    only = None if topics is None else set(topics) | set(require)
    from rosbags.rosbag2 import Reader
    errors = _reader_errors()
    wanted = {JOINT_STATE_TOPIC: JOINT_STATE_TYPE, COMMAND_TOPIC: MULTIARRAY_TYPE,
              STATE_TOPIC: MULTIARRAY_TYPE, DIAGNOSTICS_TOPIC: DIAGNOSTICS_TYPE,
              CLOCK_TOPIC: CLOCK_TYPE}
    try:
        reader = Reader(path)
        reader.open()
    except errors as err:
        raise BagError(f'{path}: cannot open the bag (truncated or corrupt?): {err}') from err
    try:
        infos = {name: TopicInfo(info.msgtype or '', int(info.msgcount))
                 for name, info in reader.topics.items()}
        meta = getattr(getattr(reader, 'storage', None), 'metadata', None)
        custom = dict(getattr(meta, 'custom', None) or {})
        present = [t for t, ty in wanted.items() if _check_type(infos, t, ty, path)
                   and (only is None or t in only)]
        for topic in require:
            if infos.get(topic, TopicInfo('', 0)).count == 0:
                have = ', '.join(f'{t} ({i.count})' for t, i in sorted(infos.items())) or 'none'
                raise BagError(f'{path}: missing required topic {topic} (the bag has: {have})')
        conns = [c for c in reader.connections if c.topic in present]
        raws: Dict[str, List[Any]] = {t: [] for t in present}
        stamps: Dict[str, List[int]] = {t: [] for t in present}
        # Millions of small objects and no cycles: the cyclic GC would only
        # rescan them over and over (measured: a third of the reading time).
        gc_was_enabled = gc.isenabled()
        gc.disable()
        try:
            # (an empty connection list would mean "all" to rosbags)
            for conn, t_ns, raw in reader.messages(connections=conns) if conns else ():
                raws[conn.topic].append(raw)
                stamps[conn.topic].append(t_ns)
        except errors as err:
            raise BagError(f'{path}: cannot read the messages (truncated or corrupt '
                           f'storage?): {err}') from err
        finally:
            if gc_was_enabled:
                gc.enable()
        start_ns, duration_ns = int(reader.start_time), int(reader.duration)
    finally:
        reader.close()
    out: Dict[str, Any] = {}
    for topic in present:
        if not raws[topic]:
            continue
        log_ns = np.asarray(stamps[topic], dtype=np.int64)
        try:
            if topic == JOINT_STATE_TOPIC:
                out['joint_states'] = _joint_states(log_ns, raws[topic], vectorised)
            elif topic == COMMAND_TOPIC:
                out['commands'] = Commands(log_ns, _multiarrays(raws[topic], vectorised)[1])
            elif topic == STATE_TOPIC:
                out['state'] = _state(log_ns, raws[topic], vectorised, path)
            elif topic == DIAGNOSTICS_TOPIC:
                out['diagnostics'] = _diagnostics(log_ns, raws[topic])
            else:
                out['clock'] = _clock(log_ns, raws[topic])
        except BagError:
            raise
        except (_cdr.CdrError, *errors) as err:
            raise BagError(f'{path}: {topic}: cannot decode a message: {err}') from err
    if STATE_TOPIC in require and out['state'].data.shape[0] < 2:
        raise BagError(f'{path}: {STATE_TOPIC}: expected at least 2 messages, got 1')
    return Bag(path, infos, start_ns, duration_ns, custom, **out)


def scan_mcap(path: Union[str, Path]):
    """
    Yield ``(topic, msgtype, msgdef, log_time_ns, data)`` of every readable message.

    Reads the file front to back with the ``mcap`` stream reader (records
    inside chunks included) and stops silently at the first incomplete or
    corrupt record: the end of what reached the disk when a writer died.
    Works on a file that is still being written.
    """
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas: Dict[int, Schema] = {}
    channels: Dict[int, Channel] = {}
    with Path(path).open('rb') as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels[record.channel_id]
                    schema = schemas[channel.schema_id]
                    yield (channel.topic, schema.name, schema.data.decode(), record.log_time,
                           record.data)
        except (McapError, EOFError, struct.error, KeyError, ValueError):
            return


def recover_bag(src: Union[str, Path], dst: Optional[Union[str, Path]] = None) -> Tuple[Path, int]:
    """
    Rebuild a readable bag from the MCAP file(s) of an interrupted recording.

    A recorder killed with SIGKILL leaves an MCAP file without its summary
    section and footer, and no ``metadata.yaml``.  Every chunk that reached
    the file is complete and self-contained (it carries the schemas and
    channels first used in it), so :func:`scan_mcap` finds every message up
    to the last flushed chunk; they are written into a new bag ``dst``
    (default ``<src>_recovered``).

    Returns
    -------
    (path, count):
        The new bag and the number of messages it holds.

    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores

    src = Path(src)
    if not src.exists():
        raise BagError(f'{src}: no such bag (path does not exist)')
    files = sorted(src.glob('*.mcap')) if src.is_dir() else [src]
    if not files:
        raise BagError(f'{src}: no .mcap file to recover')
    dst = Path(dst) if dst is not None else src.with_name(src.name + '_recovered')
    if dst.exists():
        raise BagError(f'{dst} exists already, not overwriting')
    store = typestore()
    conns: Dict[str, Any] = {}
    count = 0
    writer = Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    try:
        for file in files:
            for topic, msgtype, msgdef, log_time, data in scan_mcap(file):
                conn = conns.get(topic)
                if conn is None:
                    if msgtype not in store.types:
                        # A type from outside Jazzy: take it from the schema.
                        if store is typestore():
                            store = get_typestore(Stores.ROS2_JAZZY)
                        store.register(get_types_from_msg(msgdef, msgtype))
                    conn = conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
                writer.write(conn, log_time, data)
                count += 1
    finally:
        writer.close()
    return dst, count
