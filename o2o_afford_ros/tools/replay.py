"""Replay a bag into ROS 2 at its recorded pace, with ``/clock``: what ``o2o replay BAG`` runs.

Published: every ``sensor_msgs/PointCloud2`` topic of the bag (the scene and acting-object
clouds among them), ``/tf`` and ``/tf_static`` (``tf2_msgs/TFMessage``), each under its
recorded name unless remapped, and ``/clock`` (``rosgraph_msgs/Clock``), so a node run with
``use_sim_time:=true`` sees the recording's time.  Messages go out as their recorded CDR bytes
(``Publisher.publish(bytes)``, rclpy's raw path): nothing is deserialized, so header stamps,
frames and point data are exactly what was recorded.

Pacing: the message recorded at bag time ``t`` is published ``(t - lo) / rate`` wall seconds
after the replay started (``lo``: the window's first bag time).  ``/clock`` carries bag time:
one tick with a message's own bag time just before it goes out, and ticks every
``1 / clock_hz`` wall seconds in between (``lo + elapsed * rate``), never ahead of the next
message.  With ``loop`` the window plays again from its start and the clock jumps back (as
``ros2 bag play --loop``).

A window that starts after the bag's first message first delivers what a late start would
otherwise lose (:func:`o2o_afford_ros.tools.bag.prelude`): every earlier ``/tf_static`` message and
the latest earlier acting-object cloud, at the window start.

QoS: clouds reliable, volatile, depth 10 (a reliable writer serves reliable and best-effort
readers alike); the acting-object cloud and ``/tf_static`` reliable + transient local (latched:
a node started later still gets them; ``/tf_static`` keeps every static message of the bag);
``/tf`` reliable, depth 100 (tf2's); ``/clock`` reliable, depth 1.

The pacing core (:func:`play`) takes the publish functions and the clock as arguments, so it is
tested without ROS; :class:`RosOutputs` holds the rclpy side.
"""

from __future__ import annotations

import importlib
import statistics
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

from o2o_afford_ros.tools import bag as bagio

CLOCK_TOPIC = "/clock"


@dataclass(frozen=True)
class Topic:
    """One bag topic to publish: ``name`` in the bag, ``out`` the published name, ``msgtype``,
    ``latched`` (transient local) and ``depth`` (keep-last history)."""

    name: str
    out: str
    msgtype: str
    latched: bool = False
    depth: int = 10


def parse_remaps(items: Iterable[str]) -> dict[str, str]:
    """``["/a:=/b", ...]`` -> ``{"/a": "/b"}`` (ValueError on a malformed item)."""
    remaps = {}
    for item in items:
        src, sep, dst = item.partition(":=")
        if not sep or not src or not dst:
            raise ValueError(f"--remap wants FROM:=TO, got {item!r}")
        remaps[src] = dst
    return remaps


def plan_topics(info: bagio.BagInfo, object_topic: str | None,
                remaps: dict[str, str] | None = None) -> list[Topic]:
    """The topics of ``info`` that a replay publishes: its PointCloud2 topics (``object_topic``
    latched) and ``/tf``, ``/tf_static``; ``remaps`` renames them (bag name -> published name)."""
    remaps = dict(remaps or {})
    unknown = sorted(set(remaps) - set(info.topics))
    if unknown:
        raise bagio.BagError(f"--remap names topics the bag does not have: {', '.join(unknown)}")
    topics = [Topic(t, remaps.get(t, t), bagio.POINTCLOUD2, latched=(t == object_topic),
                    depth=1 if t == object_topic else 10) for t in info.clouds()]
    for name in bagio.TF_TOPICS:
        if name not in info.topics:
            continue
        kind, count = info.topics[name]
        if kind != bagio.TFMESSAGE:
            raise bagio.BagError(f"topic {name} is {kind}, not {bagio.TFMESSAGE}")
        static = name == "/tf_static"
        topics.append(Topic(name, remaps.get(name, name), kind, latched=static,
                            depth=max(1, count) if static else 100))
    outs = [t.out for t in topics]
    if len(set(outs)) != len(outs) or CLOCK_TOPIC in outs:
        raise bagio.BagError(f"two topics would publish on one name: {', '.join(sorted(outs))}")
    return topics


@dataclass
class PlayStats:
    """What a replay did: messages per published topic, /clock ticks, wall and bag seconds,
    and how late messages went out against their due time (ms): the last 100 000 and the
    largest."""

    published: dict[str, int] = field(default_factory=dict)
    clock_ticks: int = 0
    loops: int = 0
    wall_s: float = 0.0
    bag_s: float = 0.0
    late_ms: deque = field(default_factory=lambda: deque(maxlen=100_000))
    late_max_ms: float = 0.0
    interrupted: bool = False

    def summary(self) -> dict:
        """JSON-ready figures (late_ms: median / max)."""
        late = list(self.late_ms) or [0.0]
        return {"published": dict(sorted(self.published.items())), "clock_ticks": self.clock_ticks,
                "loops": self.loops, "wall_s": round(self.wall_s, 3), "bag_s": round(self.bag_s, 3),
                "late_ms_median": round(statistics.median(late), 2), "late_ms_max": round(self.late_max_ms, 2),
                "interrupted": self.interrupted}


def play(records: Callable[[], Iterator[bagio.BagRecord]], prelude: list[bagio.BagRecord],
         lo: int, publish: Callable[[bagio.BagRecord], None], publish_clock: Callable[[int], None],
         rate: float = 1.0, clock_hz: float = 100.0, loops: int | None = 1,
         now: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
         stats: PlayStats | None = None) -> PlayStats:
    """Publish ``prelude`` then ``records()`` (one fresh iterator per loop, bag-time order) at
    their recorded pace; ``publish_clock(bag_ns)`` gets the /clock ticks.

    Args:
        lo: bag time (ns) of the window's start: wall offset 0.
        rate: playback speed factor (> 0): 2 plays twice as fast.
        clock_hz: /clock ticks per wall second between messages (0: only the ticks at messages).
        loops: how many times to play the window (None: until interrupted).
        now / sleep: the wall clock (seconds) and how to wait, for tests.
        stats: filled in place (so an interrupted replay still reports); returned.
    """
    if rate <= 0:
        raise ValueError(f"--rate must be > 0, got {rate}")
    if clock_hz < 0:
        raise ValueError(f"--clock-hz must be >= 0, got {clock_hz}")
    stats = stats if stats is not None else PlayStats()
    period = 1.0 / clock_hz if clock_hz > 0 else None
    started = now()

    def tick(bag_ns: int) -> None:
        publish_clock(bag_ns)
        stats.clock_ticks += 1

    try:
        _play_loops(records, prelude, lo, publish, tick, rate, period, loops, now, sleep, stats)
    finally:  # also when interrupted
        stats.wall_s = now() - started
    return stats


def _play_loops(records, prelude, lo, publish, tick, rate, period, loops, now, sleep, stats) -> None:
    """The loops of :func:`play` (its arguments; ``tick(bag_ns)`` publishes one /clock)."""
    while loops is None or stats.loops < loops:
        t0 = now()
        tick(lo)
        for rec in prelude:
            publish(rec)
            stats.published[rec.topic] = stats.published.get(rec.topic, 0) + 1
        next_tick = t0 + period if period else None
        last_ns = lo
        for rec in records():
            due = t0 + (rec.time_ns - lo) / 1e9 / rate
            while next_tick is not None and next_tick < due:
                wait = next_tick - now()
                if wait > 0:
                    sleep(wait)
                tick(lo + round((next_tick - t0) * rate * 1e9))
                next_tick = max(next_tick + period, now())  # a replay that fell behind does not burst
            wait = due - now()
            if wait > 0:
                sleep(wait)
            tick(rec.time_ns)
            publish(rec)
            late = max(0.0, (now() - due) * 1e3)
            stats.late_ms.append(late)
            stats.late_max_ms = max(stats.late_max_ms, late)
            stats.published[rec.topic] = stats.published.get(rec.topic, 0) + 1
            last_ns = rec.time_ns
        stats.loops += 1
        stats.bag_s += (last_ns - lo) / 1e9


def message_class(msgtype: str):
    """The rclpy message class of ``pkg/msg/Name`` (ImportError when the package is missing)."""
    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class RosOutputs:
    """The rclpy side of a replay: its own context and node (``o2o_replay``), one publisher per
    :class:`Topic` and one for /clock.  ``domain_id``: ROS domain (default: ROS_DOMAIN_ID)."""

    def __init__(self, topics: list[Topic], node_name: str = "o2o_replay",
                 domain_id: int | None = None):
        import rclpy
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context, domain_id=domain_id)
        self.node = Node(node_name, context=self.context)
        self._clock_msg = Clock()
        self._clock_pub = self.node.create_publisher(
            Clock, CLOCK_TOPIC, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
        self.publishers: dict[str, object] = {}
        for t in topics:
            qos = QoSProfile(depth=t.depth, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=(DurabilityPolicy.TRANSIENT_LOCAL if t.latched
                                         else DurabilityPolicy.VOLATILE))
            self.publishers[t.name] = self.node.create_publisher(message_class(t.msgtype), t.out, qos)

    def publish(self, rec: bagio.BagRecord) -> None:
        """Send ``rec``'s recorded CDR bytes on its topic (no deserialization)."""
        self.publishers[rec.topic].publish(rec.data)

    def publish_clock(self, bag_ns: int) -> None:
        self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(int(bag_ns), 1_000_000_000)
        self._clock_pub.publish(self._clock_msg)

    def wait_for_subscribers(self, names: Iterable[str], timeout: float) -> list[str]:
        """Wait up to ``timeout`` s until each bag topic of ``names`` has a matched subscriber
        -> the ones still without one."""
        end = time.monotonic() + timeout
        while True:
            missing = [n for n in names if self.publishers[n].get_subscription_count() == 0]
            if not missing or time.monotonic() >= end:
                return missing
            time.sleep(0.05)

    def close(self, ack_timeout_s: float = 5.0) -> None:
        """Wait (up to ``ack_timeout_s`` each) until reliable readers have every message, then
        shut down: a replay that exits at once could take its last messages with it."""
        from rclpy.duration import Duration

        for pub in self.publishers.values():
            pub.wait_for_all_acked(Duration(seconds=ack_timeout_s))
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)


def replay(path, object_topic: str = "auto", remaps: dict[str, str] | None = None,
           rate: float = 1.0, start_s: float = 0.0, duration_s: float | None = None,
           loops: int | None = 1, clock_hz: float = 100.0, wait_subscribers_s: float = 0.0,
           domain_id: int | None = None, log: Callable[[str], None] = print) -> PlayStats:
    """Replay the bag at ``path`` into ROS 2 (see the module docstring) -> its :class:`PlayStats`.

    ``object_topic``: the acting-object cloud's bag topic (``auto``: the PointCloud2 topic named
    ``.../object_cloud``; ``""``: none), latched.  ``wait_subscribers_s``: first wait that long
    at most for every cloud topic to have a subscriber.
    """
    info = bagio.info(path)
    obj = bagio.pick_cloud_topic(info, object_topic, "object_cloud")
    topics = plan_topics(info, obj, remaps)
    if not topics:
        raise bagio.BagError(f"{path} has no PointCloud2, /tf or /tf_static topic to replay")
    lo, hi = bagio.window(info, start_s, duration_s)
    names = [t.name for t in topics]
    prelude = bagio.prelude(path, lo, keep_all=[n for n in names if n == "/tf_static"],
                            keep_last=[obj] if obj else [])
    outs = RosOutputs(topics, domain_id=domain_id)
    stats = PlayStats()
    try:
        log("replay: " + ", ".join(f"{t.name}" + (f" -> {t.out}" if t.out != t.name else "")
                                   + (" (latched)" if t.latched else "") for t in topics)
            + f"; {(min(hi, info.end_ns) - lo) / 1e9:.2f} s of bag at rate {rate:g}")
        if wait_subscribers_s > 0:
            missing = outs.wait_for_subscribers([t.name for t in topics
                                                 if t.msgtype == bagio.POINTCLOUD2], wait_subscribers_s)
            if missing:
                log(f"replay: no subscriber after {wait_subscribers_s:g} s on {', '.join(missing)}; "
                    "playing anyway")
        play(lambda: bagio.read(path, names, lo, hi), prelude, lo, outs.publish, outs.publish_clock,
             rate=rate, clock_hz=clock_hz, loops=loops, stats=stats)
    except KeyboardInterrupt:  # Ctrl-C: how a --loop replay ends
        stats.interrupted = True
    finally:
        outs.close()
    return stats
