"""Farthest point sampling (FPS), deterministic, in plain PyTorch (CPU and CUDA).

Frame-free: works on any ``[B, N, 3]`` positions (metres).  The loop runs k iterations
of fully vectorised [B, N] work, so it costs O(k·N) per cloud; on this 2-core CPU
k = 1000 of N = 10000 takes ~0.1 s (``python -m o2o_core.models.benchmark``).
"""

from __future__ import annotations

import torch


def farthest_point_sample(xyz: torch.Tensor, k: int, start: int | torch.Tensor | None = 0,
                          generator: torch.Generator | None = None) -> torch.Tensor:
    """Indices of k farthest-point samples of each cloud.

    Args:
        xyz: [B, N, 3] float positions.
        k: number of samples (>= 1).  When k > N the N points are all taken in FPS order
            and the order is then repeated cyclically, so the result still has k columns.
        start: index of the first sample for every cloud (default 0: fully
            deterministic), a long tensor [B] of per-cloud starts, or ``None`` to draw
            the start uniformly with ``generator`` (seeded => reproducible).
        generator: torch.Generator used only when ``start`` is None.

    Returns:
        [B, k] long indices into N.  Ties (duplicate points) go to the lowest index;
        an already chosen point is never chosen again while unchosen points remain,
        even when they are exact duplicates of chosen ones.
    """
    if xyz.dim() != 3 or xyz.shape[-1] != 3:
        raise ValueError(f"xyz must have shape [B, N, 3], got {tuple(xyz.shape)}")
    batch, n, _ = xyz.shape
    if n == 0:
        raise ValueError("farthest_point_sample needs a non-empty cloud (N = 0)")
    if int(k) < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    k = int(k)
    device = xyz.device
    if start is None:
        first = torch.randint(0, n, (batch,), generator=generator, device="cpu").to(device)
    elif isinstance(start, torch.Tensor):
        first = start.to(device=device, dtype=torch.long).reshape(batch)
    else:
        first = torch.full((batch,), int(start), dtype=torch.long, device=device)
    if bool(((first < 0) | (first >= n)).any()):
        raise ValueError(f"FPS start index out of range [0, {n})")
    take = min(k, n)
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
    if take < k:
        reps = torch.arange(k, device=device) % take
        out = out[:, reps]
    return out
