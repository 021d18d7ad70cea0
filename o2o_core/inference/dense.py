"""The dense-scene policy of :meth:`~o2o_core.inference.predictor.Predictor.predict`.

A scan far denser than the network needs (a depth camera gives 10^5-10^6 points) is
farthest-point down-sampled to ``max_points`` before anything else (normals, encoders,
seed scoring), and every input point then takes the value of its nearest sampled point,
so the caller still gets one value per input point, in input order.
"""

from __future__ import annotations

import numpy as np


def downsample_indices(xyz: np.ndarray, max_points: int) -> np.ndarray | None:
    """Farthest-point sample ``max_points`` of ``xyz`` [n, 3] -> sorted indices [max_points].

    None when n <= max_points (nothing to do).  Deterministic (FPS from point 0,
    :func:`o2o_core.ops.farthest_point_sample`); sorted so the sampled points keep input
    order.
    """
    n = int(xyz.shape[0])
    if int(max_points) < 1:
        raise ValueError(f"max_points must be >= 1, got {max_points}")
    if n <= max_points:
        return None
    import torch

    from o2o_core.ops import farthest_point_sample

    with torch.no_grad():
        idx = farthest_point_sample(torch.from_numpy(np.ascontiguousarray(xyz, np.float32))[None],
                                    int(max_points))[0].numpy()
    return np.sort(idx)


def nearest_sampled(sampled_xyz: np.ndarray, all_xyz: np.ndarray) -> np.ndarray:
    """[n] index into ``sampled_xyz`` [s, 3] of the nearest sampled point of each of ``all_xyz`` [n, 3]."""
    from scipy.spatial import cKDTree

    _, nearest = cKDTree(np.asarray(sampled_xyz, np.float64)).query(np.asarray(all_xyz, np.float64), k=1)
    return np.asarray(nearest, dtype=np.int64)
