"""Camera poses: look-at extrinsics, the cambase frame, random viewpoints.

Conventions (as the paper's reference code and SAPIEN):
  * camera frame: x forward (optical axis), y left, z up;  ``cam2world`` is 4x4.
  * **cambase** frame (docs/architecture.md): origin at the camera, z = world up, x = the camera's
    forward direction projected on the horizontal plane, y = z × x.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Altitude range of random viewpoints (degrees above the horizontal).
ALTITUDE_RANGE_DEG = (30.0, 60.0)


@dataclass
class CameraPose:
    """Extrinsics of one view.

    Attributes:
        cam2world: [4,4] float64, camera frame (x fwd, y left, z up) -> world.
        cambase2world: [4,4] float64, cambase -> world.
        azimuth, altitude: radians, of the camera position around ``look_at``.
        distance: metres from ``look_at``.
        look_at: [3] world point on the optical axis.
    """

    cam2world: np.ndarray
    cambase2world: np.ndarray
    azimuth: float = 0.0
    altitude: float = 0.0
    distance: float = 0.0
    look_at: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def to_json(self) -> dict:
        return dict(cam2world=self.cam2world.tolist(), cambase2world=self.cambase2world.tolist(),
                    azimuth=float(self.azimuth), altitude=float(self.altitude),
                    distance=float(self.distance), look_at=np.asarray(self.look_at).tolist())


def look_at_cam2world(position, target) -> np.ndarray:
    """[4,4] cam2world of a camera at ``position`` [3] looking at ``target`` [3], world z up.

    ValueError if the view direction is vertical (the left axis is undefined).
    """
    position, target = np.asarray(position, float), np.asarray(target, float)
    forward = target - position
    norm = np.linalg.norm(forward)
    if norm < 1e-9:
        raise ValueError("camera position and look-at target coincide")
    forward /= norm
    left = np.cross([0.0, 0.0, 1.0], forward)
    if np.linalg.norm(left) < 1e-6:
        raise ValueError("camera looks straight up or down; cambase is undefined")
    left /= np.linalg.norm(left)
    up = np.cross(forward, left)
    mat = np.eye(4)
    mat[:3, :3] = np.stack([forward, left, up], axis=1)
    mat[:3, 3] = position
    return mat


def cambase_from_cam2world(cam2world) -> np.ndarray:
    """[4,4] cambase2world for a camera pose: same origin, z up, x = horizontal forward."""
    cam2world = np.asarray(cam2world, float)
    forward = cam2world[:3, 0]
    horizontal = np.array([forward[0], forward[1], 0.0])
    if np.linalg.norm(horizontal) < 1e-6:
        raise ValueError("camera looks straight up or down; cambase is undefined")
    x = horizontal / np.linalg.norm(horizontal)
    z = np.array([0.0, 0.0, 1.0])
    mat = np.eye(4)
    mat[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    mat[:3, 3] = cam2world[:3, 3]
    return mat


def pose_from_spherical(look_at, distance: float, azimuth: float, altitude: float) -> CameraPose:
    """Camera at ``distance`` from ``look_at`` [3] at ``azimuth``/``altitude`` (radians), looking at it."""
    if distance <= 0:
        raise ValueError(f"camera distance must be > 0, got {distance}")
    look_at = np.asarray(look_at, float).reshape(3)
    offset = distance * np.array([np.cos(altitude) * np.cos(azimuth),
                                  np.cos(altitude) * np.sin(azimuth), np.sin(altitude)])
    cam2world = look_at_cam2world(look_at + offset, look_at)
    return CameraPose(cam2world, cambase_from_cam2world(cam2world), float(azimuth), float(altitude),
                      float(distance), look_at)


def sample_spherical_pose(rng: np.random.Generator, look_at, distance: float,
                          altitude_range_deg=ALTITUDE_RANGE_DEG) -> CameraPose:
    """Azimuth ~ U[0, 2π), altitude ~ U[altitude_range_deg] (degrees), looking at ``look_at``."""
    lo, hi = np.deg2rad(altitude_range_deg)
    return pose_from_spherical(look_at, distance, float(rng.uniform(0.0, 2 * np.pi)), float(rng.uniform(lo, hi)))


def transform_points(mat44, points) -> np.ndarray:
    """Apply [4,4] ``mat44`` to points [n,3] -> [n,3] (float64)."""
    return transform_directions(mat44, points) + np.asarray(mat44, float)[:3, 3]


def transform_directions(mat44, dirs) -> np.ndarray:
    """Rotate directions [n,3] by the rotation part of [4,4] ``mat44`` -> [n,3] float64.

    Written as three column updates rather than a matmul: an [n,3]x[3,3] BLAS call took
    ~100 ms for n = 200k on this loaded 2-core machine, the elementwise form a few ms.
    """
    dirs = np.asarray(dirs, float)
    rot = np.asarray(mat44, float)[:3, :3]
    out = dirs[:, 0:1] * rot[:, 0]
    out += dirs[:, 1:2] * rot[:, 1]
    out += dirs[:, 2:3] * rot[:, 2]
    return out
