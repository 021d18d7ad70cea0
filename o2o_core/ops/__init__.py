"""Point operations in plain PyTorch (CPU and CUDA), deterministic.

- :func:`farthest_point_sample` (fps.py): [B, N, 3] -> [B, k] indices, fixed or seeded start;
  :func:`farthest_point_order` the same, always in FPS order (for order-dependent consumers).
- :func:`knn`, :func:`nearest_in_radius` (neighbors.py): k-d tree on CPU at large sizes,
  chunked brute force otherwise / on GPU.
- :func:`ball_query` (neighbors.py): PointNet++'s ball query (first or random k inside
  the radius), vectorised torch on CPU and CUDA.
- :func:`interpolate_idw`, :func:`idw_weights`, :func:`interpolate_features`
  (interpolate.py): paper eq. 1, t = 3.
- :func:`gather_points`, :func:`group_points` (gather.py).

Measure them with ``python -m o2o_core.benchmarks.network`` (k-d tree vs brute force in the same run).
"""

from .fps import farthest_point_order, farthest_point_sample
from .gather import gather_points, group_points
from .interpolate import IDW_EPS, idw_weights, interpolate_features, interpolate_idw
from .neighbors import ball_query, knn, nearest_in_radius

__all__ = ["farthest_point_order", "farthest_point_sample", "gather_points", "group_points", "IDW_EPS", "idw_weights",
           "interpolate_features", "interpolate_idw", "ball_query", "knn", "nearest_in_radius"]
