"""Rigid poses written as six numbers: x y z roll pitch yaw (metres, radians).

The one home of the roll-pitch-yaw convention used by the node's frame parameters
(``input_to_gravity``, ``object_mesh_frame``) and by ``o2o predict --object-frame``:
fixed axes, R = Rz(yaw) Ry(pitch) Rx(roll), and the pose maps a point p of the posed
frame to ``R @ p + t`` in the reference frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Fixed-axis roll (x), pitch (y), yaw (z) -> [3, 3] rotation R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch),
                              np.cos(yaw), np.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def transform_from_xyz_rpy(values: Sequence[float]) -> np.ndarray:
    """(x, y, z, roll, pitch, yaw) -> [4, 4] homogeneous transform (float64).

    Raises ValueError unless ``values`` are 6 finite numbers.
    """
    try:
        values = [float(v) for v in values]
    except (TypeError, ValueError):
        raise ValueError(f"expected 6 numbers x y z roll pitch yaw, got {values!r}") from None
    if len(values) != 6 or not np.all(np.isfinite(values)):
        raise ValueError(f"expected 6 finite numbers x y z roll pitch yaw, got {values}")
    transform = np.eye(4)
    transform[:3, :3] = rpy_to_matrix(*values[3:])
    transform[:3, 3] = values[:3]
    return transform
