"""Pure geometry for the node: the input -> gravity-frame transform and poses.

Frames: *input* is the frame of the received scene cloud (its header.frame_id).  *gravity*
is the z-up frame the network expects, an alias of cambase (docs/architecture.md, "Frames and units").  The node's
``input_to_gravity`` parameter (x y z roll pitch yaw, metres/radians) is the pose of the
input frame in the gravity frame: ``p_gravity = R @ p_input + t``.  The identity (all
zeros) means the input is already z-up.  Quaternions are (x, y, z, w), as in ROS
(conversions: :mod:`o2o_core.geometry.rotations`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from o2o_core.geometry.frames import rpy_to_matrix, transform_from_xyz_rpy  # noqa: F401  (re-exported)
from o2o_core.geometry.rotations import matrix_to_quat_xyzw, quat_xyzw_to_matrix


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


def pose_to_frame(transform: np.ndarray, position: Sequence[float],
                  orientation_xyzw: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Express a pose given in frame A in frame B, where ``transform`` maps A -> B.

    Returns (position [3], quaternion xyzw [4]).
    """
    rotation = transform[:3, :3] @ quat_xyzw_to_matrix(orientation_xyzw, normalize=True)
    position = transform[:3, :3] @ np.asarray(position, dtype=np.float64) + transform[:3, 3]
    return position, matrix_to_quat_xyzw(rotation)


def box_size(xyz: np.ndarray) -> np.ndarray:
    """Axis-aligned box size [3] of ``xyz`` [m, 3] (metres)."""
    return (xyz.max(axis=0) - xyz.min(axis=0)).astype(np.float64)


@dataclass(frozen=True)
class OutputFrames:
    """The transforms of one scene cloud.

    to_gravity: [4, 4] input frame -> gravity frame (network input).
    to_output: [4, 4] gravity frame -> output frame (every output).
    header: std_msgs/Header of the outputs: the cloud's stamp, the output frame.
    output_is_input: the output frame is the cloud's own frame (its points go out unchanged).
    stamp_ns: the cloud's stamp in ns.
    """

    to_gravity: np.ndarray
    to_output: np.ndarray
    header: object
    output_is_input: bool
    stamp_ns: int
