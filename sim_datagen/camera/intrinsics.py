"""Pinhole intrinsics and the rendered image of one view (backend-independent)."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

#: Image width = height in pixels of every scan unless told otherwise (the paper's 448).
DEFAULT_IMAGE_SIZE = 448


@dataclass(frozen=True)
class Intrinsics:
    """Square-pixel pinhole camera; principal point at the image centre.

    Pixel (row v, col u) has its centre at image coordinates (u + 0.5, v + 0.5).
    ``near``/``far`` clip depth (metres, measured along the optical axis).
    """

    width: int = DEFAULT_IMAGE_SIZE
    height: int = DEFAULT_IMAGE_SIZE
    fovy_deg: float = 35.0
    near: float = 0.1
    far: float = 100.0

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        if not 0 < self.fovy_deg < 180:
            raise ValueError(f"fovy_deg must be in (0, 180), got {self.fovy_deg}")
        if not 0 < self.near < self.far:
            raise ValueError(f"need 0 < near < far, got near={self.near}, far={self.far}")

    @property
    def fy(self) -> float:
        return (self.height / 2.0) / np.tan(np.deg2rad(self.fovy_deg) / 2.0)

    @property
    def fx(self) -> float:
        return self.fy

    @property
    def cx(self) -> float:
        return self.width / 2.0

    @property
    def cy(self) -> float:
        return self.height / 2.0

    def pixel_rays(self) -> np.ndarray:
        """[H, W, 3] ray directions in the camera frame (x fwd, y left, z up), forward component 1.

        So a hit at ray parameter t has depth t along the optical axis.  Cached (read-only).
        """
        return _pixel_rays(self.width, self.height, self.fx, self.fy, self.cx, self.cy)

    def to_json(self) -> dict:
        return dict(width=self.width, height=self.height, fovy_deg=self.fovy_deg, near=self.near,
                    far=self.far, fx=self.fx, fy=self.fy, cx=self.cx, cy=self.cy)


@functools.lru_cache(maxsize=8)
def _pixel_rays(width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    v, u = np.meshgrid(np.arange(height) + 0.5, np.arange(width) + 0.5, indexing="ij")
    rays = np.stack([np.ones_like(u), -(u - cx) / fx, -(v - cy) / fy], axis=-1)
    rays.setflags(write=False)
    return rays


@dataclass
class DepthImage:
    """One rendered view.

    Attributes:
        depth: [H, W] f32 metres along the optical axis; 0 where nothing valid was hit.
        normals: [H, W, 3] f32 unit normals in the world frame, facing the camera (0 where invalid).
        label: [H, W] i32 label of the mesh hit; -1 where invalid.
    """

    depth: np.ndarray
    normals: np.ndarray
    label: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        """[H, W] bool."""
        return self.depth > 0
