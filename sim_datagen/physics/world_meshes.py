"""World-frame meshes of loaded actors and articulations (what a camera ray-casts)."""

from __future__ import annotations

import numpy as np
import trimesh

from . import mesh_registry


def _pose_matrix(pose) -> np.ndarray:
    return np.asarray(pose.to_transformation_matrix(), dtype=np.float64)


def _shape_meshes(component) -> list[trimesh.Trimesh]:
    """Fallback for entities the loaders did not record: meshes of the collision shapes."""
    import sapien
    out = []
    for shape in component.collision_shapes:
        local = _pose_matrix(shape.local_pose)
        if isinstance(shape, sapien.physx.PhysxCollisionShapeBox):
            mesh = trimesh.creation.box(extents=2 * np.asarray(shape.half_size, float))
        elif isinstance(shape, (sapien.physx.PhysxCollisionShapeConvexMesh,
                                sapien.physx.PhysxCollisionShapeTriangleMesh)):
            verts = np.asarray(shape.vertices, float) * np.asarray(shape.scale, float)
            mesh = trimesh.Trimesh(verts, np.asarray(shape.triangles), process=False)
        else:
            continue                       # planes (ground) and other analytic shapes
        mesh.apply_transform(local)
        out.append(mesh)
    return out


def _entity_meshes(entity) -> list[tuple[trimesh.Trimesh, str]]:
    import sapien
    entry = mesh_registry.lookup(entity)
    world = _pose_matrix(entity.pose)
    if entry is not None:
        meshes, scale = entry
        if scale != 1.0:
            world = world @ np.diag([scale, scale, scale, 1.0])
    else:
        component = entity.find_component_by_type(sapien.physx.PhysxRigidBaseComponent)
        meshes = _shape_meshes(component) if component is not None else []
    R, t = world[:3, :3], world[:3, 3]
    # new meshes from transformed arrays: much cheaper than Trimesh.copy() + apply_transform
    return [(trimesh.Trimesh(np.asarray(m.vertices) @ R.T + t, np.asarray(m.faces), process=False), entity.name)
            for m in meshes]


def entity_world_meshes(obj) -> list[tuple[trimesh.Trimesh, str]]:
    """``[(mesh in the world frame, actor or link name), ...]`` at the current pose.

    ``obj``: a ``sapien.Entity`` (item) or a ``sapien.physx.PhysxArticulation`` (one entry
    per visual mesh of every link).
    """
    import sapien
    if isinstance(obj, sapien.physx.PhysxArticulation):
        out = []
        for link in obj.links:
            out += _entity_meshes(link.entity)
        return out
    if isinstance(obj, sapien.Entity):
        return _entity_meshes(obj)
    raise ValueError(f"entity_world_meshes needs a sapien.Entity or PhysxArticulation, got {type(obj).__name__}")
