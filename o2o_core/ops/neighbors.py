"""k-nearest-neighbour and ball queries, deterministic, CPU and CUDA.

Shapes: ``query`` [B, Q, 3], ``ref`` [B, N, 3] (same frame, metres).  Results are
``dist`` [B, Q, k] (Euclidean, ascending) and ``idx`` [B, Q, k] long into N.

Backends (``backend=``):

- ``"brute"``: pairwise distances in chunks of queries (``torch.cdist`` + ``topk``);
  the path on CUDA, and on CPU for small problems.
- ``"kdtree"``: ``scipy.spatial.cKDTree`` per cloud; on CPU it wins by orders of magnitude
  at the paper's sizes (1M queries into 10k points: ~0.5 s versus ~30 s brute force on
  this machine).  The query runs on one thread below :data:`KDTREE_THREADED_MIN_QUERIES`
  queries per cloud and on all cores (``workers=-1``) above; the thread count only splits
  the queries between threads, so the neighbours are the same either way.
- ``"auto"`` (default): kdtree on CPU when Q·N per cloud exceeds :data:`KDTREE_MIN_PAIRS`,
  brute force otherwise and always on CUDA.

Both backends return the same neighbours up to ties between equidistant points; the
distances are recomputed in torch from the chosen indices so their float values agree.
Neither result carries gradients (positions are constants of the search), matching the
PointNet++ CUDA ops.
"""

from __future__ import annotations

import numpy as np
import torch

from .gather import gather_points

#: CPU problems with more query x reference pairs per cloud than this use the k-d tree
#: (measured: at 256 x 1024 pairs, batch 32, the tree is ~4x faster; at 64 x 128 brute force wins).
KDTREE_MIN_PAIRS = 1 << 15
#: Below this many queries per cloud the k-d tree query runs on the calling thread: starting
#: the query threads costs more than they save (AMD EPYC Zen 3, 2 cores, shared: 1024
#: queries into 1024 points, k = 3, build + query 1.1 ms on one thread vs 4.1 ms with
#: ``workers=-1``; at 16384 queries 17 vs 19 ms).
KDTREE_THREADED_MIN_QUERIES = 1 << 14
#: Brute force keeps at most this many pairwise distances in memory at once (CPU / CUDA).
BRUTE_CHUNK_PAIRS = 1 << 24
BRUTE_CHUNK_PAIRS_CUDA = 1 << 26
BACKENDS = ("auto", "brute", "kdtree")


def _check(query: torch.Tensor, ref: torch.Tensor, k: int, backend: str) -> None:
    for name, t in (("query", query), ("ref", ref)):
        if t.dim() != 3 or t.shape[-1] != 3:
            raise ValueError(f"{name} must have shape [B, *, 3], got {tuple(t.shape)}")
    if query.shape[0] != ref.shape[0]:
        raise ValueError(f"batch sizes differ: query {query.shape[0]} vs ref {ref.shape[0]}")
    if ref.shape[1] == 0:
        raise ValueError("neighbour search needs a non-empty reference cloud (N = 0)")
    if int(k) < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {BACKENDS}")


def _knn_brute(query: torch.Tensor, ref: torch.Tensor, k: int) -> torch.Tensor:
    batch, q, _ = query.shape
    n = ref.shape[1]
    idx = torch.empty(batch, q, k, dtype=torch.long, device=query.device)
    budget = BRUTE_CHUNK_PAIRS_CUDA if query.device.type == "cuda" else BRUTE_CHUNK_PAIRS
    chunk = max(1, budget // max(1, n * batch))
    # GEMM-based distances on CUDA (fast; only near-ties within ~1e-6 m may reorder, and the
    # returned distances are recomputed exactly); the exact difference form on CPU.
    mode = "use_mm_for_euclid_dist" if query.device.type == "cuda" else "donot_use_mm_for_euclid_dist"
    for s in range(0, q, chunk):
        d2 = torch.cdist(query[:, s:s + chunk], ref, compute_mode=mode)
        idx[:, s:s + chunk] = torch.topk(d2, k, dim=-1, largest=False, sorted=True).indices
    return idx


def _knn_kdtree(query: torch.Tensor, ref: torch.Tensor, k: int) -> torch.Tensor:
    from scipy.spatial import cKDTree

    q_np = query.detach().cpu().double().numpy()
    r_np = ref.detach().cpu().double().numpy()
    out = np.empty((query.shape[0], query.shape[1], k), dtype=np.int64)
    workers = -1 if query.shape[1] >= KDTREE_THREADED_MIN_QUERIES else 1
    for b in range(query.shape[0]):
        _, ii = cKDTree(r_np[b]).query(q_np[b], k=k, workers=workers)
        out[b] = ii.reshape(query.shape[1], k)
    return torch.from_numpy(out).to(query.device)


def _choose(query: torch.Tensor, ref: torch.Tensor, backend: str) -> str:
    if backend != "auto":
        return backend
    if query.device.type != "cpu":
        return "brute"
    return "kdtree" if query.shape[1] * ref.shape[1] > KDTREE_MIN_PAIRS else "brute"


def knn(query: torch.Tensor, ref: torch.Tensor, k: int,
        backend: str = "auto") -> tuple[torch.Tensor, torch.Tensor]:
    """k nearest reference points of every query point.

    Args:
        query: [B, Q, 3]; ref: [B, N, 3]; k >= 1; backend: see module docstring.

    Returns:
        (dist [B, Q, k] Euclidean ascending, idx [B, Q, k] long).  When N < k the
        N neighbours found are padded by repeating the farthest one, so callers that
        average over neighbours (eq. 1) stay correct.
    """
    _check(query, ref, k, backend)
    k = int(k)
    k_eff = min(k, ref.shape[1])
    with torch.no_grad():
        if query.shape[1] == 0:
            idx = torch.zeros(query.shape[0], 0, k_eff, dtype=torch.long, device=query.device)
        elif _choose(query, ref, backend) == "kdtree":
            idx = _knn_kdtree(query, ref, k_eff)
        else:
            idx = _knn_brute(query.float(), ref.float(), k_eff)
        if k_eff < k:
            idx = torch.cat([idx, idx[..., -1:].expand(*idx.shape[:-1], k - k_eff)], dim=-1)
        dist = (query.detach().unsqueeze(2) - gather_points(ref.detach(), idx)).norm(dim=-1)
    return dist, idx


def ball_query(centers: torch.Tensor, points: torch.Tensor, radius: float, nsample: int,
               backend: str = "auto") -> torch.Tensor:
    """Neighbourhoods of radius ``radius`` around ``centers`` [B, S, 3] in ``points`` [B, N, 3].

    Takes the ``nsample`` *nearest* points within the radius (not the first ones in index
    order as the PointNet++ CUDA kernel does: the result does not depend on the point
    order of a scan).  Empty slots repeat the nearest point, which is always kept even
    when it lies outside the radius, so every neighbourhood is non-empty.

    Returns:
        idx [B, S, nsample] long into N.
    """
    if not float(radius) > 0:
        raise ValueError(f"radius must be > 0, got {radius}")
    dist, idx = knn(centers, points, nsample, backend=backend)
    outside = dist > float(radius)
    outside[..., 0] = False
    return torch.where(outside, idx[..., :1].expand_as(idx), idx)
