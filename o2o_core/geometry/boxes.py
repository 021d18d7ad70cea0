"""Axis-aligned boxes of point clouds: the one home of "box centre" and "box size".

The acting object's position is its box centre throughout the project (the start pose
r_T(O) of every task is written for it, datagen centres acting clouds on it, the node
centres object clouds on it), so every module takes the box from here.  Both functions
accept a numpy array or a torch tensor and return the same kind, in the cloud's frame
and dtype.
"""

from __future__ import annotations

import numpy as np


def box_center_and_size(points):
    """Axis-aligned box of a cloud, or of each cloud of a batch.

    Args:
        points: [..., m, 3] numpy array or torch tensor (any frame), m >= 1.

    Returns:
        (centre [..., 3], size [..., 3]): (min + max) / 2 and max - min over the m points,
        the same kind and dtype as ``points``.
    """
    if hasattr(points, "amin"):                         # a torch.Tensor
        lo, hi = points.amin(dim=-2), points.amax(dim=-2)
    else:
        points = np.asarray(points)
        lo, hi = points.min(axis=-2), points.max(axis=-2)
    return (lo + hi) / 2, hi - lo


def box_centred(points):
    """``points`` [..., m, 3] moved so that the box of each cloud is centred on the origin."""
    center, _ = box_center_and_size(points)
    return points - center[..., None, :]
