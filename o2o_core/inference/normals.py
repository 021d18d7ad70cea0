"""Surface normals of a scan by local PCA, for scenes given without normals.

Frame: cambase (z up).  The camera sits at the origin of cambase, so by default every
normal is turned to face the sensor at ``(0, 0, 0)``, like the simulated scans'
normals (sim_datagen.camera).  With ``sensor_origin=None`` normals are turned upward instead
(n_z >= 0), for clouds in a z-up frame whose sensor position is unknown.
"""

from __future__ import annotations

import numpy as np

#: Neighbours used for the local plane fit.
DEFAULT_NEIGHBOURS = 16


def estimate_normals(xyz: np.ndarray, neighbours: int = DEFAULT_NEIGHBOURS,
                     sensor_origin: np.ndarray | tuple | None = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Unit normals [n, 3] float32 of ``xyz`` [n, 3] by PCA over the k nearest neighbours.

    The normal is the eigenvector of the smallest eigenvalue of the neighbourhood's
    covariance, oriented towards ``sensor_origin`` (or upward when it is None).  Clouds
    with fewer than 3 points get the up vector.
    """
    from scipy.spatial import cKDTree

    xyz = np.asarray(xyz, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"xyz must have shape [n, 3], got {xyz.shape}")
    n = xyz.shape[0]
    up = np.zeros((n, 3), dtype=np.float32)
    up[:, 2] = 1.0
    if n < 3:
        return up
    k = int(min(max(3, neighbours), n))
    _, idx = cKDTree(xyz).query(xyz, k=k, workers=-1)
    nbrs = xyz[idx]                                    # [n, k, 3]
    centred = nbrs - nbrs.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", centred, centred) / k
    _, vecs = np.linalg.eigh(cov)                      # ascending eigenvalues
    normals = vecs[:, :, 0]
    if sensor_origin is None:
        toward = np.broadcast_to(np.array([0.0, 0.0, 1.0]), normals.shape)
    else:
        toward = np.asarray(sensor_origin, dtype=np.float64).reshape(1, 3) - xyz
    flip = (normals * toward).sum(axis=1) < 0
    normals[flip] *= -1.0
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    bad = ~np.isfinite(length[:, 0]) | (length[:, 0] < 1e-12)
    normals = np.where(bad[:, None], up, normals / np.maximum(length, 1e-12))
    return normals.astype(np.float32)
