"""The partial-scan camera of data generation.

    cam = Camera()                                   # 448x448, fovy 35°, near 0.1, far 100, 4 m
    pose = cam.sample_pose(rng, look_at=scene.center)
    scan = cam.scan(scene.meshes(), pose, n_points=10000, rng=rng)

Distance: 4 m, as the paper's reference code (``exps/camera.py``: ``dist=4.0``); the paper
text says 5.  Altitude U[30°, 60°], azimuth U[0°, 360°).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .downsample import farthest_point_indices
from .intrinsics import DEFAULT_IMAGE_SIZE, DepthImage, Intrinsics
from .pose import (
    ALTITUDE_RANGE_DEG,
    CameraPose,
    sample_spherical_pose,
    transform_directions,
    transform_points,
)

DEFAULT_DISTANCE = 4.0


class EmptyScanError(ValueError):
    """The camera saw no mesh from the chosen pose."""

BACKENDS = ("open3d", "sapien")


@dataclass
class Scan:
    """A partial scan, down-sampled to n points.

    Attributes:
        xyz: [n,3] f32 cambase.   normals: [n,3] f32 cambase, unit, facing the camera.
        label: [n] i32 label of the mesh each point lies on.
        pixel: [n,2] i32 (row, col) of the source pixel.
        cambase2world, cam2world: [4,4] float64.
        meta: JSON-able dict (backend, intrinsics, pose, number of valid pixels).
    """

    xyz: np.ndarray
    normals: np.ndarray
    label: np.ndarray
    pixel: np.ndarray
    cambase2world: np.ndarray
    cam2world: np.ndarray
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.xyz.shape[0])

    def to_world(self, points) -> np.ndarray:
        """cambase points [k,3] -> world [k,3]."""
        return transform_points(self.cambase2world, points)

    def from_world(self, points) -> np.ndarray:
        """world points [k,3] -> cambase [k,3]."""
        return transform_points(np.linalg.inv(self.cambase2world), points)


class Camera:
    """Depth camera with the paper's intrinsics and viewpoint distribution.

    Args:
        backend: ``'open3d'`` (CPU ray casting, default) or ``'sapien'`` (needs Vulkan).
        width, height, fovy_deg, near, far: intrinsics (see :class:`Intrinsics`).
        distance: metres from the look-at point.
        altitude_range_deg: (lo, hi) of the random altitude.
        fps_pool: FPS runs on at most ``fps_pool * n_points`` valid pixels drawn at random
            (FPS of all ~200k pixels costs seconds on a CPU; a 4x random pool keeps FPS's
            even spread at a fraction of the cost).  0 = FPS over every valid pixel.
    """

    def __init__(self, backend: str = "open3d", width: int = DEFAULT_IMAGE_SIZE, height: int = DEFAULT_IMAGE_SIZE,
                 fovy_deg: float = 35.0, near: float = 0.1, far: float = 100.0, distance: float = DEFAULT_DISTANCE,
                 altitude_range_deg=ALTITUDE_RANGE_DEG, fps_pool: int = 4):
        if backend not in BACKENDS:
            raise ValueError(f"unknown camera backend {backend!r}; expected one of {', '.join(BACKENDS)}")
        if distance <= 0:
            raise ValueError(f"camera distance must be > 0, got {distance}")
        lo, hi = altitude_range_deg
        if not -90 < lo <= hi < 90:
            raise ValueError(f"altitude range must lie in (-90, 90) with lo <= hi, got {altitude_range_deg}")
        if fps_pool < 0:
            raise ValueError(f"fps_pool must be >= 0, got {fps_pool}")
        self.backend = backend
        self.fps_pool = int(fps_pool)
        self.intrinsics = Intrinsics(width, height, fovy_deg, near, far)
        self.distance = float(distance)
        self.altitude_range_deg = (float(lo), float(hi))

    def config(self) -> dict:
        """JSON-able description (stored in shards' config and scan meta)."""
        return dict(backend=self.backend, distance=self.distance, altitude_range_deg=list(self.altitude_range_deg),
                    fps_pool=self.fps_pool, **self.intrinsics.to_json())

    def sample_pose(self, rng: np.random.Generator, look_at) -> CameraPose:
        """A random viewpoint looking at ``look_at`` [3] (world)."""
        return sample_spherical_pose(rng, look_at, self.distance, self.altitude_range_deg)

    def render(self, meshes, pose: CameraPose) -> DepthImage:
        """Depth, world normals and labels [H,W] of ``meshes`` (list of (trimesh world, label))."""
        if self.backend == "open3d":
            from .raycast_open3d import render_open3d

            return render_open3d(meshes, pose.cam2world, self.intrinsics)
        from .render_sapien import render_sapien

        return render_sapien(meshes, pose.cam2world, self.intrinsics)

    def backproject(self, image: DepthImage, pose: CameraPose):
        """All valid pixels -> (xyz [k,3] cambase, normals [k,3] cambase, label [k], pixel [k,2])."""
        rows, cols = np.nonzero(image.valid)
        rays = self.intrinsics.pixel_rays()[rows, cols]                       # camera frame, fwd = 1
        world = transform_points(pose.cam2world, rays * image.depth[rows, cols, None])
        world2cambase = np.linalg.inv(pose.cambase2world)
        xyz = transform_points(world2cambase, world)
        normals = transform_directions(world2cambase, image.normals[rows, cols])
        return (xyz.astype(np.float32), normals.astype(np.float32), image.label[rows, cols].astype(np.int32),
                np.stack([rows, cols], axis=1).astype(np.int32))

    def scan(self, meshes, pose: CameraPose, n_points: int = 10000,
             rng: np.random.Generator | None = None) -> Scan:
        """Render, back-project the valid pixels and FPS-downsample to ``n_points``.

        ValueError if the camera sees nothing.
        """
        rng = np.random.default_rng(0) if rng is None else rng
        image = self.render(meshes, pose)
        xyz, normals, label, pixel = self.backproject(image, pose)
        if xyz.shape[0] == 0:
            raise EmptyScanError("the camera sees no mesh from this pose (empty scan)")
        pool = np.arange(xyz.shape[0])
        if self.fps_pool and xyz.shape[0] > self.fps_pool * n_points:
            pool = np.sort(rng.choice(xyz.shape[0], self.fps_pool * n_points, replace=False))
        keep = pool[farthest_point_indices(xyz[pool], n_points, rng)]
        meta = dict(camera=self.config(), pose=pose.to_json(), valid_pixels=int(xyz.shape[0]))
        return Scan(xyz[keep], normals[keep], label[keep], pixel[keep], pose.cambase2world.copy(),
                    pose.cam2world.copy(), meta)
