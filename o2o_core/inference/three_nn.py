"""3-nearest-neighbour search for the object-kernel convolution (k·m queries into n points).

Both paths below return the same neighbours, so the fast inference path and the
reference agree to float rounding (paper eq. 1 weights jump when the 3rd and 4th
neighbours swap, so "nearly the same neighbours" is not good enough):

- :func:`three_nn_brute` (the reference, and the CUDA path): squared distances to every
  reference point, ``dx*dx + dy*dy + dz*dz`` in the input dtype, in chunks of queries,
  then the 3 smallest.
- :func:`three_nn_kdtree` (the fast CPU path): a k-d tree proposes the ``t + 1`` nearest
  candidates, their squared distances are recomputed with the very same expression and
  the ``t`` smallest are kept (stable order).  ``pykdtree`` (or scipy's ``cKDTree``),
  built once per scene (:class:`KdTreeNN`).

Shapes: ``query`` [Q, 3], ``ref`` [N, 3], same frame (metres).  Results:
(idx [Q, t] long, dist [Q, t] Euclidean, ascending) as torch tensors on query's device.
"""

from __future__ import annotations

import numpy as np
import torch

#: Brute force keeps at most this many pairwise distances in memory at once.
BRUTE_CHUNK_PAIRS = 1 << 23


def _check(query: torch.Tensor, ref: torch.Tensor, t: int) -> None:
    for name, x in (("query", query), ("ref", ref)):
        if x.dim() != 2 or x.shape[1] != 3:
            raise ValueError(f"{name} must have shape [*, 3], got {tuple(x.shape)}")
    if ref.shape[0] < t:
        raise ValueError(f"need at least {t} reference points, got {ref.shape[0]}")


def squared_distances(query: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """Pairwise squared distances, query [Q, 1 or K, 3] vs ref [1 or Q, N or K, 3] -> [Q, *].

    One fixed expression (``dx*dx + dy*dy + dz*dz``) so every caller rounds identically.
    """
    diff = query - ref
    dx, dy, dz = diff.unbind(-1)
    return dx * dx + dy * dy + dz * dz


def three_nn_brute(query: torch.Tensor, ref: torch.Tensor, t: int = 3,
                   chunk_pairs: int = BRUTE_CHUNK_PAIRS) -> tuple[torch.Tensor, torch.Tensor]:
    """Exact t-NN by brute force over all pairs, chunked over queries (any device)."""
    _check(query, ref, t)
    q = query.shape[0]
    idx = torch.empty(q, t, dtype=torch.long, device=query.device)
    d2 = torch.empty(q, t, dtype=query.dtype, device=query.device)
    chunk = max(1, int(chunk_pairs) // max(1, ref.shape[0]))
    ref_b = ref.unsqueeze(0)
    for s in range(0, q, chunk):
        all_d2 = squared_distances(query[s:s + chunk].unsqueeze(1), ref_b)     # [c, N]
        top = torch.topk(all_d2, t, dim=1, largest=False, sorted=True)
        idx[s:s + chunk], d2[s:s + chunk] = top.indices, top.values
    return idx, d2.sqrt()


def three_nn_kdtree(query: torch.Tensor, ref: torch.Tensor, t: int = 3) -> tuple[torch.Tensor, torch.Tensor]:
    """t-NN via a k-d tree on CPU (all cores), re-ranked with :func:`squared_distances`."""
    _check(query, ref, t)
    idx, dist = KdTreeNN(ref, t).query(query.detach().cpu())
    return idx.to(query.device), dist.to(query.device, query.dtype)


class KdTreeNN:
    """A k-d tree over ``ref`` [N, 3] (CPU) answering exact t-NN queries.

    :meth:`candidates` proposes the t + 1 nearest points of many queries in one call
    (``pykdtree``, float32 and OpenMP over all cores, when installed; else scipy's
    ``cKDTree`` with all cores); :meth:`rerank` recomputes their squared distances with
    :func:`squared_distances` and keeps the t smallest (stable), so the result equals
    :func:`three_nn_brute`'s.  ``rerank`` is cheap and can run per block in worker threads.
    """

    def __init__(self, ref: torch.Tensor, t: int = 3):
        _check(ref[:1], ref, t)
        self.ref = ref.detach().cpu().float().contiguous()
        self.t = int(t)
        self.k = min(self.t + 1, self.ref.shape[0])
        try:
            from pykdtree.kdtree import KDTree
            self._tree, self._pykdtree = KDTree(self.ref.numpy()), True
        except ImportError:
            from scipy.spatial import cKDTree
            self._tree, self._pykdtree = cKDTree(self.ref.numpy()), False

    def candidates(self, query: torch.Tensor) -> torch.Tensor:
        """[Q, t + 1] long candidate indices (t + 1 nearest by the tree) of ``query`` [Q, 3]."""
        q = np.ascontiguousarray(query.detach().cpu().float().numpy())
        if self._pykdtree:
            _, ii = self._tree.query(q, k=self.k)
        else:
            _, ii = self._tree.query(q, k=self.k, workers=-1)
        return torch.from_numpy(np.asarray(ii, dtype=np.int64).reshape(q.shape[0], self.k))

    def rerank(self, query: torch.Tensor, cand: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(idx [Q, t] long, dist [Q, t]) from candidates ``cand`` [Q, t + 1] of ``query`` [Q, 3]."""
        cand_d2 = squared_distances(query.detach().float().unsqueeze(1), self.ref[cand])
        if self.k > self.t:
            order = torch.sort(cand_d2, dim=1, stable=True).indices[:, :self.t]
            cand = torch.gather(cand, 1, order)
            cand_d2 = torch.gather(cand_d2, 1, order)
        return cand, cand_d2.sqrt()

    def query(self, query: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(idx [Q, t] long, dist [Q, t]) of ``query`` [Q, 3]."""
        return self.rerank(query, self.candidates(query))


def three_nn(query: torch.Tensor, ref: torch.Tensor, t: int = 3) -> tuple[torch.Tensor, torch.Tensor]:
    """Fast exact t-NN: k-d tree on CPU, chunked brute force on CUDA."""
    if query.device.type == "cpu":
        return three_nn_kdtree(query, ref, t)
    return three_nn_brute(query, ref, t)


def idw_from_distances(dist: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """Paper eq. 1 weights: dist [Q, t] -> w [Q, t], 1/(d + eps) normalised to sum 1."""
    recip = 1.0 / (dist + eps)
    return recip / recip.sum(dim=1, keepdim=True)
