"""CPU depth camera: open3d ``RaycastingScene`` (the default backend; no GPU, no Vulkan)."""

from __future__ import annotations

import numpy as np

from .intrinsics import DepthImage, Intrinsics
from .pose import transform_directions


def render_open3d(meshes, cam2world: np.ndarray, intrinsics: Intrinsics) -> DepthImage:
    """Ray-cast ``meshes`` (list of (trimesh.Trimesh in world frame, int label)) from ``cam2world``.

    One ray per pixel centre.  Normals are the hit triangle's, flipped to face the camera.
    Returns a :class:`DepthImage` of shape [H, W].
    """
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    labels: dict[int, int] = {}      # open3d geometry id -> mesh label
    for mesh, label in meshes:
        if len(mesh.faces) == 0:
            continue
        tmesh = o3d.t.geometry.TriangleMesh()
        tmesh.vertex.positions = o3d.core.Tensor(np.asarray(mesh.vertices, np.float32))
        tmesh.triangle.indices = o3d.core.Tensor(np.asarray(mesh.faces, np.int32))
        labels[int(scene.add_triangles(tmesh))] = int(label)
    h, w = intrinsics.height, intrinsics.width
    if not labels:
        return DepthImage(np.zeros((h, w), np.float32), np.zeros((h, w, 3), np.float32),
                          np.full((h, w), -1, np.int32))
    dirs_world = transform_directions(cam2world, intrinsics.pixel_rays().reshape(-1, 3))
    origin = np.broadcast_to(cam2world[:3, 3], dirs_world.shape)
    rays = o3d.core.Tensor(np.concatenate([origin, dirs_world], axis=1).astype(np.float32))
    hit = scene.cast_rays(rays)
    t = hit["t_hit"].numpy()
    geometry = hit["geometry_ids"].numpy().astype(np.int64)
    normals = hit["primitive_normals"].numpy().astype(np.float64)
    valid = np.isfinite(t) & (t >= intrinsics.near) & (t <= intrinsics.far)
    facing_away = np.einsum("ij,ij->i", normals, dirs_world) > 0
    normals[facing_away] *= -1
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    label_of = np.full(max(labels) + 1, -1, np.int32)
    label_of[list(labels)] = list(labels.values())
    label = np.where(valid, label_of[np.clip(geometry, 0, len(label_of) - 1)], -1)
    depth = np.where(valid, t, 0.0)
    normals[~valid] = 0.0
    return DepthImage(depth.reshape(h, w).astype(np.float32), normals.reshape(h, w, 3).astype(np.float32),
                      label.reshape(h, w).astype(np.int32))
