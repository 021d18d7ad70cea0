"""The fixed heavy object of placement and fitting: loading, opening parts, surfaces.

World frame: the heavy object stands at the origin (its object frame: z up, bottom at
z = 0, front along +x).  Joint positions are held by joint drives at their targets
(stiffness/damping of the reference code's fitting environment), so parts stay where
they were opened while clutter and acting objects rest on them.
"""

from __future__ import annotations

import numpy as np
import trimesh

from .base import LABEL_HEAVY, LABEL_PART

JOINT_STIFFNESS = 1000.0
JOINT_DAMPING = 400.0


def load_heavy(scene, asset, scale: float = 1.0):
    """Load ``asset`` fixed at the world origin -> (articulation, {link name: label})."""
    import sapien

    from sim_datagen.physics import load_articulated

    art = load_articulated(scene, asset, sapien.Pose(), scale=scale)
    labels = {}
    movable = {p.link for p in asset.parts if p.joint is not None}
    for link in art.links:
        labels[link.name] = LABEL_PART if link.name in movable else LABEL_HEAVY
    return art, labels


def has_movable_part(asset) -> bool:
    """True when the articulated asset has a prismatic or revolute joint."""
    return any(p.joint is not None for p in asset.parts)


def load_static_heavy(scene, asset, scale: float = 1.0):
    """A heavy asset without movable parts (a table) as one static body at the origin.

    A fixed-base articulation joins PhysX's simulation islands: an object landing on it
    wakes every item resting on it, and each trial then pays for all of them until they
    fall asleep again.  A static body wakes nothing.  Same boxes, same visual meshes.
    Returns (entity, {}) -- no link labels, everything is LABEL_HEAVY.
    """
    import sapien

    from sim_datagen.physics import mesh_registry

    if asset.spec is None or has_movable_part(asset):
        raise ValueError(f"{asset.name} needs an articulation (movable parts or a URDF)")
    spec = asset.spec.scaled(float(scale))
    offsets = spec.link_offsets()
    builder = scene.create_actor_builder()
    material = sapien.physx.get_default_material()
    visuals = []
    for link in spec.links:
        off = offsets[link.name]
        for box in link.boxes:
            builder.add_box_collision(sapien.Pose((np.asarray(box.center) + off).tolist()),
                                      [v / 2 for v in box.size], material)
        for mesh in link.visual_meshes():
            visuals.append(mesh.copy().apply_translation(off))
    builder.set_physx_body_type("static")
    entity = builder.build(name=asset.name)
    mesh_registry.register(entity, visuals, 1.0)
    return entity, {}


def movable_joints(art) -> list:
    """The articulation's 1-dof joints, in qpos order."""
    return list(art.active_joints)


def closed_positions(asset, art, scale: float = 1.0) -> np.ndarray:
    """[dof] closed joint positions in qpos order (PartInfo.closed_qpos, prismatic scaled)."""
    by_joint = {p.joint: p for p in asset.parts if p.joint is not None}
    out = []
    for joint in movable_joints(art):
        part = by_joint.get(joint.name)
        if part is None:  # joint unknown to the asset's semantics: its lower limit
            out.append(float(joint.limits[0][0]))
            continue
        closed = part.closed_qpos * (scale if part.joint_type == "prismatic" else 1.0)
        out.append(float(closed))
    return np.asarray(out, dtype=np.float64)


def open_positions(art, closed: np.ndarray) -> np.ndarray:
    """[dof] the joint limit farthest from the closed position (fully open)."""
    out = []
    for joint, c in zip(movable_joints(art), closed):
        lo, hi = (float(v) for v in joint.limits[0])
        out.append(hi if abs(hi - c) >= abs(lo - c) else lo)
    return np.asarray(out, dtype=np.float64)


def closing_targets(closed: np.ndarray, opened: np.ndarray, overshoot: float) -> np.ndarray:
    """[dof] drive targets ``overshoot`` past the closed position, away from the open one.

    A drive aimed exactly at a joint limit crawls for seconds near it (PhysX's limit
    constraint resists the approach); aimed past it, the limit stops the part exactly at
    the closed position within a few hundred steps.
    """
    direction = np.sign(np.asarray(closed, dtype=np.float64) - np.asarray(opened, dtype=np.float64))
    return np.asarray(closed, dtype=np.float64) + overshoot * direction


def hold_joints(art, targets: np.ndarray, set_qpos: bool = True) -> None:
    """Set joint drives to hold ``targets`` [dof] (velocity target 0), and optionally the
    joint positions."""
    joints = movable_joints(art)
    if len(joints) != len(targets):
        raise ValueError(f"{len(joints)} joints but {len(targets)} targets")
    for joint, target in zip(joints, targets):
        joint.set_drive_property(JOINT_STIFFNESS, JOINT_DAMPING)
        joint.set_drive_target(float(target))
        joint.set_drive_velocity_target(0.0)
    if set_qpos and len(joints):
        art.set_qpos(np.asarray(targets, dtype=np.float32))
        art.set_qvel(np.zeros(len(joints), dtype=np.float32))


def exposed_up_samples(meshes, count: int, rng: np.random.Generator, min_clearance: float = 0.05,
                       candidates: int = 32, blockers=None) -> np.ndarray:
    """[k <= count, 3] random up-facing surface points of ``meshes`` with at least
    ``min_clearance`` of free space straight above them (no face of ``meshes`` or of
    ``blockers``, extra world meshes, closer along +z).

    Up-facing faces hidden inside geometry (a table leg's top under the table top, a tray
    bottom inside a closed drawer) have no such space; dropping an item there only produces
    a start collision.
    """
    pts = up_facing_samples(meshes, max(candidates, count), rng)
    if len(pts) == 0:
        return pts
    merged = trimesh.util.concatenate(list(meshes) + list(blockers or ()))
    origins = pts + np.array([0.0, 0.0, 1e-3])
    ups = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    hits, ray_idx, _ = merged.ray.intersects_location(origins, ups, multiple_hits=False)
    free = np.ones(len(pts), dtype=bool)
    if len(hits):
        free[ray_idx[(hits[:, 2] - origins[ray_idx, 2]) < min_clearance]] = False
    return pts[free][:count]


def up_facing_samples(meshes, count: int, rng: np.random.Generator, min_normal_z: float = 0.95,
                      max_z: float | None = None) -> np.ndarray:
    """[k <= count, 3] random points on up-facing faces of world meshes (area-weighted)."""
    pieces = []
    for mesh in meshes:
        normals = mesh.face_normals
        keep = normals[:, 2] > min_normal_z
        if max_z is not None:
            keep &= mesh.triangles_center[:, 2] < max_z
        if keep.any():
            pieces.append(mesh.submesh([np.nonzero(keep)[0]], append=True))
    if not pieces or count <= 0:
        return np.zeros((0, 3))
    merged = trimesh.util.concatenate(pieces)
    pts, _ = trimesh.sample.sample_surface(merged, int(count), seed=int(rng.integers(2**31 - 1)))
    return np.asarray(pts, dtype=np.float64)


def surface_below(meshes, xy) -> np.ndarray:
    """[1, 3] the highest point of ``meshes`` straight below world (x, y), or [0, 3] if none."""
    merged = trimesh.util.concatenate(list(meshes))
    origin = np.array([[float(xy[0]), float(xy[1]), float(merged.bounds[1][2]) + 1.0]])
    hits, _, _ = merged.ray.intersects_location(origin, np.array([[0.0, 0.0, -1.0]]))
    if len(hits) == 0:
        return np.zeros((0, 3))
    return hits[np.argmax(hits[:, 2])][None]


def world_bounds(meshes) -> np.ndarray:
    """[2, 3] axis-aligned bounds of a list of world meshes."""
    lo = np.min([m.bounds[0] for m in meshes], axis=0)
    hi = np.max([m.bounds[1] for m in meshes], axis=0)
    return np.stack([lo, hi])
