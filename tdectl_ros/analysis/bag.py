"""
Read a tdectl rosbag2 bag into numpy time series (no ROS graph needed).

:func:`read_bag` opens a rosbag2 directory (``metadata.yaml`` plus MCAP or
SQLite storage) with :class:`tdectl_ros.bagio.BagReader`, and decodes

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
one-line message that names the path, the topic and message where it can,
and what was expected; damage to the storage or to a message (truncation, a
chunk CRC mismatch, undecodable bytes, a broken ``metadata.yaml``) raises its
subclass :class:`BagDamagedError` (both of :mod:`tdectl_ros.bagio`).  Only
the exceptions that damaged input makes the third-party readers and decoders
raise are converted (:func:`damage_errors`); anything else is a bug and
propagates.

:func:`recover` (and :func:`recover_bag`) rebuilds a readable bag from the
MCAP file(s) of a bag whose summary or ``metadata.yaml`` is missing or
damaged, e.g. from a recorder killed before it could write them: the file is
scanned chunk by chunk (:class:`tdectl_ros.bagio.McapScan`), chunks with a
bad CRC and undecodable messages are skipped and counted, and the rest is
written with :class:`tdectl_ros.bagio.BagWriter`.
"""

from dataclasses import dataclass, field
import gc
from pathlib import Path
import struct
from typing import Any, Dict, List, Optional, Sequence, Tuple, Type, Union

import numpy as np

from . import _cdr
from .. import wire
from ..bagio import (BagDamagedError, BagError, BagReader, BagWriter, McapScan, read_errors,
                     read_metadata, ScanReport, TopicInfo, typestore)
from ..wire import parse_labels

__all__ = [
    'Bag', 'BagDamagedError', 'BagError', 'CLOCK_TOPIC', 'COMMAND_TOPIC', 'Commands',
    'ControllerState', 'DIAGNOSTICS_TOPIC', 'Diagnostics', 'JOINT_STATE_TOPIC', 'JointStates',
    'Recovery', 'STATE_TOPIC', 'TopicInfo', 'damage_errors', 'read_bag', 'recover',
    'recover_bag', 'typestore',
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


def damage_errors() -> Tuple[Type[BaseException], ...]:
    """
    Return the exceptions that damaged bytes make the bag readers and decoders raise.

    Those of the readers (:func:`tdectl_ros.bagio.read_errors`: rosbags,
    ``mcap``, the MCAP scanner, SQLite, established by fuzzing bags in
    ``test/analysis/test_bag.py``) and
    :class:`tdectl_ros.analysis._cdr.CdrError` of the bulk decoder.
    """
    return (*read_errors(), _cdr.CdrError)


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


class _Decoder:
    """Decode the messages of one topic; damage becomes a BagDamagedError naming the message."""

    def __init__(self, path: Path, topic: str, log_ns: np.ndarray):
        self.path, self.topic, self.log_ns = path, topic, log_ns
        self.errors = damage_errors()

    def where(self, k: int) -> str:
        return f'{self.path}: {self.topic}: message {k} (log time {int(self.log_ns[k])} ns)'

    def __call__(self, k: int, raw, msgtype: str):
        try:
            return typestore().deserialize_cdr(bytes(raw), msgtype)
        except self.errors as err:
            raise BagDamagedError(f'{self.where(k)}: expected a CDR-encoded {msgtype}, got '
                                  f'{len(raw)} bytes that do not decode ({err}); the bag '
                                  f'is damaged (tdectl analyze --recover drops undecodable '
                                  f'messages)') from err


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


def _joint_states(dec: _Decoder, raws: List[bytes], vectorised: bool) -> JointStates:
    K = len(raws)
    names: Tuple[str, ...] = ()
    done = np.zeros(K, dtype=bool)
    if vectorised:
        try:
            tpl, idx, stamp_v, pos_v, vel_v, eff_v = _cdr.decode_joint_states(raws)
        except _cdr.CdrError:
            vectorised = False      # the first message is damaged: decode one by one
    if vectorised:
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
    for j, k in enumerate(rest.tolist()):
        msg = dec(k, raws[k], JOINT_STATE_TYPE)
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
    return JointStates(dec.log_ns, stamp, names, pos, vel, eff)


def _layout_key(labels: Tuple[str, ...]) -> Tuple[str, ...]:
    """Labels with a command's per-message ``stamp_ns=<stamp>;seq=<n>`` tag folded."""
    return tuple('stamp_ns=' if wire.parse_command_label(lbl) is not None else lbl
                 for lbl in labels)


def _multiarrays(dec: _Decoder, raws: List[bytes], vectorised: bool):
    """Return ``(labels, data (K, m))``; raises BagError when the length changes."""
    K = len(raws)
    done = np.zeros(K, dtype=bool)
    labels: Optional[Tuple[str, ...]] = None
    data: Optional[np.ndarray] = None
    if vectorised:
        try:
            tpl, idx, values = _cdr.decode_multiarrays(raws)
        except _cdr.CdrError:
            vectorised = False      # the first message is damaged: decode one by one
    if vectorised:
        labels = tpl.labels
        data = np.full((K, tpl.data[1]), np.nan)
        data[idx] = values
        done[idx] = True
    for k in np.nonzero(~done)[0].tolist():
        msg = dec(k, raws[k], MULTIARRAY_TYPE)
        these = tuple(d.label for d in msg.layout.dim)
        if data is None:
            labels = these
            data = np.full((K, len(msg.data)), np.nan)
        if (labels is None or _layout_key(these) != _layout_key(labels)
                or len(msg.data) != data.shape[1]):
            raise BagError(f'{dec.where(k)} has layout {these} with {len(msg.data)} values, '
                           f'the first one {labels} with {data.shape[1]}')
        data[k] = msg.data
    assert labels is not None and data is not None
    return labels, data


def _state(dec: _Decoder, raws: List[bytes], vectorised: bool) -> ControllerState:
    where = f'{dec.path}: {STATE_TOPIC}'
    labels, flat = _multiarrays(dec, raws, vectorised)
    if len(labels) != 2:
        raise BagError(f'{where}: expected a 2-D layout labelled signal:... and joint:..., '
                       f'got labels {labels}')
    try:
        signals, joints = parse_labels(*labels)
    except ValueError as err:
        raise BagError(f'{where}: {err}') from err
    S, n = len(signals), len(joints)
    if flat.shape[1] != S * n:
        raise BagError(f'{where}: expected {S} x {n} = {S * n} values per message, got '
                       f'{flat.shape[1]}')
    if 'stamp' not in signals:
        raise BagError(f'{where}: no stamp row in the layout {signals}')
    data = flat.reshape(-1, S, n)
    # The controller writes one time per message, repeated per joint: a row
    # whose entries differ or are not finite is a damaged message.
    stamp = data[:, signals.index('stamp'), :]
    bad = ~np.isfinite(stamp[:, 0]) | np.any(stamp != stamp[:, :1], axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise BagDamagedError(f'{dec.where(k)}: expected one finite stamp repeated for '
                              f'every joint, got {stamp[k].tolist()}; the bag is damaged')
    return ControllerState(dec.log_ns, signals, joints, data)


def _clock(dec: _Decoder, raws: List[bytes]):
    clock = np.empty(len(raws))
    for k, raw in enumerate(raws):
        if len(raw) == 12 and raw[:4] == b'\x00\x01\x00\x00':
            sec, nsec = struct.unpack_from('<iI', raw, 4)
        else:
            msg = dec(k, raw, CLOCK_TYPE)
            sec, nsec = msg.clock.sec, msg.clock.nanosec
        clock[k] = sec + 1e-9 * nsec
    return dec.log_ns, clock


def _diagnostics(dec: _Decoder, raws: List[bytes]) -> Diagnostics:
    rows: List[Tuple[int, str, int, str, Dict[str, str]]] = []
    for k, (t, raw) in enumerate(zip(dec.log_ns, raws)):
        msg = dec(k, raw, DIAGNOSTICS_TYPE)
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
    BagDamagedError
        The storage or ``metadata.yaml`` is truncated or corrupt, a chunk's
        CRC does not match, or a message does not decode.
    BagError
        The path is missing or not a bag, a topic has an unknown or
        unexpected type, or a required topic is missing.

    """
    path = Path(path)
    only = None if topics is None else set(topics) | set(require)
    wanted = {JOINT_STATE_TOPIC: JOINT_STATE_TYPE, COMMAND_TOPIC: MULTIARRAY_TYPE,
              STATE_TOPIC: MULTIARRAY_TYPE, DIAGNOSTICS_TOPIC: DIAGNOSTICS_TYPE,
              CLOCK_TOPIC: CLOCK_TYPE}
    with BagReader(path) as reader:
        infos = reader.topics
        present = [t for t, ty in wanted.items() if _check_type(infos, t, ty, path)
                   and (only is None or t in only)]
        for topic in require:
            if infos.get(topic, TopicInfo('', 0)).count == 0:
                have = ', '.join(f'{t} ({i.count})' for t, i in sorted(infos.items())) or 'none'
                raise BagError(f'{path}: missing required topic {topic} (the bag has: {have})')
        raws: Dict[str, List[Any]] = {t: [] for t in present}
        stamps: Dict[str, List[int]] = {t: [] for t in present}
        # Millions of small objects and no cycles: the cyclic GC would only
        # rescan them over and over (measured: a third of the reading time).
        gc_was_enabled = gc.isenabled()
        gc.disable()
        try:
            for topic, t_ns, raw in reader.messages(present):
                raws[topic].append(raw)
                stamps[topic].append(t_ns)
        finally:
            if gc_was_enabled:
                gc.enable()
        start_ns, duration_ns, custom = reader.start_ns, reader.duration_ns, reader.custom_data
    out: Dict[str, Any] = {}
    for topic in present:
        if not raws[topic]:
            continue
        try:
            log_ns = np.asarray(stamps[topic], dtype=np.int64)
        except OverflowError as err:
            raise BagDamagedError(f'{path}: {topic}: a log time beyond 2^63 ns (the MCAP '
                                  f'record is damaged)') from err
        dec = _Decoder(path, topic, log_ns)
        if topic == JOINT_STATE_TOPIC:
            out['joint_states'] = _joint_states(dec, raws[topic], vectorised)
        elif topic == COMMAND_TOPIC:
            out['commands'] = Commands(log_ns, _multiarrays(dec, raws[topic], vectorised)[1])
        elif topic == STATE_TOPIC:
            out['state'] = _state(dec, raws[topic], vectorised)
        elif topic == DIAGNOSTICS_TOPIC:
            out['diagnostics'] = _diagnostics(dec, raws[topic])
        else:
            out['clock'] = _clock(dec, raws[topic])
    if STATE_TOPIC in require:
        got = 0 if 'state' not in out else out['state'].data.shape[0]
        if got < 2:
            raise BagDamagedError(f'{path}: {STATE_TOPIC}: expected at least 2 messages, the '
                                  f'storage holds {got} (metadata.yaml says '
                                  f'{infos[STATE_TOPIC].count})')
    return Bag(path, infos, start_ns, duration_ns, custom, **out)


@dataclass(frozen=True)
class Recovery:
    """What :func:`recover` wrote and what it could not."""

    path: Path
    count: int                       # messages written
    scans: Tuple[ScanReport, ...]    # one per MCAP file
    undecodable: Dict[str, int]      # per topic: messages dropped as undecodable

    @property
    def lost(self) -> int:
        """Count the messages known or estimated to be lost: damaged chunks, undecodable ones."""
        return sum(s.lost for s in self.scans) + sum(self.undecodable.values())

    def summary(self) -> str:
        """Return one line: what was recovered from where, and what was lost."""
        damage = [f'{s.path.name} {d.describe()}' for s in self.scans for d in s.damage]
        dropped = [f'{t} {n}' for t, n in sorted(self.undecodable.items()) if n]
        crc = sum(s.chunks_with_crc for s in self.scans)
        chunks = sum(s.chunks for s in self.scans)
        text = (f'recovered {self.count} messages into {self.path} ({chunks} chunks read, '
                f'{crc} of them with a CRC)')
        if damage:
            text += '; skipped ' + '; '.join(damage)
        if dropped:
            text += '; undecodable messages dropped: ' + ', '.join(dropped)
        if not damage and not dropped:
            text += '; nothing damaged was found'
        return text


def _custom_data(src: Path) -> Dict[str, str]:
    """Return the ``custom_data`` of ``src/metadata.yaml`` when it is readable, else ``{}``."""
    if not (src.is_dir() and (src / 'metadata.yaml').is_file()):
        return {}
    try:
        custom = read_metadata(src).get('custom_data') or {}
    except BagDamagedError:
        return {}
    return {str(k): str(v) for k, v in custom.items()}


def recover(src: Union[str, Path], dst: Optional[Union[str, Path]] = None) -> Recovery:
    """
    Rebuild a readable bag from the MCAP file(s) of a damaged or interrupted recording.

    A recorder killed with SIGKILL leaves an MCAP file without its summary
    section and footer, and no ``metadata.yaml``.  Every chunk that reached
    the file is complete and self-contained (it carries the schemas and
    channels first used in it), so :class:`tdectl_ros.bagio.McapScan` finds
    every message up to the last flushed chunk.  A damaged file is scanned the
    same way: chunks whose CRC does not match are skipped, and so is every
    message of a chunk without a CRC that the typestore cannot decode.  What
    was found is written into a new bag ``dst`` (default
    ``<src>_recovered``) by :class:`tdectl_ros.bagio.BagWriter`, with the
    ``custom_data`` of ``src/metadata.yaml`` when that is readable.
    ``metadata.yaml`` itself is not needed.

    Raises
    ------
    BagError
        ``src`` does not exist or holds no ``.mcap`` file, or ``dst`` exists.

    """
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores

    src = Path(src)
    if not src.exists():
        raise BagError(f'{src}: no such bag (path does not exist)')
    files = sorted(src.glob('*.mcap')) if src.is_dir() else [src]
    if not files:
        raise BagError(f'{src}: no .mcap file to recover')
    dst = Path(dst) if dst is not None else src.with_name(src.name + '_recovered')
    if dst.exists():
        raise BagError(f'{dst} exists already, not overwriting (analyse it, or move it away '
                       f'to recover again)')
    errors = damage_errors()
    store = typestore()
    types: Dict[str, str] = {}
    undecodable: Dict[str, int] = {}
    scans: List[ScanReport] = []
    count = 0
    writer = BagWriter(dst)
    try:
        for key, value in _custom_data(src).items():
            writer.set_custom_data(key, value)
        for file in files:
            scan = McapScan(file)
            scans.append(scan.report)
            for topic, msgtype, msgdef, log_time, data in scan:
                if topic in types and types[topic] != msgtype:
                    undecodable[topic] = undecodable.get(topic, 0) + 1
                    continue
                if msgtype not in store.types:
                    # A type from outside Jazzy: take it from the schema.
                    try:
                        parsed = get_types_from_msg(msgdef, msgtype)
                        if store is typestore():
                            store = get_typestore(Stores.ROS2_JAZZY)
                        store.register(parsed)
                    except errors:
                        undecodable[topic] = undecodable.get(topic, 0) + 1
                        continue
                # A chunk whose CRC matched holds the bytes the writer wrote;
                # the others are decoded once to drop what does not decode.
                if not scan.verified:
                    try:
                        store.deserialize_cdr(data, msgtype)
                    except errors:
                        undecodable[topic] = undecodable.get(topic, 0) + 1
                        continue
                if topic not in types:
                    writer.add_topic(topic, msgtype, typestore=store)
                    types[topic] = msgtype
                writer.write(topic, log_time, data)
                count += 1
    finally:
        writer.close()
    return Recovery(dst, count, tuple(scans), undecodable)


def recover_bag(src: Union[str, Path], dst: Optional[Union[str, Path]] = None) -> Tuple[Path, int]:
    """Run :func:`recover`; return ``(path of the new bag, messages written)``."""
    rec = recover(src, dst)
    return rec.path, rec.count
