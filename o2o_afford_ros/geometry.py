"""Pure geometry for the node: the input -> gravity-frame transform, poses, down-sampling.

Frames: *input* is the frame of the received scene cloud (its header.frame_id).  *gravity*
is the z-up frame the network expects, an alias of cambase (docs/architecture.md, "Frames and units").  The node's
``input_to_gravity`` parameter (x y z roll pitch yaw, metres/radians) is the pose of the
input frame in the gravity frame: ``p_gravity = R @ p_input + t``.  The identity (all
zeros) means the input is already z-up.  Quaternions are (x, y, z, w), as in ROS.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from o2o_core.frames import rpy_to_matrix, transform_from_xyz_rpy  # noqa: F401  (re-exported)


def is_identity(transform: np.ndarray) -> bool:
    """True when ``transform`` [4, 4] is (numerically) the identity."""
    return bool(np.allclose(transform, np.eye(4), atol=1e-12))


def apply_transform(transform: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """Points [n, 3] -> ``R @ p + t`` [n, 3] float32 (a no-op copy-free pass for the identity)."""
    if is_identity(transform):
        return np.asarray(xyz, dtype=np.float32)
    out = xyz.astype(np.float64) @ transform[:3, :3].T + transform[:3, 3]
    return out.astype(np.float32)


def rotate(transform: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Directions (normals) [n, 3] -> ``R @ v`` [n, 3] float32 (translation ignored)."""
    if is_identity(transform):
        return np.asarray(vectors, dtype=np.float32)
    return (vectors.astype(np.float64) @ transform[:3, :3].T).astype(np.float32)


def invert(transform: np.ndarray) -> np.ndarray:
    """Inverse of a rigid [4, 4] transform."""
    out = np.eye(4)
    out[:3, :3] = transform[:3, :3].T
    out[:3, 3] = -transform[:3, :3].T @ transform[:3, 3]
    return out


def quaternion_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """[3, 3] rotation -> unit quaternion (x, y, z, w) with w >= 0."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i] = s / 4
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def matrix_from_quaternion(q: Sequence[float]) -> np.ndarray:
    """Unit quaternion (x, y, z, w) -> [3, 3] rotation."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def pose_to_frame(transform: np.ndarray, position: Sequence[float],
                  orientation_xyzw: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Express a pose given in frame A in frame B, where ``transform`` maps A -> B.

    Returns (position [3], quaternion xyzw [4]).
    """
    rotation = transform[:3, :3] @ matrix_from_quaternion(orientation_xyzw)
    position = transform[:3, :3] @ np.asarray(position, dtype=np.float64) + transform[:3, 3]
    return position, quaternion_from_matrix(rotation)


def yaw_quaternion(yaw: float) -> np.ndarray:
    """Rotation by ``yaw`` radians about z -> quaternion (x, y, z, w)."""
    return np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


def box_size(xyz: np.ndarray) -> np.ndarray:
    """Axis-aligned box size [3] of ``xyz`` [m, 3] (metres)."""
    return (xyz.max(axis=0) - xyz.min(axis=0)).astype(np.float64)
