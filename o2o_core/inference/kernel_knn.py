"""Exact t-NN of object-kernel points by grouped local search (C kernel, o2o_core/native).

The k·m kernel points of a prediction are the acting object's m points moved to each of
the k seeds.  :class:`KernelNN` answers "the t nearest scene points of every kernel point
of these seeds" without a tree search per query: the object's points are split once into
groups of ~``GROUP_SIZE`` nearby points (:func:`median_cut_groups`), and the C kernel bounds,
per seed and per group, the set of scene points that can be among the t nearest
(triangle inequality on the t-th-neighbour distance; see ``kernel_knn.c``), then searches
only those.  The result equals :func:`o2o_core.inference.three_nn.three_nn_brute`'s (same
distance expression, ties broken by the lower scene index).

Shapes: scene [n, 3], kernel base [m, 3] (kernel points relative to the seed), seeds
[c, 3], all in the network's centred cambase frame (metres).
"""

from __future__ import annotations

import numpy as np
import torch

#: Target points per group: smaller groups give tighter candidate sets but more of them.
GROUP_SIZE = 16


def median_cut_groups(points: np.ndarray, group_size: int = GROUP_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """Split points [m, 3] into spatially compact groups by recursive median cuts.

    Each cut halves a group along its longest box side until a group has at most
    ``group_size`` points.  Returns (order [m] int64, starts [G + 1] int64): group g is
    ``points[order[starts[g]:starts[g + 1]]]``.  Deterministic (stable sorts).
    """
    points = np.asarray(points, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0:
        raise ValueError(f"points must have shape [m, 3] with m >= 1, got {points.shape}")
    group_size = max(1, int(group_size))
    groups: list[np.ndarray] = []
    stack = [np.arange(points.shape[0])]
    while stack:
        rows = stack.pop()
        if rows.shape[0] <= group_size:
            groups.append(rows)
            continue
        sub = points[rows]
        axis = int(np.argmax(sub.max(axis=0) - sub.min(axis=0)))
        rows = rows[np.argsort(sub[:, axis], kind="stable")]
        half = rows.shape[0] // 2
        stack.extend([rows[half:], rows[:half]])
    order = np.concatenate(groups).astype(np.int64)
    starts = np.concatenate([[0], np.cumsum([g.shape[0] for g in groups])]).astype(np.int64)
    return order, starts


def vector_lanes(lib) -> int:
    """Kernel points the library's search handles per vector step: 16 (AVX-512 build) or 1."""
    return int(lib.o2o_kernel_knn_vector_lanes())


class KernelNN:
    """Exact t-NN of kernel points into one scene, with the C kernel.

    Args:
        scene: [n, 3] reference points (centred frame), n >= t.
        t: neighbours per query (paper eq. 1: 3; at most 8).
        lib: the loaded kernels (``o2o_core.native.load()``); must not be None.

    :meth:`query` is thread-safe (the C call holds no state and releases the GIL).
    """

    def __init__(self, scene: torch.Tensor, t: int, lib):
        if lib is None:
            raise ValueError("KernelNN needs the compiled kernels (o2o_core.native.load() returned None)")
        xyz = np.ascontiguousarray(scene.detach().cpu().float().numpy())
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise ValueError(f"scene must have shape [n, 3], got {xyz.shape}")
        if not 1 <= int(t) <= 8 or xyz.shape[0] < int(t):
            raise ValueError(f"need 1 <= t <= 8 and at least t scene points (t={t}, n={xyz.shape[0]})")
        order = np.argsort(xyz[:, 0], kind="stable")
        self._xyz = xyz
        self._sorted = [np.ascontiguousarray(xyz[order, a]) for a in range(3)]
        self._sidx = order.astype(np.int32)
        self.n, self.t, self._lib = xyz.shape[0], int(t), lib

    def query(self, base: torch.Tensor, starts: np.ndarray, seeds: torch.Tensor,
              vector: bool = True, weights: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """t-NN of every kernel point ``base[j] + seeds[s]``.

        Args:
            base: [m, 3] kernel points relative to the seed, ordered by groups.
            starts: [G + 1] int64 group boundaries into ``base`` (from :func:`median_cut_groups`).
            seeds: [c, 3] seed positions.
            vector: search 16 kernel points per step where the library has AVX-512
                (:func:`vector_lanes`); False forces the scalar search (same result).
            weights: return the eq.-1 weights instead of the distances.

        Returns:
            (idx [c*m, t] int64 scene indices, dist [c*m, t] float32), row ``s*m + j``,
            nearest first; with ``weights``, (idx, w [c*m, t]) where
            ``w = idw_from_distances(dist)`` computed in C (the same float32 operations;
            the sum of the t reciprocals may round differently from torch's, by an ulp).
        """
        b = np.ascontiguousarray(base.detach().cpu().float().numpy())
        s = np.ascontiguousarray(seeds.detach().cpu().float().numpy())
        st = np.ascontiguousarray(starts, dtype=np.int64)
        c, m = s.shape[0], b.shape[0]
        idx = torch.empty(c * m, self.t, dtype=torch.int64)
        d2 = torch.empty(c * m, self.t, dtype=torch.float32)
        if c == 0:
            return idx, d2
        w = torch.empty_like(d2) if weights else None
        sx, sy, sz = self._sorted
        status = self._lib.o2o_kernel_knn(
            self._xyz.ctypes.data, sx.ctypes.data, sy.ctypes.data, sz.ctypes.data, self._sidx.ctypes.data, self.n,
            b.ctypes.data, m, st.ctypes.data, st.shape[0] - 1, s.ctypes.data, c, self.t,
            idx.data_ptr(), d2.data_ptr(), int(bool(vector)), w.data_ptr() if weights else None)
        if status != 0:
            raise RuntimeError(f"o2o_kernel_knn failed with status {status} (m={m}, groups={st.shape[0] - 1})")
        if weights:
            return idx, w
        return idx, d2.sqrt_()        # torch's sqrt, as three_nn_brute takes it
