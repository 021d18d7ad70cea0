"""Articulated assets from a URDF (PartNet-Mobility models, user URDFs).

The URDF stays the user's file (full variant); the collision-only variant is written to
the cache with concave collision meshes replaced by cached coacd pieces.  The model is
brought into the object frame by a root transform (up axis -> +z, front -> +x, footprint
centred, bottom at 0 at the closed pose) and a uniform scale (the category's size range,
or the file's own units with ``keep_units``).  Closed pose = every joint at its lower
limit.  Roles per link come from ``roles`` (e.g. PartNet's semantics.txt) or the joint
type (prismatic: drawer, revolute: door, others: body).
"""

from __future__ import annotations

from pathlib import Path

from ..asset import Asset, PartInfo
from .coacd_cache import file_digest
from .frames import normalizing_transform, orientation
from .real_items import target_size
from .urdf_model import merged_visual, parse_urdf, write_collision_only

ROLE_BY_JOINT = {"prismatic": "drawer", "revolute": "door", "continuous": "door"}


def articulated_from_urdf(urdf_path, category: str, index: int, seed: int, source: str, cache_dir,
                          up: str = "z", front: str = "+x", size: float | None = None,
                          keep_units: bool = False, roles: dict[str, str] | None = None,
                          density: float = 500.0) -> Asset:
    """An articulated :class:`Asset` whose physics come from ``urdf_path``."""
    urdf_path = Path(urdf_path).resolve()
    model = parse_urdf(urdf_path)
    movable = model.movable_joints()
    closed = {j.name: j.limits[0] for j in movable}
    merged = merged_visual(model, closed)
    largest = None if keep_units else target_size(category, index, seed, size)
    T, s0 = normalizing_transform(merged.vertices, orientation(up, front), largest)
    roles = dict(roles or {})
    joint_of = {j.child: j for j in model.joints}
    parts = []
    for link in model.links:
        j = joint_of.get(link)
        is_movable = j is not None and j in movable
        role = roles.get(link) or (ROLE_BY_JOINT.get(j.joint_type, "body") if is_movable else "body")
        jtype = None
        if is_movable:
            jtype = "prismatic" if j.joint_type == "prismatic" else "revolute"
        limits = (j.limits[0] * (s0 if jtype == "prismatic" else 1.0),
                  j.limits[1] * (s0 if jtype == "prismatic" else 1.0)) if is_movable else (0.0, 0.0)
        parts.append(PartInfo(link, j.name if is_movable else None, role, jtype, limits,
                              limits[0] if is_movable else 0.0, ()))
    parts.sort(key=lambda p: p.link != model.root)          # root first
    link_meshes = {}
    for name, meshes in model.link_meshes("visual").items():
        link_meshes[name] = [m.copy().apply_scale(s0) for m in meshes]
    size_vec = (merged.copy().apply_scale(s0).apply_transform(T)).extents
    digest = file_digest(urdf_path)[:16]
    cache_dir = Path(cache_dir)

    def urdf_factory(collision_only: bool) -> Path:
        if not collision_only:
            return urdf_path
        return write_collision_only(model, cache_dir / "real" / digest / f"{urdf_path.stem}_collision.urdf",
                                    cache_dir)

    def fk(qpos=None):
        q = dict(closed)
        for p in parts:                     # qpos is in scaled units for prismatic joints
            if p.joint is not None and qpos and p.joint in qpos:
                q[p.joint] = qpos[p.joint] / (s0 if p.joint_type == "prismatic" else 1.0)
        out = {}
        for name, M in model.link_transforms(q).items():
            M = M.copy()
            M[:3, 3] *= s0
            out[name] = T @ M
        return out

    return Asset(category, int(index), int(seed), source, "articulated", density=float(density),
                 cache_dir=cache_dir, real_parts=parts, real_link_meshes=link_meshes,
                 urdf_factory=urdf_factory, root_transform=T, real_fk=fk,
                 meta={"urdf": str(urdf_path), "urdf_scale": s0, "size": [float(v) for v in size_vec],
                       "up": up, "front": front})
