"""A small recorded bag for the replay tests, written with the project's writer
(o2o_afford_ros.tools.bag.write, rosbags underneath) from messages built without ROS.

The bag (:func:`record`): ``/tf_static`` (base_link -> camera), ``/object_cloud`` (the acting
object), ``/tf`` (odom -> base_link, moving) and ``/scene_cloud`` clouds, in base_link (z up)
or in the tilted camera's frame; each scene's header stamp 30 ms before its bag time, at a
fixed past epoch (so a node on wall time would see clouds years old).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from o2o_afford_ros.tools import bag as bagio

EPOCH_NS = 1_700_000_000 * 1_000_000_000
#: /tf_static base_link -> camera: 1.2 m up, pitched 45 degrees about y (x y z, quaternion xyzw,
#: and as x y z roll pitch yaw, the node's input_to_gravity convention)
CAMERA_XYZ = (0.1, 0.0, 1.2)
CAMERA_QUAT = (0.0, float(np.sin(np.pi / 8)), 0.0, float(np.cos(np.pi / 8)))
CAMERA_XYZ_RPY = [0.1, 0.0, 1.2, 0.0, float(np.pi / 4), 0.0]
STAMP_LAG_NS = 30_000_000  # header stamp = bag time - 30 ms (capture before recording)


def _store():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _header(stamp_ns: int, frame_id: str):
    t = _store().types
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                    frame_id=frame_id)


def cloud_cdr(xyz: np.ndarray, frame_id: str, stamp_ns: int) -> bytes:
    """CDR bytes of a float32 x, y, z PointCloud2 of ``xyz`` [n, 3]."""
    t = _store().types
    field = t["sensor_msgs/msg/PointField"]
    fields = [field(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")]
    data = np.ascontiguousarray(xyz, dtype="<f4").view(np.uint8).reshape(-1)
    msg = t[bagio.POINTCLOUD2](header=_header(stamp_ns, frame_id), height=1, width=len(xyz),
                               fields=fields, is_bigendian=False, point_step=12,
                               row_step=12 * len(xyz), data=data, is_dense=True)
    return bagio.serialize(msg, bagio.POINTCLOUD2)


def tf_cdr(transforms: list[tuple[str, str, int, tuple, tuple]]) -> bytes:
    """CDR bytes of a TFMessage of (parent, child, stamp_ns, xyz, quaternion xyzw) items."""
    t = _store().types
    items = []
    for parent, child, stamp_ns, xyz, q in transforms:
        tr = t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
            rotation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))
        items.append(t["geometry_msgs/msg/TransformStamped"](
            header=_header(stamp_ns, parent), child_frame_id=child, transform=tr))
    return bagio.serialize(t[bagio.TFMESSAGE](transforms=items), bagio.TFMESSAGE)


def table_scene(rng, n: int = 1500) -> np.ndarray:
    """A table top at z = 0.7 with two boxes on it, [n, 3] f32 (z up, metres)."""
    top = np.c_[rng.uniform(-0.4, 0.4, (n, 2)), np.full((n, 1), 0.7)]
    box = rng.random(n) < 0.2
    top[box, 2] = 0.7 + rng.uniform(0, 0.15, box.sum())
    top[box, 0] = np.where(rng.random(box.sum()) < 0.5, -0.1, 0.2)
    return top.astype(np.float32)


@dataclass
class RecordedBag:
    """A bag written by :func:`record`: ``path``, the scene clouds' bag times and header stamps
    (ns), the object cloud's bag time, the /tf and /tf_static counts and the scene points
    (in the clouds' frame)."""

    path: Path
    scene_times: list[int]
    scene_stamps: list[int]
    object_time: int
    n_tf: int
    n_tf_static: int
    scenes: list[np.ndarray]


def to_camera(xyz_base: np.ndarray) -> np.ndarray:
    """Points [n, 3] in base_link -> the same points in the camera frame (f32)."""
    from o2o_core.geometry.frames import transform_from_xyz_rpy

    t = transform_from_xyz_rpy(CAMERA_XYZ_RPY)
    return ((xyz_base.astype(np.float64) - t[:3, 3]) @ t[:3, :3]).astype(np.float32)


def record(path: Path, storage: str = "mcap", scene_at_s=(0.5, 2.0, 3.5, 5.0),
           object_at_s: float = 0.05, n_points: int = 1500, seed: int = 0,
           frame: str = "base_link") -> RecordedBag:
    """Write the test bag at ``path`` (a new rosbag2 folder): scene clouds at ``scene_at_s``
    seconds, the object cloud at ``object_at_s``, /tf_static at 0 and /tf every 0.5 s.
    ``frame``: base_link (z up) or camera (the clouds as the tilted camera sees them)."""
    rng = np.random.default_rng(seed)
    move = to_camera if frame == "camera" else (lambda xyz: xyz)
    records = [bagio.BagRecord("/tf_static", bagio.TFMESSAGE, EPOCH_NS, tf_cdr(
        [("base_link", "camera", EPOCH_NS, CAMERA_XYZ, CAMERA_QUAT)]))]
    obj_ns = EPOCH_NS + round(object_at_s * 1e9)
    obj = rng.uniform(-0.04, 0.04, (200, 3)).astype(np.float32)
    records.append(bagio.BagRecord("/object_cloud", bagio.POINTCLOUD2, obj_ns,
                                   cloud_cdr(move(obj), frame, obj_ns - STAMP_LAG_NS)))
    end_s = max(max(scene_at_s), object_at_s)
    tf_times = [EPOCH_NS + round(s * 1e9) for s in np.arange(0.1, end_s + 0.01, 0.5)]
    for i, t in enumerate(tf_times):
        records.append(bagio.BagRecord("/tf", bagio.TFMESSAGE, t, tf_cdr(
            [("odom", "base_link", t, (0.01 * i, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))])))
    scenes, times, stamps = [], [], []
    for s in scene_at_s:
        t = EPOCH_NS + round(s * 1e9)
        xyz = move(table_scene(rng, n_points))
        records.append(bagio.BagRecord("/scene_cloud", bagio.POINTCLOUD2, t,
                                       cloud_cdr(xyz, frame, t - STAMP_LAG_NS)))
        scenes.append(xyz)
        times.append(t)
        stamps.append(t - STAMP_LAG_NS)
    records.sort(key=lambda r: r.time_ns)
    bagio.write(path, records, storage)
    return RecordedBag(Path(path), times, stamps, obj_ns, len(tf_times), 1, scenes)
