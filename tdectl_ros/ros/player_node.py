"""
Replay a rosbag2 bag with its recorded timing: the ``player`` node.

The recorded CDR bytes are published as they are (no deserialisation), each
message at wall time ``start + (t_log - t_first) / rate``, with ``t_log`` the
bag's log (receive) time and ``t_first`` that of the first message played.

``/clock``.  With ``publish_clock`` (default) nodes that use sim time follow
the bag:

* if the bag has a recorded ``/clock`` topic (a lock-step simulation), that
  topic is replayed as recorded, so the clock carries the simulation time the
  header stamps and the controller state's ``stamp`` row refer to;
* otherwise the player publishes ``rosgraph_msgs/Clock`` = the log time of
  each message, just before publishing it (log time, not header stamps: every
  topic has one, and it is the time base of the replay itself).

With ``publish_clock`` false a recorded ``/clock`` is not replayed unless it
is listed in ``topics``.

Parameters (``player.*`` of the parameter table): ``player.bag`` (path),
``player.rate`` (1.0), ``player.start_offset`` (s after the first message),
``player.loop`` (each pass lasts the recorded span plus one mean interval
between messages, so a periodic recording keeps its rhythm across the wrap;
a one-message bag repeats once per second of log time), ``player.topics``
(filter, empty = all), ``player.remap`` (``from:=to`` strings),
``player.publish_clock`` (true), ``player.qos_depth`` (1000).
Publishers are reliable and volatile, which matches reliable and best-effort
subscribers alike.

:class:`Player` is the same machinery as a Python object on any node, for
tests and scripts: :meth:`Player.poll` publishes what is due at a given wall
time, :meth:`Player.play` runs until the end of the bag (or a stop request).
"""

import importlib
from pathlib import Path
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from tdectl_ros import wire
from tdectl_ros.core.config import PLAYER
from tdectl_ros.core.errors import ConfigError
from tdectl_ros.ros.params import declare_node_parameters, read_config
from tdectl_ros.ros.sections import player_of
from tdectl_ros.ros.spin import run_node

__all__ = ['Player', 'PlayerError', 'PlayerNode', 'main', 'parse_remaps']

CLOCK_TOPIC = wire.CLOCK_TOPIC
#: Log time between loop passes of a bag with no span (one message), s.
_LOOP_PERIOD = 1.0
_SUMMARY = 'Replays a bag with its recorded timing (and /clock), publishing the raw CDR bytes.'


class PlayerError(ValueError):
    """The bag cannot be played with the given parameters."""


def parse_remaps(items: Sequence[str]) -> Dict[str, str]:
    """Parse ``['from:=to', ...]`` into a dict; names get a leading ``/``."""
    out = {}
    for item in items:
        src, sep, dst = item.partition(':=')
        if not sep or not src.strip() or not dst.strip():
            raise PlayerError(f'remap: expected "from:=to", got {item!r}')
        out['/' + src.strip().lstrip('/')] = '/' + dst.strip().lstrip('/')
    return out


def _message_class(msgtype: str):
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


class Player:
    """
    Publish a bag's messages through ``node`` with their recorded timing.

    Parameters
    ----------
    node:
        The node that owns the publishers.
    bag:
        rosbag2 directory.
    rate:
        Replay speed, > 0 (2.0 = twice as fast).
    start_offset:
        Skip the first ``start_offset`` s of the bag (log time).
    loop:
        Start again after the last message.
    topics:
        Recorded topic names to play (empty: all).
    remap:
        ``{recorded name: published name}``.
    publish_clock:
        Provide ``/clock`` (see the module docstring).
    log_times:
        Keep ``(wall publish time, log time ns, topic)`` of every message in
        :attr:`published` (for timing measurements).

    """

    def __init__(self, node: Node, bag, *, rate: float = 1.0, start_offset: float = 0.0,
                 loop: bool = False, topics: Sequence[str] = (),
                 remap: Optional[Dict[str, str]] = None, publish_clock: bool = True,
                 qos_depth: int = 1000, log_times: bool = False):
        from tdectl_ros.bagio import BagError, BagReader

        if not rate > 0.0:
            raise PlayerError(f'rate: expected a value > 0, got {rate}')
        if start_offset < 0.0:
            raise PlayerError(f'start_offset: expected a value >= 0 s, got {start_offset}')
        path = Path(bag)
        self.node = node
        self.rate = float(rate)
        self.loop = bool(loop)
        remap = dict(remap or {})
        wanted = {'/' + t.lstrip('/') for t in topics}
        try:
            with BagReader(path) as reader:
                types = {t: info.msgtype for t, info in reader.topics.items()}
                recorded_clock = CLOCK_TOPIC in types
                play = [t for t in types if (t in wanted if wanted else True)]
                if publish_clock and recorded_clock and CLOCK_TOPIC not in play:
                    play.append(CLOCK_TOPIC)
                if not publish_clock and not (CLOCK_TOPIC in wanted):
                    play = [t for t in play if t != CLOCK_TOPIC]
                missing = sorted(wanted - set(types))
                if missing:
                    node.get_logger().warning(f'topics not in the bag: {missing}')
                msgs = [(t, topic, bytes(raw)) for topic, t, raw in reader.messages(play)]
        except BagError as err:
            raise PlayerError(f'bag: {err}') from err
        msgs.sort(key=lambda m: m[0])
        if msgs:
            first = msgs[0][0] + int(round(start_offset * 1e9))
            msgs = [m for m in msgs if m[0] >= first]
        if not msgs:
            raise PlayerError(f'bag: {path} has no messages to play '
                              f'(topics {sorted(play)}, start_offset {start_offset} s)')
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(qos_depth),
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self._pubs = {}
        for topic in sorted({m[1] for m in msgs}):
            try:
                cls = _message_class(types[topic])
            except (ImportError, AttributeError, ValueError) as err:
                node.get_logger().warning(f'not playing {topic}: cannot import '
                                          f'{types[topic]}: {err}')
                continue
            self._pubs[topic] = node.create_publisher(cls, remap.get(topic, topic), qos)
        self._msgs = [m for m in msgs if m[1] in self._pubs]
        if not self._msgs:
            raise PlayerError(f'bag: {path}: none of its topics can be played (no message type '
                              f'importable: {", ".join(f"{t} {types[t]}" for t in sorted(play))})')
        # A loop pass lasts the recorded span plus one mean interval, so a periodic
        # recording loops at its own rhythm; a bag with no span (one message, or all at
        # one time) loops once per _LOOP_PERIOD of log time, never as fast as it can.
        span = self._msgs[-1][0] - self._msgs[0][0]
        gap = span // (len(self._msgs) - 1) if span > 0 else int(_LOOP_PERIOD * 1e9)
        self._pass_ns = span + gap
        self._clock_pub = None
        if publish_clock and not recorded_clock:
            from rosgraph_msgs.msg import Clock
            self._clock_pub = node.create_publisher(Clock, remap.get(CLOCK_TOPIC, CLOCK_TOPIC),
                                                    qos)
            self._clock_cls = Clock
        self.published: List[Tuple[float, int, str]] = []
        self._log = log_times
        self._i = 0
        self._start: Optional[float] = None
        self.loops = 0

    @property
    def topics(self) -> Dict[str, str]:
        """Map each recorded topic that is played to its published name."""
        return {t: p.topic_name for t, p in self._pubs.items()}

    @property
    def message_count(self) -> int:
        """Messages played per pass."""
        return len(self._msgs)

    def schedule(self) -> List[Tuple[float, str]]:
        """Return ``(wall offset s, published topic)`` of each message of one pass."""
        t0 = self._msgs[0][0]
        return [((t - t0) * 1e-9 / self.rate, self._pubs[topic].topic_name)
                for t, topic, _ in self._msgs]

    @property
    def done(self) -> bool:
        """Whether every message was published (never with ``loop``)."""
        return self._i >= len(self._msgs) and not self.loop

    def start(self, now: float) -> None:
        """Set wall time ``now`` (s, monotonic) as the time of the first message."""
        self._start = now
        self._i = 0

    def poll(self, now: float) -> Optional[float]:
        """
        Publish every message due at wall time ``now`` (s, ``time.monotonic``).

        Returns the wall time the next message is due, or ``None`` after the
        last one (without ``loop``).
        """
        if self._start is None:
            self.start(now)
        msgs, t0 = self._msgs, self._msgs[0][0]
        scale = 1e-9 / self.rate
        while True:
            if self._i >= len(msgs):
                if not self.loop:
                    return None
                self.loops += 1
                assert self._start is not None
                self._start = self._start + self._pass_ns * scale
                self._i = 0
            t, topic, raw = msgs[self._i]
            assert self._start is not None
            due = self._start + (t - t0) * scale
            if due > now:
                return due
            if self._clock_pub is not None:
                clock = self._clock_cls()
                clock.clock.sec, clock.clock.nanosec = divmod(t, 1_000_000_000)
                self._clock_pub.publish(clock)
            self._pubs[topic].publish(raw)
            if self._log:
                self.published.append((time.monotonic(), t, topic))
            self._i += 1

    def play(self, should_stop: Optional[Callable[[], bool]] = None) -> int:
        """
        Publish until the end of the bag (or ``should_stop()``); return passes done.

        Sleeps between messages; ``should_stop`` is checked at least every
        0.1 s.
        """
        self.start(time.monotonic())
        while should_stop is None or not should_stop():
            nxt = self.poll(time.monotonic())
            if nxt is None:
                return self.loops + 1
            delay = nxt - time.monotonic()
            if delay > 0.0:
                time.sleep(min(delay, 0.1))
        return self.loops


class PlayerNode(Node):
    """
    Node ``player``: a :class:`Player` configured by parameters.

    Keyword arguments go to :class:`rclpy.node.Node`.  Call :meth:`play` (or
    use :attr:`player` directly); the node needs no spinning to publish.
    """

    def __init__(self, node_name: str = 'player', **kwargs):
        super().__init__(node_name, **kwargs)
        declare_node_parameters(self, PLAYER, all_read_only=True)
        pc = player_of(read_config(self, PLAYER))
        bag = pc.bag
        if not bag:
            raise PlayerError('player.bag: expected the path of a rosbag2 directory, got ""')
        self.player = Player(
            self, bag, rate=pc.rate, start_offset=pc.start_offset, loop=pc.loop,
            topics=[t for t in pc.topics if t], remap=parse_remaps([r for r in pc.remap if r]),
            publish_clock=pc.publish_clock, qos_depth=pc.qos_depth)
        self.get_logger().info(f'playing {self.player.message_count} messages of {bag} at '
                               f'rate {self.player.rate}: {self.player.topics}')

    def play(self, should_stop: Optional[Callable[[], bool]] = None) -> int:
        """Play the bag (see :meth:`Player.play`)."""
        return self.player.play(should_stop)


def _play_until_end(node: 'PlayerNode') -> None:
    context = node.context
    # Let subscribers match before the first message (1 s at most).
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline and not any(
            p.get_subscription_count() for p in node.player._pubs.values()):
        time.sleep(0.05)
    node.play(lambda: not context.ok())


def main(args=None) -> int:
    """Run the ``player`` node until the bag ends (or SIGINT/SIGTERM)."""
    return run_node(args, executable='player', table=PLAYER, summary=_SUMMARY,
                    factory=PlayerNode, run=_play_until_end, errors=(PlayerError, ConfigError),
                    error_label='error')


if __name__ == '__main__':
    raise SystemExit(main())
