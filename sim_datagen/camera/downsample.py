"""Farthest point sampling of a scan to a fixed number of points.

Three implementations, same contract (indices, seeded start):
  * ``'fpsample'`` (default): ``fpsample.bucket_fps_kdline_sampling`` (bucket-based FPS in
    Rust/C++, O(N log N)); same covering radius as plain FPS on our test clouds.
  * ``'open3d'``: open3d's C++ ``PointCloud.farthest_point_down_sample`` (plain O(N·n)).
  * ``'ops'``: the network's plain-torch :func:`o2o_core.ops.farthest_point_sample`.
Measured here on a loaded machine (same run): 40k -> 10k points: open3d 0.43-0.64 s, ops
2.0-2.1 s; 25k -> 10k points: fpsample 0.04-0.08 s, open3d 0.31-0.78 s.
"""

from __future__ import annotations

import numpy as np

FPS_METHODS = ("fpsample", "open3d", "ops")


def farthest_point_indices(xyz: np.ndarray, n: int, rng: np.random.Generator, method: str = "fpsample") -> np.ndarray:
    """Indices [n] (int64) into ``xyz`` [N, 3] of a farthest-point subset; start drawn from ``rng``.

    If N <= n every point is kept and the rest are random repeats (so the output always
    has exactly n entries).  ValueError on an empty cloud, n < 1 or an unknown method.
    """
    xyz = np.asarray(xyz)
    total = xyz.shape[0]
    if method not in FPS_METHODS:
        raise ValueError(f"unknown FPS method {method!r}; expected one of {', '.join(FPS_METHODS)}")
    if n < 1:
        raise ValueError(f"number of points must be >= 1, got {n}")
    if total == 0:
        raise ValueError("cannot sample points from an empty scan (the camera saw nothing)")
    if total <= n:
        extra = rng.integers(0, total, size=n - total)
        return np.concatenate([np.arange(total), extra]).astype(np.int64)
    start = int(rng.integers(total))
    if method == "fpsample":
        import fpsample

        points = np.ascontiguousarray(xyz, np.float32)
        return np.asarray(fpsample.bucket_fps_kdline_sampling(points, n, h=7, start_idx=start), np.int64)
    if method == "ops":
        import torch

        from o2o_core.ops import farthest_point_sample

        points = torch.from_numpy(np.ascontiguousarray(xyz, np.float32))[None]
        return farthest_point_sample(points, n, start=start)[0].numpy().astype(np.int64)
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(xyz, np.float64)))
    tag = np.zeros((total, 3))
    tag[:, 0] = np.arange(total)       # carry each point's index through the sampler
    cloud.colors = o3d.utility.Vector3dVector(tag)
    picked = cloud.farthest_point_down_sample(n, start)
    return np.asarray(picked.colors)[:, 0].round().astype(np.int64)
