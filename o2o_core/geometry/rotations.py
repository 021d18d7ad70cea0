"""Rotations: quaternions, matrices and yaws, the one home for every package.

Two quaternion orders are in use and every function names its own:

- **wxyz** (w first): SAPIEN / PhysX poses, the simulator's records (``sim_datagen``);
- **xyzw** (w last): ROS ``geometry_msgs/Quaternion`` and the pose suggestions
  (``o2o_core.inference.poses``, ``o2o_afford_ros``).

Matrices are [3, 3] float64 and act on column vectors (``R @ v``).  The yaw quaternions
use numpy's sin/cos, as the simulator always has (so spawn poses stay bit-identical).  A yaw is a rotation
in radians about +z of the frame the quaternion lives in (gravity-aligned z: cambase,
world or the node's gravity frame).  Functions taking a quaternion accept any
sequence of four numbers; ``normalize=True`` divides by its norm first (for quaternions
from messages, which need not be unit), otherwise the input is taken as unit, exactly
as given (so the simulator's checks see the quaternion PhysX reported, bit for bit).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def _matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _unit(q: Sequence[float], normalize: bool) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64).reshape(4)
    if normalize:
        norm = float(np.linalg.norm(q))
        if not norm > 0:
            raise ValueError("a zero quaternion has no rotation")
        q = q / norm
    return q


def quat_wxyz_to_matrix(q: Sequence[float], normalize: bool = False) -> np.ndarray:
    """Quaternion (w, x, y, z) -> [3, 3] rotation."""
    w, x, y, z = (float(v) for v in _unit(q, normalize))
    return _matrix(w, x, y, z)


def quat_xyzw_to_matrix(q: Sequence[float], normalize: bool = False) -> np.ndarray:
    """Quaternion (x, y, z, w) -> [3, 3] rotation."""
    x, y, z, w = (float(v) for v in _unit(q, normalize))
    return _matrix(w, x, y, z)


def matrix_to_quat_xyzw(rotation: np.ndarray) -> np.ndarray:
    """[3, 3] rotation -> unit quaternion (x, y, z, w) [4] with w >= 0 (Shepperd's method)."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = float(np.trace(m))
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i] = s / 4
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
    out = np.asarray(q)
    out /= np.linalg.norm(out)
    return -out if out[3] < 0 else out


def matrix_to_quat_wxyz(rotation: np.ndarray) -> np.ndarray:
    """[3, 3] rotation -> unit quaternion (w, x, y, z) [4] with w >= 0."""
    return xyzw_to_wxyz(matrix_to_quat_xyzw(rotation))


def yaw_to_quat_wxyz(yaw: float) -> np.ndarray:
    """Rotation by ``yaw`` radians about +z -> quaternion (w, x, y, z) [4] float64."""
    yaw = float(yaw)
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def yaw_to_quat_xyzw(yaw: float) -> np.ndarray:
    """Rotation by ``yaw`` radians about +z -> quaternion (x, y, z, w) [4] float64."""
    yaw = float(yaw)
    return np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


def yaw_of_quat_wxyz(q: Sequence[float]) -> float:
    """Heading (radians, about +z) of the body x axis of orientation ``q`` (w, x, y, z)."""
    m = quat_wxyz_to_matrix(q)
    return float(np.arctan2(m[1, 0], m[0, 0]))


def wxyz_to_xyzw(q: Sequence[float]) -> np.ndarray:
    """(w, x, y, z) -> (x, y, z, w) [4]."""
    w, x, y, z = np.asarray(q, dtype=np.float64).reshape(4)
    return np.array([x, y, z, w])


def xyzw_to_wxyz(q: Sequence[float]) -> np.ndarray:
    """(x, y, z, w) -> (w, x, y, z) [4]."""
    x, y, z, w = np.asarray(q, dtype=np.float64).reshape(4)
    return np.array([w, x, y, z])
