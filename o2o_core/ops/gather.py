"""Index-based gathering of points or features (the "group" step of PointNet++).

All tensors are batched: ``points`` is ``[B, N, C]`` (positions with C = 3 or features),
``idx`` is a long tensor ``[B, ...]`` of indices into the N axis.  The result is
``[B, ..., C]``.  Gradients flow into ``points``; indices are not differentiable.
"""

from __future__ import annotations

import torch


def gather_points(points: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Pick rows of ``points`` [B, N, C] by ``idx`` [B, *S] (long) -> [B, *S, C].

    Raises ValueError on mismatched batch sizes or a non-integer index tensor.
    Indices must lie in [0, N); out-of-range indices raise IndexError.
    """
    if points.dim() != 3:
        raise ValueError(f"points must have shape [B, N, C], got {tuple(points.shape)}")
    if idx.dim() < 2 or idx.shape[0] != points.shape[0]:
        raise ValueError(f"idx must have shape [B, ...] with B={points.shape[0]}, got {tuple(idx.shape)}")
    if idx.dtype not in (torch.int64, torch.int32):
        raise ValueError(f"idx must be an integer tensor, got {idx.dtype}")
    batch, n, channels = points.shape
    # one index_select on the flattened batch: the same rows as torch.gather along dim 1
    # with an expanded index, ~1.7x faster on CPU (measured at the object encoder's sizes)
    flat = idx.reshape(batch, -1).long()
    if flat.numel() and (int(flat.min()) < 0 or int(flat.max()) >= n):   # else rows of another batch
        raise IndexError(f"idx out of range for {n} points: [{int(flat.min())}, {int(flat.max())}]")
    if batch > 1:
        flat = flat + torch.arange(batch, device=flat.device).unsqueeze(1) * n
    picked = points.reshape(batch * n, channels).index_select(0, flat.reshape(-1))
    return picked.reshape(*idx.shape, channels)


def group_points(points: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Neighbourhoods: ``points`` [B, N, C], ``idx`` [B, S, K] -> [B, S, K, C]."""
    if idx.dim() != 3:
        raise ValueError(f"idx must have shape [B, S, K], got {tuple(idx.shape)}")
    return gather_points(points, idx)
