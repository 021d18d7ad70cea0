"""The acting object: its complete cloud and its start pose.

The acting object is held with orientation R (a yaw about world z, or a settled
orientation in stacking) and uniform scale s.  Its world points are ``R (s v) + t`` for
object-frame vertices v.  The task offset r_T(O) is defined on the axis-aligned box of
the object **in cambase** (o2o_core.tasks), so the start translation t is chosen so that
this box's centre lands on ``p + r_T(O)``.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from o2o_core.geometry.boxes import box_center_and_size, box_centred
from o2o_core.geometry.rotations import quat_wxyz_to_matrix, yaw_to_quat_wxyz
from o2o_core.geometry.surface import SurfaceSampler


def _rotation(orientation) -> np.ndarray:
    """Yaw (float, radians about z) or wxyz quaternion [4] -> [3, 3]."""
    if np.ndim(orientation) == 0:
        return quat_wxyz_to_matrix(yaw_to_quat_wxyz(float(orientation)))
    return quat_wxyz_to_matrix(orientation)


def collision_vertices(asset, scale: float) -> np.ndarray:
    """[v, 3] all collision-part vertices of an item, object frame, scaled."""
    if not asset.collision_parts:
        raise ValueError(f"asset {asset.name} has no collision parts")
    return np.concatenate([np.asarray(p.vertices, dtype=np.float64) for p in asset.collision_parts]) * scale


def cambase_box(asset, orientation, scale: float, cambase2world: np.ndarray):
    """Box of the held object in cambase, about the object origin: (centre [3], size [3]).

    The centre is relative to the object's origin (translation not applied).
    """
    rot_cb = np.asarray(cambase2world, dtype=np.float64)[:3, :3].T @ _rotation(orientation)
    return box_center_and_size(collision_vertices(asset, scale) @ rot_cb.T)


#: Per-asset surface samplers kept in memory (most recently used).
_SAMPLER_CACHE_SIZE = 512
_samplers: OrderedDict[tuple, SurfaceSampler] = OrderedDict()


def _surface_sampler(asset) -> SurfaceSampler:
    """The area-weighted sampler of an item's collision parts (object frame), cached per asset."""
    key = (asset.source, asset.category, asset.index, asset.seed)
    hit = _samplers.get(key)
    if hit is not None:
        _samplers.move_to_end(key)
        return hit
    if not asset.collision_parts:
        raise ValueError(f"asset {asset.name} has no collision parts")
    tris = np.concatenate([np.asarray(p.triangles, dtype=np.float64) for p in asset.collision_parts])
    _samplers[key] = SurfaceSampler(tris)
    while len(_samplers) > _SAMPLER_CACHE_SIZE:
        _samplers.popitem(last=False)
    return _samplers[key]


def acting_cloud(asset, orientation, scale: float, cambase2world: np.ndarray, count: int,
                 rng: np.random.Generator) -> np.ndarray:
    """[count, 3] float32 surface samples of the collision geometry, cambase, box-centred.

    Area-weighted uniform samples over the collision parts' triangles (drawn with ``rng``,
    o2o_core.geometry.surface); orientation (yaw or quaternion) and scale are applied, so the cloud
    looks as the object is held relative to the camera.
    """
    if count <= 0:
        raise ValueError(f"object point count must be positive, got {count}")
    pts = _surface_sampler(asset).sample(int(count), rng)
    rot_cb = np.asarray(cambase2world, dtype=np.float64)[:3, :3].T @ _rotation(orientation)
    pts = (pts * scale) @ rot_cb.T
    return box_centred(pts).astype(np.float32)


def start_root_pose(task_spec, asset, orientation, scale: float, point_world,
                    cambase2world: np.ndarray):
    """World pose of the acting object at the start: its cambase box centre at p + r_T(O).

    Returns (position [3], quaternion wxyz [4]) for the object's root.
    """
    c2w = np.asarray(cambase2world, dtype=np.float64)
    centre_cb, size_cb = cambase_box(asset, orientation, scale, c2w)
    point_cb = c2w[:3, :3].T @ (np.asarray(point_world, dtype=np.float64) - c2w[:3, 3])
    target_cb = task_spec.start_center(point_cb, size_cb)
    position = c2w[:3, :3] @ (target_cb - centre_cb) + c2w[:3, 3]
    quat = yaw_to_quat_wxyz(float(orientation)) if np.ndim(orientation) == 0 else np.asarray(orientation, float)
    return position, quat


def spawn_item(scene, asset, position, quat, scale: float, name: str, kinematic: bool = False):
    """Load an item into ``scene`` at a world pose and name its entity."""
    import sapien

    from sim_datagen.physics import load_item

    entity = load_item(scene, asset, sapien.Pose(np.asarray(position, dtype=np.float32),
                                                 np.asarray(quat, dtype=np.float32)),
                       scale=scale, kinematic=kinematic)
    entity.set_name(name)
    return entity


def pose_dict(entity) -> dict:
    """JSON-able world pose of an entity: {'p': [3], 'q': [4] wxyz}."""
    pose = entity.pose
    return {"p": [float(v) for v in pose.p], "q": [float(v) for v in pose.q]}
