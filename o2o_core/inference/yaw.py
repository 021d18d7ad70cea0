"""Yaw (rotation about the cambase z axis, which is world up) of the acting object.

Yaw search evaluates ``Y`` rotations of the acting cloud: ``yaw_grid(Y)`` gives the
angles 2*pi*y/Y, y = 0..Y-1, so yaw 0 is always the object exactly as given.  A rotation
turns the cloud about the vertical line through its box centre; the network re-centres
the cloud anyway, so only the orientation matters.  Quaternions are (x, y, z, w).
"""

from __future__ import annotations

import numpy as np
import torch

from o2o_core.geometry.boxes import box_center_and_size


def yaw_grid(samples: int) -> np.ndarray:
    """[Y] float32 yaw angles 2*pi*y/Y in radians; ``samples`` >= 1."""
    if int(samples) != samples or samples < 1:
        raise ValueError(f"yaw_samples must be an integer >= 1, got {samples!r}")
    return (2.0 * np.pi * np.arange(int(samples), dtype=np.float64) / int(samples)).astype(np.float32)


def rotate_about_z(object_xyz: torch.Tensor, yaws: torch.Tensor) -> torch.Tensor:
    """Rotate one cloud by every yaw.

    Args:
        object_xyz: [m, 3] acting object, cambase.
        yaws: [Y] radians.

    Returns:
        [Y, m, 3]: row y is the cloud turned by ``yaws[y]`` about the vertical axis through
        its axis-aligned box centre (the centre's position is kept).  Yaw 0 returns the
        input bit for bit.
    """
    if object_xyz.dim() != 2 or object_xyz.shape[1] != 3:
        raise ValueError(f"object_xyz must have shape [m, 3], got {tuple(object_xyz.shape)}")
    yaws = yaws.to(object_xyz.device, torch.float64).reshape(-1)
    center, _ = box_center_and_size(object_xyz)
    local = (object_xyz - center).double()
    c, s = torch.cos(yaws), torch.sin(yaws)
    x = c[:, None] * local[None, :, 0] - s[:, None] * local[None, :, 1]
    y = s[:, None] * local[None, :, 0] + c[:, None] * local[None, :, 1]
    z = local[None, :, 2].expand_as(x)
    out = torch.stack([x, y, z], dim=-1).to(object_xyz.dtype) + center
    zero = (yaws == 0).to(object_xyz.device)
    if bool(zero.any()):
        out[zero] = object_xyz
    return out
