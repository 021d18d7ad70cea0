"""GPU/Vulkan depth camera: SAPIEN 3's ``RenderCameraComponent``, same intrinsics as open3d.

Needs a Vulkan device: a GPU, or Mesa's lavapipe software renderer, which ``make
setup-vulkan`` installs into the project (lavapipe.py; docs/PERFORMANCE.md has its speed).
One render scene per process is kept alive and its meshes are swapped per call, because
creating the render system costs seconds.  :func:`vulkan_unavailable_reason` tells (in a subprocess, so a
crashing driver cannot take the caller down) whether this backend can run here.
"""

from __future__ import annotations

import functools
import subprocess
import sys

import numpy as np

from .intrinsics import DepthImage, Intrinsics
from .lavapipe import activate_project_vulkan

_PROBE = "import sapien; sapien.render.RenderSystem(); print('ok')"


@functools.lru_cache(maxsize=1)
def vulkan_unavailable_reason() -> str | None:
    """None if SAPIEN can create a render system here, else the reason (one line)."""
    activate_project_vulkan()
    try:
        out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return "no Vulkan device: creating sapien.render.RenderSystem() timed out"
    if out.returncode == 0 and "ok" in out.stdout:
        return None
    last = (out.stderr.strip().splitlines() or [f"exit code {out.returncode}"])[-1]
    return (f"no Vulkan device: sapien.render.RenderSystem() failed ({last}); "
            "`make setup-vulkan` installs a software one (Mesa lavapipe)")


class _SapienRenderScene:
    """A render-only SAPIEN scene with one camera; meshes are replaced on each render."""

    def __init__(self):
        import sapien

        self.sapien = sapien
        self.scene = sapien.Scene([sapien.render.RenderSystem()])
        self.camera = None
        self.camera_key = None
        self.entities: list = []

    def _set_camera(self, intr: Intrinsics):
        sapien = self.sapien
        key = (intr.width, intr.height, intr.fovy_deg, intr.near, intr.far)
        if self.camera_key == key:
            return
        if self.camera is not None:
            self.scene.remove_entity(self.camera.entity)
        entity = sapien.Entity()
        cam = sapien.render.RenderCameraComponent(intr.width, intr.height)
        cam.set_perspective_parameters(intr.near, intr.far, intr.fx, intr.fy, intr.cx, intr.cy, 0.0)
        entity.add_component(cam)
        self.scene.add_entity(entity)
        self.camera, self.camera_key = cam, key

    def _set_meshes(self, meshes) -> dict[int, int]:
        sapien = self.sapien
        for entity in self.entities:
            self.scene.remove_entity(entity)
        self.entities, label_of_id = [], {}
        material = sapien.render.RenderMaterial()
        for mesh, label in meshes:
            vertices = np.asarray(mesh.vertices, np.float32)
            shape = sapien.render.RenderShapeTriangleMesh(
                vertices, np.asarray(mesh.faces, np.uint32), np.asarray(mesh.vertex_normals, np.float32),
                np.zeros((len(vertices), 2), np.float32), material)
            body = sapien.render.RenderBodyComponent()
            body.attach(shape)
            entity = sapien.Entity()
            entity.add_component(body)
            self.scene.add_entity(entity)
            self.entities.append(entity)
            label_of_id[int(entity.per_scene_id)] = int(label)
        return label_of_id

    def render(self, meshes, cam2world, intr: Intrinsics) -> DepthImage:
        self._set_camera(intr)
        label_of_id = self._set_meshes(meshes)
        self.camera.entity.set_pose(self.sapien.Pose(np.asarray(cam2world, np.float32)))
        self.scene.update_render()
        self.camera.take_picture()
        position = self.camera.get_picture("Position")          # [H,W,4], OpenGL camera frame
        gl_normal = self.camera.get_picture("Normal")[..., :3]   # x right, y up, z backward
        segmentation = self.camera.get_picture("Segmentation")[..., 1]  # entity per-scene id
        depth = -position[..., 2]
        valid = (position[..., 3] < 1) & (depth >= intr.near) & (depth <= intr.far)
        cam_normal = np.stack([-gl_normal[..., 2], -gl_normal[..., 0], gl_normal[..., 1]], axis=-1)
        normals = cam_normal.reshape(-1, 3) @ np.asarray(cam2world)[:3, :3].T
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        rays = intr.pixel_rays().reshape(-1, 3) @ np.asarray(cam2world)[:3, :3].T
        normals[np.einsum("ij,ij->i", normals, rays) > 0] *= -1
        lut = np.full(max(label_of_id, default=0) + 1, -1, np.int32)
        lut[list(label_of_id)] = list(label_of_id.values())
        seg = segmentation.astype(np.int64)
        label = np.where(valid & (seg < len(lut)), lut[np.clip(seg, 0, len(lut) - 1)], -1)
        normals = normals.reshape(depth.shape + (3,))
        normals[~valid] = 0
        return DepthImage(np.where(valid, depth, 0).astype(np.float32), normals.astype(np.float32),
                          label.astype(np.int32))


@functools.lru_cache(maxsize=1)
def _render_scene() -> _SapienRenderScene:
    return _SapienRenderScene()


def render_sapien(meshes, cam2world: np.ndarray, intrinsics: Intrinsics) -> DepthImage:
    """Render ``meshes`` (list of (trimesh world frame, label)) with SAPIEN's camera.

    RuntimeError with the reason if no Vulkan device exists.
    """
    reason = vulkan_unavailable_reason()
    if reason is not None:
        raise RuntimeError(f"camera backend 'sapien' cannot run here: {reason}; use backend='open3d'")
    return _render_scene().render(meshes, cam2world, intrinsics)
