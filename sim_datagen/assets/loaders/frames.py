"""Bring real meshes into the object frame: up axis -> +z, size, footprint centred, bottom at 0."""

from __future__ import annotations

import numpy as np
import trimesh.transformations as tf

#: Rotation taking a model's up axis onto +z (ShapeNet: +y up).
UP_ROTATIONS = {
    "z": np.eye(4),
    "y": tf.rotation_matrix(np.pi / 2, [1, 0, 0]),      # (x, y, z) -> (x, -z, y)
    "-y": tf.rotation_matrix(-np.pi / 2, [1, 0, 0]),
    "x": tf.rotation_matrix(-np.pi / 2, [0, 1, 0]),
    "-z": tf.rotation_matrix(np.pi, [1, 0, 0]),
}
#: Extra turn about z so the model's front faces +x.
FRONT_ROTATIONS = {"+x": 0.0, "-x": np.pi, "+y": -np.pi / 2, "-y": np.pi / 2}


def orientation(up: str = "z", front: str = "+x") -> np.ndarray:
    """4x4 rotation: model frame -> object frame orientation."""
    if up not in UP_ROTATIONS:
        raise ValueError(f"up axis must be one of {sorted(UP_ROTATIONS)}, got {up!r}")
    if front not in FRONT_ROTATIONS:
        raise ValueError(f"front must be one of {sorted(FRONT_ROTATIONS)}, got {front!r}")
    return tf.rotation_matrix(FRONT_ROTATIONS[front], [0, 0, 1]) @ UP_ROTATIONS[up]


def normalizing_transform(vertices: np.ndarray, rotation: np.ndarray, largest: float | None) -> tuple[np.ndarray, float]:
    """(4x4 rigid transform, uniform scale) putting ``vertices`` [k, 3] into the object frame.

    Apply as ``x_obj = T @ (scale * x_model)``: rotate, scale so the largest box side is
    ``largest`` (None: keep the units), then centre x/y and put the bottom at z = 0.
    """
    v = np.asarray(vertices, float) @ rotation[:3, :3].T
    lo, hi = v.min(0), v.max(0)
    extent = float((hi - lo).max())
    if extent <= 0:
        raise ValueError("mesh has zero extent")
    scale = 1.0 if largest is None else float(largest) / extent
    T = rotation.copy()
    T[:3, 3] = -np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]) * scale
    return T, scale
