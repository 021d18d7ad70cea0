"""rosbag2 recordings without ROS: open, pick the topics, read raw CDR messages, write a bag.

Read and written with the ``rosbags`` package (pure Python, no rosbag2 install): a rosbag2
folder (``metadata.yaml`` + sqlite3 ``.db3`` or ``.mcap`` storage) or a single ``.mcap`` file.
Messages stay in their recorded CDR bytes (what a publisher sends on the wire); only
:func:`deserialize` turns one into a message object (rosbags' own dataclasses, with the
attributes of the ROS message, so :mod:`o2o_afford_ros.pointcloud2` reads a PointCloud2).

Times are integers in nanoseconds: a message's *bag time* is when the recorder received it
(rosbag2's timestamp; what ``/clock`` carries on replay), not its header stamp.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
TFMESSAGE = "tf2_msgs/msg/TFMessage"
TF_TOPICS = ("/tf", "/tf_static")
#: Bag time past any message: the open end of a window.
END = 2**63 - 1


@dataclass(frozen=True)
class BagRecord:
    """One message of a bag: ``topic``, ``msgtype`` (``pkg/msg/Name``), ``time_ns`` (bag time)
    and ``data`` (its CDR bytes, encapsulation header included)."""

    topic: str
    msgtype: str
    time_ns: int
    data: bytes


@dataclass(frozen=True)
class BagInfo:
    """What a bag holds: ``topics`` {name: (msgtype, message count)}, ``start_ns`` / ``end_ns``
    (bag times of its first and last message) and ``path``."""

    path: Path
    topics: dict[str, tuple[str, int]]
    start_ns: int
    end_ns: int

    def clouds(self) -> list[str]:
        """Names of the topics of type sensor_msgs/msg/PointCloud2, sorted."""
        return sorted(t for t, (kind, _) in self.topics.items() if kind == POINTCLOUD2)


class BagError(ValueError):
    """A bag that cannot be used as asked (missing, unreadable, no such topic)."""


def _reader(path: Path):
    from rosbags.rosbag2 import Reader

    path = Path(path)
    if not path.exists():
        raise BagError(f"no such bag: {path}")
    if path.is_file() and path.suffix != ".mcap":
        raise BagError(f"{path}: a bag is a rosbag2 folder or a .mcap file")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # rosbags raises its own errors (ReaderError, yaml, sqlite)
        raise BagError(f"cannot read bag {path}: {exc}") from None
    return reader


def info(path: str | Path) -> BagInfo:
    """The topics and time span of the bag at ``path``; :class:`BagError` when unreadable."""
    reader = _reader(Path(path))
    try:
        topics = {name: (t.msgtype or "?", int(t.msgcount)) for name, t in reader.topics.items()}
        count = int(reader.message_count)
        start = int(reader.start_time) if count else 0
        end = int(reader.end_time) if count else 0
    finally:
        reader.close()
    # rosbags' end_time is one past the last message's time
    return BagInfo(Path(path), topics, start, max(start, end - 1) if count else 0)


def pick_cloud_topic(bag: BagInfo, wanted: str, role: str, exclude: Iterable[str] = ()) -> str | None:
    """The bag topic that carries the ``role`` cloud (``scene_cloud`` or ``object_cloud``).

    ``wanted``: a topic name (must be a PointCloud2 topic of the bag), ``""`` for none, or
    ``"auto"``: the one PointCloud2 topic whose last name part is ``role``; for the scene,
    else the only PointCloud2 topic not in ``exclude``.  ``None`` when auto finds none.
    """
    clouds = bag.clouds()
    if wanted == "":
        return None
    if wanted != "auto":
        if wanted not in bag.topics:
            raise BagError(f"{bag.path} has no topic {wanted!r} (its topics: {', '.join(sorted(bag.topics))})")
        if bag.topics[wanted][0] != POINTCLOUD2:
            raise BagError(f"topic {wanted!r} is {bag.topics[wanted][0]}, not {POINTCLOUD2}")
        return wanted
    named = [t for t in clouds if t.rsplit("/", 1)[-1] == role]
    if len(named) == 1:
        return named[0]
    if len(named) > 1:
        raise BagError(f"several {role} topics in {bag.path} ({', '.join(named)}): name one")
    rest = [t for t in clouds if t not in set(exclude)]
    if role == "scene_cloud" and len(rest) == 1:
        return rest[0]
    return None


def window(bag: BagInfo, start_s: float = 0.0, duration_s: float | None = None) -> tuple[int, int]:
    """Bag-time bounds [lo, hi] (ns, inclusive) of ``duration_s`` seconds from ``start_s``
    seconds after the bag's first message (``None``: to the end, ``hi`` = :data:`END`)."""
    if start_s < 0 or (duration_s is not None and duration_s <= 0):
        raise BagError(f"--start must be >= 0 and --duration > 0 (got {start_s}, {duration_s})")
    lo = bag.start_ns + round(start_s * 1e9)
    hi = END if duration_s is None else lo + round(duration_s * 1e9)
    if lo > bag.end_ns:
        raise BagError(f"--start {start_s} s is past the bag's end "
                       f"({(bag.end_ns - bag.start_ns) / 1e9:.3f} s)")
    return lo, hi


def read(path: str | Path, topics: Iterable[str], lo: int | None = None,
         hi: int | None = None) -> Iterator[BagRecord]:
    """The messages of ``topics`` with bag time in [lo, hi] (ns; None: open), in bag-time order."""
    wanted = set(topics)
    reader = _reader(Path(path))
    try:
        connections = [c for c in reader.connections if c.topic in wanted]
        if not connections:
            return
        stop = None if hi is None or hi >= END else hi + 1  # rosbags' stop is exclusive
        for conn, time_ns, data in reader.messages(connections=connections, start=lo, stop=stop):
            yield BagRecord(conn.topic, conn.msgtype, int(time_ns),
                            data if isinstance(data, bytes) else bytes(data))
    finally:
        reader.close()


def prelude(path: str | Path, lo: int, keep_all: Iterable[str] = (),
            keep_last: Iterable[str] = ()) -> list[BagRecord]:
    """What a replay that starts at bag time ``lo`` must still deliver from before it: every
    message of the ``keep_all`` topics (``/tf_static``: static transforms stay valid) and the
    last message of each ``keep_last`` topic (a latched acting-object cloud), in bag-time order.
    Empty when ``lo`` is the bag's first message time."""
    keep_all, keep_last = set(keep_all), set(keep_last)
    kept: list[BagRecord] = []
    last: dict[str, BagRecord] = {}
    if lo <= 0:
        return kept
    for rec in read(path, keep_all | keep_last, None, lo - 1):
        if rec.topic in keep_all:
            kept.append(rec)
        else:
            last[rec.topic] = rec
    return sorted(kept + list(last.values()), key=lambda r: r.time_ns)


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def deserialize(record: BagRecord):
    """The message of ``record`` as a rosbags dataclass (same field names as the ROS message;
    a PointCloud2's ``data`` is a uint8 numpy array).  No ROS needed."""
    return _typestore().deserialize_cdr(record.data, record.msgtype)


def serialize(msg, msgtype: str) -> bytes:
    """CDR bytes of a rosbags dataclass ``msg`` of ``msgtype`` (the inverse of :func:`deserialize`)."""
    return bytes(_typestore().serialize_cdr(msg, msgtype))


def write(path: str | Path, records: Iterable[BagRecord], storage: str = "mcap") -> Path:
    """Write ``records`` as a new rosbag2 folder at ``path`` (``storage``: ``mcap`` or ``sqlite3``;
    format version 9, what ROS 2 Jazzy records) -> ``path``.  Every msgtype must be in
    rosbags' ROS 2 Jazzy type store (the standard interfaces: sensor_msgs, tf2_msgs, ...)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
    if storage not in plugins:
        raise BagError(f"storage must be one of {', '.join(plugins)}, got {storage!r}")
    store = _typestore()
    connections: dict[str, object] = {}
    with Writer(Path(path), version=9, storage_plugin=plugins[storage]) as writer:
        for rec in records:
            conn = connections.get(rec.topic)
            if conn is None:
                conn = connections[rec.topic] = writer.add_connection(rec.topic, rec.msgtype,
                                                                      typestore=store)
            writer.write(conn, int(rec.time_ns), rec.data)
    return Path(path)
