"""k-nearest-neighbour and ball queries, deterministic, CPU and CUDA.

- :func:`knn`: the k nearest reference points of every query.
- :func:`nearest_in_radius`: kNN clipped to a radius (the ``"knn"`` grouping of the set
  abstractions); independent of the point order.
- :func:`ball_query`: PointNet++'s ball query, the first k points strictly inside the
  radius in index order (the ``"ball"`` grouping); vectorised torch, no ``backend``.

Shapes: ``query`` [B, Q, 3], ``ref`` [B, N, 3] (same frame, metres).  Results are
``dist`` [B, Q, k] (Euclidean, ascending) and ``idx`` [B, Q, k] long into N.

Backends of :func:`knn` and :func:`nearest_in_radius` (``backend=``):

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


def nearest_in_radius(centers: torch.Tensor, points: torch.Tensor, radius: float, nsample: int,
                      backend: str = "auto") -> torch.Tensor:
    """kNN grouping clipped to a radius: the ``nsample`` *nearest* points of each centre.

    centers [B, S, 3], points [B, N, 3] -> idx [B, S, nsample] int64 into N.

    Neighbours farther than ``radius`` are replaced by the nearest point, which is always
    kept even when it lies outside the radius, so every neighbourhood is non-empty.  With
    enough points inside the ball this is plain kNN: the receptive field follows the point
    density, not the radius (the ``"knn"`` grouping of the set abstractions; the shipped
    weights were trained with it).  The result does not depend on the point order.
    """
    if not float(radius) > 0:
        raise ValueError(f"radius must be > 0, got {radius}")
    dist, idx = knn(centers, points, nsample, backend=backend)
    outside = dist > float(radius)
    outside[..., 0] = False
    return torch.where(outside, idx[..., :1].expand_as(idx), idx)


#: Ball query computes the distances of at most this many centre x point pairs at once
#: (cache-sized blocks, ~1 MB of float32 distances).
BALL_CHUNK_PAIRS = 1 << 18
BALL_SAMPLES = ("first", "random")


def squared_distances(centers: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """``dx*dx + dy*dy + dz*dz`` in the inputs' dtype: [B, S, 3], [B, N, 3] -> [B, S, N].

    The operation order is fixed (the PointNet++ kernel's), so the same inputs give the same
    bits on CPU and CUDA; :func:`ball_query` compares these with ``radius * radius``.
    """
    dx, dy, dz = (centers[..., a].unsqueeze(2) - points[..., a].unsqueeze(1) for a in range(3))
    return dx * dx + dy * dy + dz * dz


def ball_query(centers: torch.Tensor, points: torch.Tensor, radius: float, nsample: int,
               sample: str = "first", generator: torch.Generator | None = None) -> torch.Tensor:
    """PointNet++ ball query: up to ``nsample`` points within ``radius`` of each centre.

    Args:
        centers: [B, S, 3]; points: [B, N, 3] (same frame, metres).
        radius: r > 0.  A point is inside when its squared distance is strictly below
            ``r * r``, both in float32 (:func:`squared_distances`), as the PointNet++ CUDA
            kernel decides; a point exactly at r is outside.
        nsample: k >= 1.
        sample: ``"first"`` (PointNet++): the first k inside in index order, ascending;
            ``"random"``: k inside drawn uniformly without replacement (``generator``),
            listed in index order too.
        generator: torch.Generator on the inputs' device, for ``sample="random"``.

    Returns:
        idx [B, S, nsample] int64 into N.  A ball with fewer than k points inside is padded
        by repeating the first one found; a centre taken from ``points`` always finds
        itself.  A ball with nothing inside (a centre away from every point) holds k copies
        of the nearest point (lowest index among equals), where the PointNet++ kernel would
        leave index 0.

    Vectorised torch on the inputs' device (CPU and CUDA give the same indices), in blocks
    of centres (:data:`BALL_CHUNK_PAIRS`); no gradient.  The result depends on the point
    order, by design: that is the reference's grouping.
    """
    _check(centers, points, nsample, "auto")
    if not float(radius) > 0:
        raise ValueError(f"radius must be > 0, got {radius}")
    if sample not in BALL_SAMPLES:
        raise ValueError(f"unknown ball-query sample {sample!r}; expected one of {BALL_SAMPLES}")
    batch, s_count, _ = centers.shape
    n, k = points.shape[1], int(nsample)
    out = torch.empty(batch, s_count, k, dtype=torch.long, device=centers.device)
    c32, p32 = centers.detach().float(), points.detach().float()
    r2 = torch.tensor(float(radius), dtype=torch.float32).square().item()   # float32(r) * float32(r)
    k_eff = min(k, n)
    chunk = max(1, BALL_CHUNK_PAIRS // max(1, n * batch))
    order = torch.arange(n, dtype=torch.int32, device=centers.device)
    slot = torch.arange(k, device=centers.device)
    with torch.no_grad():
        for s in range(0, s_count, chunk):
            d2 = squared_distances(c32[:, s:s + chunk], p32)                 # [B, c, N]
            inside = d2 < r2
            if sample == "first":
                # inside points keep their index as key, the others sort after every index
                keys = torch.where(inside, order, n)
                picked = torch.topk(keys, k_eff, dim=-1, largest=False, sorted=True).values.long()
            else:
                keys = torch.where(inside, torch.rand(d2.shape, generator=generator, device=d2.device), 2.0)
                picked = torch.topk(keys, k_eff, dim=-1, largest=False, sorted=False).indices
                picked = torch.where(inside.gather(-1, picked), picked, n).sort(dim=-1).values
            count = (picked < n).sum(dim=-1, keepdim=True)                   # [B, c, 1], at most k_eff
            first = picked[..., :1]
            empty = count == 0
            if bool(empty.any()):                                            # nothing inside: the nearest
                first = torch.where(empty, d2.argmin(dim=-1, keepdim=True), first)
            if k_eff < k:
                picked = torch.cat([picked, picked.new_full((*picked.shape[:-1], k - k_eff), n)], dim=-1)
            out[:, s:s + chunk] = torch.where(slot < count, picked, first)
    return out
