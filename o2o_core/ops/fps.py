"""Farthest point sampling (FPS), deterministic, CPU and CUDA.

Frame-free: works on any ``[B, N, 3]`` positions (metres).  Two backends:

- ``"torch"``: k iterations of vectorised [B, N] work in plain PyTorch (the reference
  path, and the only one on CUDA).  Returns samples in FPS order.
- ``"open3d"``: open3d's C++ ``farthest_point_down_sample`` per cloud (CPU only).
  Measured here at one thread, same run: 10000 -> 1000 in 28 ms vs 196 ms (torch),
  1024 -> 256 in 0.3 ms vs 8 ms, 40000 -> 10000 in 0.66 s vs 1.85 s.  It returns the
  same *set* as the torch path (up to float near-ties: it computes in float64) but in
  ascending index order, not FPS order; every consumer in this project (SA centres,
  seeds, downsampling) is order-independent.  When the cloud runs out of distinct points
  (exact duplicates) open3d may repeat a chosen index; that cloud is then recomputed by
  the torch path so the no-repeat rule below always holds.
- ``"auto"`` (default): open3d on CPU when it imports, torch otherwise.

Measure with ``python -m o2o_core.benchmarks.network``.
"""

from __future__ import annotations

import numpy as np
import torch

BACKENDS = ("auto", "torch", "open3d")


def _starts(xyz: torch.Tensor, start, generator) -> torch.Tensor:
    batch, n, _ = xyz.shape
    if start is None:
        first = torch.randint(0, n, (batch,), generator=generator, device="cpu")
    elif isinstance(start, torch.Tensor):
        first = start.detach().to(device="cpu", dtype=torch.long).reshape(batch)
    else:
        first = torch.full((batch,), int(start), dtype=torch.long)
    if bool(((first < 0) | (first >= n)).any()):
        raise ValueError(f"FPS start index out of range [0, {n})")
    return first.to(xyz.device)


def _fps_torch(xyz: torch.Tensor, take: int, first: torch.Tensor) -> torch.Tensor:
    batch, n, _ = xyz.shape
    device = xyz.device
    coords = xyz.detach().float().permute(2, 0, 1).contiguous()   # [3, B, N]: contiguous rows
    out = torch.empty(batch, take, dtype=torch.long, device=device)
    rows = torch.arange(batch, device=device)
    min_d = torch.full((batch, n), float("inf"), device=device)
    current = first
    for i in range(take):
        out[:, i] = current
        center = coords[:, rows, current].unsqueeze(-1)           # [3, B, 1]
        diff = coords - center
        d = diff[0].square()
        d.addcmul_(diff[1], diff[1]).addcmul_(diff[2], diff[2])
        torch.minimum(min_d, d, out=min_d)
        min_d[rows, current] = -1.0          # chosen points lose every later tie
        current = torch.argmax(min_d, dim=1)
    return out


def _open3d():
    try:
        import open3d
    except (ImportError, OSError):
        return None
    return open3d


def _fps_open3d(o3d, xyz: torch.Tensor, take: int, first: torch.Tensor) -> torch.Tensor:
    pts = xyz.detach().cpu().double().numpy()
    n = pts.shape[1]
    tag = np.zeros((n, 3))
    tag[:, 0] = np.arange(n)             # carries each point's index through the sampler
    out = np.empty((pts.shape[0], take), dtype=np.int64)
    for b in range(pts.shape[0]):
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts[b]))
        cloud.colors = o3d.utility.Vector3dVector(tag)
        picked = np.asarray(cloud.farthest_point_down_sample(take, int(first[b])).colors)[:, 0]
        picked = np.rint(picked).astype(np.int64)
        if len(np.unique(picked)) < take:                    # duplicates exhausted: exact rule
            picked = np.sort(_fps_torch(xyz[b:b + 1].cpu(), take, first[b:b + 1].cpu())[0].numpy())
        out[b] = picked
    return torch.from_numpy(out).to(xyz.device)


def farthest_point_sample(xyz: torch.Tensor, k: int, start: int | torch.Tensor | None = 0,
                          generator: torch.Generator | None = None, backend: str = "auto") -> torch.Tensor:
    """Indices of k farthest-point samples of each cloud.

    Args:
        xyz: [B, N, 3] float positions.
        k: number of samples (>= 1).  When k > N all N points are taken and then repeated
            cyclically, so the result still has k columns.
        start: index of the first sample for every cloud (default 0: fully
            deterministic), a long tensor [B] of per-cloud starts, or ``None`` to draw
            the start uniformly with ``generator`` (seeded => reproducible).
        generator: torch.Generator used only when ``start`` is None.
        backend: ``"auto"`` | ``"torch"`` | ``"open3d"`` (module docstring).

    Returns:
        [B, k] long indices into N; FPS order for the torch backend, ascending for
        open3d.  Ties go to the lowest index; an already chosen point is never chosen
        again while unchosen points remain, even when they duplicate chosen ones.
    """
    if xyz.dim() != 3 or xyz.shape[-1] != 3:
        raise ValueError(f"xyz must have shape [B, N, 3], got {tuple(xyz.shape)}")
    batch, n, _ = xyz.shape
    if n == 0:
        raise ValueError("farthest_point_sample needs a non-empty cloud (N = 0)")
    if int(k) < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    if backend not in BACKENDS:
        raise ValueError(f"unknown FPS backend {backend!r}; expected one of {BACKENDS}")
    k = int(k)
    first = _starts(xyz, start, generator)
    take = min(k, n)
    o3d = None
    if backend != "torch" and xyz.device.type == "cpu":
        o3d = _open3d()
        if o3d is None and backend == "open3d":
            raise ValueError("FPS backend 'open3d' requested but open3d cannot be imported")
    elif backend == "open3d":
        raise ValueError("FPS backend 'open3d' runs on CPU tensors only")
    if o3d is not None and take < n:
        out = _fps_open3d(o3d, xyz, take, first)
    elif take == n and o3d is not None:
        out = torch.arange(n, device=xyz.device).expand(batch, n).clone()   # every point, ascending
    else:
        out = _fps_torch(xyz, take, first)
    if take < k:
        out = out[:, torch.arange(k, device=xyz.device) % take]
    return out
