"""Farthest point sampling of a scan to a fixed number of points.

``o2o_core.ops`` (the network's point ops) is used when it offers a
``furthest_point_sample``; otherwise open3d's C++ ``farthest_point_down_sample``
(~0.5 s for 60k -> 10k points here; a numpy loop takes ~8 s).  The start point is
chosen by ``rng`` so the result is a pure function of (points, n, rng state).
"""

from __future__ import annotations

import numpy as np


def _ops_fps():
    try:
        from o2o_core.ops import furthest_point_sample
    except ImportError:
        return None
    return furthest_point_sample


def farthest_point_indices(xyz: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices [n] (int64) into ``xyz`` [N, 3] of a farthest-point subset.

    If N <= n every point is kept and the rest are random repeats (so the output always
    has exactly n entries).  ValueError on an empty cloud or n < 1.
    """
    xyz = np.asarray(xyz)
    total = xyz.shape[0]
    if n < 1:
        raise ValueError(f"number of points must be >= 1, got {n}")
    if total == 0:
        raise ValueError("cannot sample points from an empty scan (the camera saw nothing)")
    if total <= n:
        extra = rng.integers(0, total, size=n - total)
        return np.concatenate([np.arange(total), extra]).astype(np.int64)
    start = int(rng.integers(total))
    fps = _ops_fps()
    if fps is not None:
        import torch

        rolled = np.roll(xyz, -start, axis=0)   # the ops start from index 0
        idx = fps(torch.from_numpy(np.ascontiguousarray(rolled, np.float32))[None], n)[0].numpy()
        return ((idx.astype(np.int64) + start) % total)
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(xyz, np.float64)))
    tag = np.zeros((total, 3))
    tag[:, 0] = np.arange(total)       # carry each point's index through the sampler
    cloud.colors = o3d.utility.Vector3dVector(tag)
    picked = cloud.farthest_point_down_sample(n, start)
    return np.asarray(picked.colors)[:, 0].round().astype(np.int64)
