"""
Record topics to a rosbag2 MCAP bag: the ``recorder`` node.

Every message is written as the CDR bytes that arrived (subscriptions with
``raw=True``, no re-serialisation), with log time = receive time on the
node's clock (ns; the system clock unless ``use_sim_time`` is set).

Parameters (``recorder.*`` of the parameter table, all read once at start,
``read_only``):

==========================  ===================================================
``recorder.topics``         topics to record; each is subscribed as soon as it
                            has a publisher (default the closed-loop topics of
                            :data:`tdectl_ros.wire.RECORDED_TOPICS`)
``recorder.output_dir``     directory of the bag (default ``runs``)
``recorder.bag_name``       bag directory name; ``''`` gives
                            ``tdectl_YYYYmmdd_HHMMSS`` (with ``_1``, ``_2``, ...
                            if taken).  An explicit name that exists already is
                            an error: a bag is never overwritten
``recorder.discovery_period``  s between looks at the graph for new topics
``recorder.flush_period``   s between forced chunk flushes (bounds the loss on
                            a crash)
``recorder.chunk_size``     bytes of messages after which a chunk is written
``recorder.qos_depth``      subscription history depth (1000: a 1 kHz reliable
                            publisher can get ahead of the executor by a second)
==========================  ===================================================

QoS: durability volatile (transient local when every publisher offers it, so
latched topics keep their last message), reliability matched to the
publishers found by ``get_publishers_info_by_topic``: reliable when all of
them are reliable, best effort as soon as one is best effort (a reliable
subscription would not match that publisher and would drop its topic
silently).  A publisher that appears later with an incompatible profile is
reported by the incompatible-QoS event.

Crash safety.  The bag is written by :class:`tdectl_ros.bagio.BagWriter`,
which keeps the open chunk in memory and writes it when it exceeds
``chunk_size``; the summary, footer and ``metadata.yaml`` are only written by
``close()``.  This node also has the open chunk written every
``flush_period`` s, and every chunk goes to the file without a user-space
buffer as soon as it is written, so after SIGKILL the file holds every
message received up to the last flush, in complete chunks, and lacks only its
summary.  Such a file is readable by a chunk-scanning reader
(:class:`tdectl_ros.bagio.McapScan`, ``mcap``'s stream reader), and
:func:`tdectl_ros.analysis.bag.recover_bag` (``tdectl analyze --recover``)
rebuilds a complete bag from it.  Each chunk carries the CRC-32 of its
records, so a damaged chunk is reported, and skipped by the recovery, instead
of read as wrong numbers.  At most ``flush_period`` s of messages plus those
still queued in the subscriptions are lost.  SIGINT and SIGTERM close the bag
normally.
"""

import functools
import importlib
from pathlib import Path
import time
from typing import Any, Dict, List, Optional, Set

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from tdectl_ros import wire
from tdectl_ros.bagio import BagError, BagWriter
from tdectl_ros.core.config import RECORDER
from tdectl_ros.core.errors import ConfigError
from tdectl_ros.ros.params import declare_node_parameters, read_config
from tdectl_ros.ros.sections import recorder_of
from tdectl_ros.ros.spin import run_node

__all__ = ['DEFAULT_TOPICS', 'RecorderError', 'RecorderNode', 'main', 'unique_bag_path']

#: The closed loop's topics (the wire contract's recorded topics).
DEFAULT_TOPICS = wire.RECORDED_TOPICS
_SUMMARY = ('Records topics as raw CDR into a new rosbag2 MCAP bag (never overwriting one); '
            'topics that appear later are picked up.')


class RecorderError(ValueError):
    """The recorder cannot start: bad parameter or an existing bag path."""


def unique_bag_path(output_dir, bag_name: str = '', *, now: Optional[float] = None) -> Path:
    """
    Return the path of a new bag that does not exist yet.

    ``bag_name`` empty: ``output_dir/tdectl_YYYYmmdd_HHMMSS`` (local time of
    ``now``), with a ``_1``, ``_2``, ... suffix when taken.  Otherwise
    ``output_dir/bag_name``, which must not exist.

    Raises
    ------
    RecorderError
        The explicit path exists, or ``bag_name`` is not a plain name.

    """
    out = Path(output_dir)
    if bag_name:
        if Path(bag_name).name != bag_name or bag_name in ('.', '..'):
            raise RecorderError(f'bag_name: expected a plain directory name, got {bag_name!r}')
        path = out / bag_name
        if path.exists():
            raise RecorderError(f'bag_name: {path} exists already; a bag is never '
                                f'overwritten (choose another name or leave bag_name empty)')
        return path
    base = time.strftime('tdectl_%Y%m%d_%H%M%S', time.localtime(now))
    path = out / base
    k = 0
    while path.exists():
        k += 1
        path = out / f'{base}_{k}'
    return path


def _message_class(msgtype: str):
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


class RecorderNode(Node):
    """
    Node ``recorder``: subscribe to topics as they appear and write them to a bag.

    Keyword arguments go to :class:`rclpy.node.Node` (``context=``,
    ``parameter_overrides=``, ...).  The bag is opened in the constructor;
    :meth:`close` (idempotent) finishes it and returns its path.
    """

    def __init__(self, node_name: str = 'recorder', **kwargs):
        super().__init__(node_name, **kwargs)
        declare_node_parameters(self, RECORDER, all_read_only=True)
        rc = recorder_of(read_config(self, RECORDER))
        self._topics: List[str] = [t if t.startswith('/') else '/' + t
                                   for t in rc.topics if t]
        self._depth = int(rc.qos_depth)
        path = unique_bag_path(rc.output_dir, rc.bag_name)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ConfigError(f'recorder.output_dir: cannot create {rc.output_dir!r} '
                              f'({err.strerror or err})') from None
        try:
            self._bag = BagWriter(path, chunk_size=int(rc.chunk_size))
        except BagError as err:         # the path was taken since unique_bag_path looked
            raise RecorderError(f'bag_name: {err}') from err
        if not self._bag.flushes_chunks:
            self.get_logger().warning('this mcap library cannot write a chunk on demand '
                                      '(Writer.flush, mcap >= 1.6): chunks are written at '
                                      'recorder.chunk_size only; a crash may lose more')
        self._subs: Dict[str, Any] = {}
        self._skipped: Set[str] = set()
        self._closed = False
        self.get_logger().info(f'recording {", ".join(self._topics)} to {path}')
        self._discover()
        self._discovery_timer = self.create_timer(rc.discovery_period, self._discover)
        self._flush_timer = self.create_timer(rc.flush_period, self._bag.flush)

    @property
    def bag_path(self) -> Path:
        """Directory of the bag being written."""
        return self._bag.path

    @property
    def counts(self) -> Dict[str, int]:
        """Messages written so far, per subscribed topic."""
        return dict(self._bag.counts)

    @property
    def subscribed(self) -> List[str]:
        """Topics subscribed so far."""
        return list(self._subs)

    def _qos_for(self, topic: str) -> Optional[QoSProfile]:
        pubs = self.get_publishers_info_by_topic(topic)
        if not pubs:
            return None
        best_effort = any(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
                          for p in pubs)
        latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                      for p in pubs)
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=self._depth,
            reliability=ReliabilityPolicy.BEST_EFFORT if best_effort
            else ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
            else DurabilityPolicy.VOLATILE)

    def _skip(self, topic: str, why: str) -> None:
        if topic not in self._skipped:
            self._skipped.add(topic)
            self.get_logger().warning(f'not recording {topic}: {why}')

    def _discover(self) -> None:
        """Subscribe to every wanted topic that has appeared in the graph."""
        if self._closed:
            return
        pending = [t for t in self._topics if t not in self._subs and t not in self._skipped]
        if not pending:
            return
        types = dict(self.get_topic_names_and_types())
        for topic in pending:
            if topic not in types:
                continue
            msgtypes = types[topic]
            if len(msgtypes) > 1:
                self._skip(topic, f'published with several types {msgtypes}')
                continue
            msgtype = msgtypes[0]
            if not self._bag.has_type(msgtype):
                self._skip(topic, f'no message definition for {msgtype} in the Jazzy '
                                  f'typestore')
                continue
            try:
                cls = _message_class(msgtype)
            except (ImportError, AttributeError, ValueError) as err:
                self._skip(topic, f'cannot import {msgtype}: {err}')
                continue
            qos = self._qos_for(topic)
            if qos is None:
                continue   # only subscribers so far: wait for a publisher to match
            from rclpy.event_handler import SubscriptionEventCallbacks
            events = SubscriptionEventCallbacks(
                incompatible_qos=functools.partial(self._on_incompatible_qos, topic))
            self._bag.add_topic(topic, msgtype)
            self._subs[topic] = self.create_subscription(
                cls, topic, functools.partial(self._on_message, topic), qos,
                event_callbacks=events, raw=True)
            reliability = 'best effort' if qos.reliability == ReliabilityPolicy.BEST_EFFORT \
                else 'reliable'
            self.get_logger().info(f'recording {topic} [{msgtype}] ({reliability}, '
                                   f'{qos.durability.name.lower()})')

    def _on_message(self, topic: str, raw: bytes) -> None:
        self._bag.write(topic, self.get_clock().now().nanoseconds, raw)

    def _on_incompatible_qos(self, topic: str, info: Any) -> None:
        self.get_logger().warning(
            f'{topic}: a publisher with an incompatible QoS is not recorded '
            f'(total {info.total_count}); restart the recorder after it')

    def flush(self) -> None:
        """Write the pending chunk to the file now."""
        self._bag.flush()

    def close(self) -> Path:
        """Stop recording and finish the bag (idempotent); return its path."""
        if not self._closed:
            self._closed = True
            for timer in (self._discovery_timer, self._flush_timer):
                timer.cancel()
            path = self._bag.close()
            total = sum(self._bag.counts.values())
            self.get_logger().info(f'closed {path}: {total} messages '
                                   f'({", ".join(f"{t} {c}" for t, c in self.counts.items())})')
        return self._bag.path

    def destroy_node(self):
        """Close the bag, then destroy the node."""
        self.close()
        return super().destroy_node()


def main(args=None) -> int:
    """Run the ``recorder`` node until SIGINT/SIGTERM; the bag is closed on the way out."""
    # destroy_node closes the bag; rclpy's own handlers end the spin on SIGINT/SIGTERM
    return run_node(args, executable='recorder', table=RECORDER, summary=_SUMMARY,
                    factory=RecorderNode, run=rclpy.spin, errors=(RecorderError, ConfigError),
                    error_label='error')


if __name__ == '__main__':
    raise SystemExit(main())
