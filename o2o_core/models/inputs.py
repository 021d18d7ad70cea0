"""Validation of network inputs: one clear ValueError per problem.

Clouds are float tensors [B, N, 3] (cambase, metres) with N >= 1 and finite values;
query indices are integer tensors [B, q] with values in [0, n); object indices (grouped
batches) are integer tensors [B, q] with values in [0, U), U the number of acting objects.
"""

from __future__ import annotations

import torch


def check_cloud(name: str, x, batch: int | None = None, n: int | None = None) -> torch.Tensor:
    """Return ``x`` as a float tensor [B, N, 3] or raise ValueError naming ``name``."""
    if not isinstance(x, torch.Tensor):
        raise ValueError(f"{name} must be a torch.Tensor [B, N, 3], got {type(x).__name__}")
    if x.dim() != 3 or x.shape[-1] != 3:
        raise ValueError(f"{name} must have shape [B, N, 3], got {tuple(x.shape)}")
    if x.shape[0] == 0 or x.shape[1] == 0:
        raise ValueError(f"{name} is empty: shape {tuple(x.shape)}")
    if not x.is_floating_point():
        raise ValueError(f"{name} must be a floating-point tensor, got {x.dtype}")
    if batch is not None and x.shape[0] != batch:
        raise ValueError(f"{name} has batch size {x.shape[0]}, expected {batch}")
    if n is not None and x.shape[1] != n:
        raise ValueError(f"{name} has {x.shape[1]} points, expected {n}")
    if not bool(torch.isfinite(x).all()):
        raise ValueError(f"{name} contains NaN or infinite values")
    return x


def check_query(query_idx, batch: int, n: int) -> torch.Tensor:
    """Return ``query_idx`` as a long tensor [B, q] with values in [0, n), or raise ValueError."""
    if not isinstance(query_idx, torch.Tensor):
        raise ValueError(f"query_idx must be a torch.Tensor [B, q], got {type(query_idx).__name__}")
    if query_idx.dim() != 2 or query_idx.shape[0] != batch:
        raise ValueError(f"query_idx must have shape [B={batch}, q], got {tuple(query_idx.shape)}")
    if query_idx.is_floating_point() or query_idx.dtype == torch.bool:
        raise ValueError(f"query_idx must be an integer tensor, got {query_idx.dtype}")
    if query_idx.shape[1] == 0:
        raise ValueError("query_idx is empty (q = 0)")
    if bool(((query_idx < 0) | (query_idx >= n)).any()):
        raise ValueError(f"query_idx values must lie in [0, {n})")
    return query_idx.long()


def check_object_index(object_index, batch: int, q: int, objects: int) -> torch.Tensor:
    """Return ``object_index`` as a long tensor [B, q] with values in [0, U), or raise ValueError."""
    if not isinstance(object_index, torch.Tensor):
        raise ValueError(f"object_index must be a torch.Tensor [B, q], got {type(object_index).__name__}")
    if tuple(object_index.shape) != (batch, q):
        raise ValueError(f"object_index must have the shape of query_idx [{batch}, {q}], "
                         f"got {tuple(object_index.shape)}")
    if object_index.is_floating_point() or object_index.dtype == torch.bool:
        raise ValueError(f"object_index must be an integer tensor, got {object_index.dtype}")
    if bool(((object_index < 0) | (object_index >= objects)).any()):
        raise ValueError(f"object_index values must lie in [0, {objects}) (the acting objects given)")
    return object_index.long()

