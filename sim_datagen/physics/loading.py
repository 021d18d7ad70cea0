"""Put assets into a physics-only SAPIEN scene (collision shapes only; no Vulkan needed).

Items become one rigid body with one convex shape per collision piece, mass and inertia
from the asset's uniform density.  Procedural articulated assets are built straight from
their spec (box shapes per link, joints with the spec's limits, fixed base); assets from
a user's URDF load through SAPIEN's URDF loader from the collision-only variant.

Poses are ``sapien.Pose`` of the object frame (z up, bottom at z = 0) in the world.
"""

from __future__ import annotations

import numpy as np

from . import mesh_registry

#: Joint friction and damping of drawers and doors (so they do not swing freely).
JOINT_FRICTION = 0.0
JOINT_DAMPING = 5.0


def _check_scale(scale: float) -> float:
    scale = float(scale)
    if not np.isfinite(scale) or scale <= 0:
        raise ValueError(f"scale must be a positive number, got {scale}")
    return scale


def load_item(scene, asset, pose=None, scale: float = 1.0, fixed: bool = False,
              kinematic: bool = False, name: str | None = None):
    """Add an item asset as a rigid body -> ``sapien.Entity``.

    ``fixed``: a static body; ``kinematic``: a kinematic dynamic body (moved by setting
    its pose); otherwise dynamic with the asset's density.
    """
    import sapien
    if asset.kind != "item":
        raise ValueError(f"load_item needs an item asset; {asset.name} is {asset.kind}")
    scale = _check_scale(scale)
    material = sapien.physx.get_default_material()
    if fixed:
        body = sapien.physx.PhysxRigidStaticComponent()
    else:
        body = sapien.physx.PhysxRigidDynamicComponent()
    scale3 = np.full(3, scale, dtype=np.float32)
    for part in asset.collision_parts:
        shape = sapien.physx.PhysxCollisionShapeConvexMesh(
            np.asarray(part.vertices, dtype=np.float32), scale3, material)
        shape.set_density(float(asset.density))
        body.attach(shape)
    if kinematic and not fixed:
        body.set_kinematic(True)
    entity = sapien.Entity()
    entity.name = name or asset.name
    entity.add_component(body)
    entity.set_pose(pose if pose is not None else sapien.Pose())
    scene.add_entity(entity)
    mesh_registry.register(entity, [asset.visual_mesh], scale)
    return entity


def _axis_quat(axis) -> np.ndarray:
    """wxyz quaternion turning +x onto the unit vector ``axis`` (SAPIEN joints act along x)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    x = np.array([1.0, 0.0, 0.0])
    d = float(np.dot(x, a))
    if d > 1 - 1e-9:
        return np.array([1.0, 0.0, 0.0, 0.0])
    if d < -1 + 1e-9:
        return np.array([0.0, 0.0, 0.0, 1.0])     # 180 deg about z
    v = np.cross(x, a)
    q = np.array([1.0 + d, *v])
    return q / np.linalg.norm(q)


def load_articulated(scene, asset, pose=None, scale: float = 1.0, name: str | None = None):
    """Add an articulated asset with a fixed base -> ``sapien.physx.PhysxArticulation``.

    Links keep the spec's names; joints are named ``<link>_joint``.  Joint positions start
    at the closed position; no drives are set (see :mod:`sim_datagen.physics.drives`).
    """
    import sapien
    if asset.kind != "articulated":
        raise ValueError(f"load_articulated needs an articulated asset; {asset.name} is an item")
    scale = _check_scale(scale)
    pose = pose if pose is not None else sapien.Pose()
    if asset.spec is None:
        return _load_urdf(scene, asset, pose, scale)
    spec = asset.spec.scaled(scale)
    builder = scene.create_articulation_builder()
    builders = {}
    material = sapien.physx.get_default_material()
    for link in spec.links:
        joint = spec.joint_of(link.name)
        parent = builders[joint.parent] if joint is not None else None
        lb = builder.create_link_builder(parent)
        lb.set_name(link.name)
        for b in link.boxes:
            lb.add_box_collision(sapien.Pose(list(b.center)), [v / 2 for v in b.size], material,
                                 float(asset.density))
        if joint is not None:
            q = _axis_quat(joint.axis)
            limits = [[float(joint.limits[0]), float(joint.limits[1])]] if joint.joint_type != "fixed" else []
            lb.set_joint_name(joint.name)
            lb.set_joint_properties(joint.joint_type, limits, sapien.Pose(list(joint.origin), q),
                                    sapien.Pose([0, 0, 0], q), friction=JOINT_FRICTION,
                                    damping=JOINT_DAMPING)
        builders[link.name] = lb
    builder.set_initial_pose(pose)
    art = builder.build(fix_root_link=True)
    art.name = name or asset.name
    meshes = {l.name: l.visual_meshes() for l in spec.links}
    for link in art.links:
        mesh_registry.register(link.entity, meshes.get(link.name, []), 1.0)
    closed = {j.name: j.closed_qpos for j in spec.movable_joints()}
    if art.dof:
        art.set_qpos(np.asarray([closed.get(j.name, 0.0) for j in art.active_joints], dtype=np.float32))
    return art


def _load_urdf(scene, asset, pose, scale: float):
    """Real-data articulated assets: SAPIEN's URDF loader on the collision-only variant."""
    import sapien
    loader = scene.create_urdf_loader()
    loader.fix_root_link = True
    loader.scale = scale * float(asset.meta.get("urdf_scale", 1.0))
    loader.load_multiple_collisions_from_file = True
    art = loader.load(str(asset.urdf_collision_only_path))
    if art is None:
        raise ValueError(f"SAPIEN could not load {asset.urdf_collision_only_path}")
    root = np.eye(4) if asset.root_transform is None else np.array(asset.root_transform, dtype=np.float64)
    root[:3, 3] *= scale
    art.set_root_pose(pose * sapien.Pose(root))
    closed = {p.joint: p.closed_qpos for p in asset.parts if p.joint is not None}
    if art.dof:
        art.set_qpos(np.asarray([closed.get(j.name, 0.0) for j in art.active_joints], dtype=np.float32))
    link_meshes = asset.link_meshes()
    for link in art.links:
        mesh_registry.register(link.entity, link_meshes.get(link.name, []), scale)
    return art
