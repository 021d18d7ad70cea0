"""Area-weighted uniform point samples on a triangle surface (the one home of this primitive).

Used for the acting object's complete cloud: by the data generator (collision meshes of
the simulated objects) and by the node / ``o2o predict`` for a mesh file
(``o2o_core.io.mesh``).  Pure numpy; the caller's ``numpy.random.Generator`` makes it
reproducible.
"""

from __future__ import annotations

import numpy as np


class SurfaceSampler:
    """Uniform samples over the area of a triangle soup.

    Args:
        triangles: [F, 3, 3] vertex coordinates per triangle (any frame; float64 kept).

    Raises ValueError for a bad shape, non-finite coordinates or zero total area.
    """

    def __init__(self, triangles: np.ndarray):
        tris = np.asarray(triangles, dtype=np.float64)
        if tris.ndim != 3 or tris.shape[1:] != (3, 3) or tris.shape[0] == 0:
            raise ValueError(f"triangles must have shape [F > 0, 3, 3], got {tris.shape}")
        if not np.isfinite(tris).all():
            raise ValueError("triangles have NaN/inf coordinates")
        areas = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
        cdf = np.cumsum(areas)
        if not cdf[-1] > 0:
            raise ValueError(f"the surface has zero area ({len(tris)} degenerate triangles)")
        self.triangles = tris
        self.cdf = cdf / cdf[-1]          # [F] cumulative area fractions, last = 1
        self.area = float(cdf[-1])

    def sample(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """[count, 3] float64 points, uniform over the surface area.

        Draws, in this order, ``count`` face picks, then ``count`` u and ``count`` v
        barycentric numbers from ``rng`` (a fixed order: the same generator state gives
        the same points).
        """
        count = int(count)
        if count <= 0:
            raise ValueError(f"point count must be positive, got {count}")
        faces = np.minimum(np.searchsorted(self.cdf, rng.random(count), side="right"), len(self.cdf) - 1)
        u, v = rng.random(count), rng.random(count)
        flip = u + v > 1.0
        u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
        t = self.triangles[faces]
        return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
