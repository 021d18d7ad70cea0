"""Validation of the Predictor's inputs: one clear ValueError per problem, nothing dropped.

Clouds are [N, 3] arrays (numpy or torch), cambase, metres.  Empty clouds, wrong shapes,
non-numeric data and NaN/inf values are rejected; nothing is filtered silently.
"""

from __future__ import annotations

import numpy as np
import torch


def as_cloud(name: str, x, min_points: int = 1) -> np.ndarray:
    """``x`` as a float32 numpy array [N, 3], or ValueError naming ``name``."""
    if x is None:
        raise ValueError(f"{name} is missing")
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    try:
        arr = np.asarray(x)
    except Exception as exc:  # ragged lists etc.
        raise ValueError(f"{name} is not an array of points: {exc}") from None
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"{name} must hold numbers, got dtype {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape [N, 3], got {arr.shape}")
    if arr.shape[0] == 0:
        raise ValueError(f"{name} is empty (0 points)")
    if arr.shape[0] < min_points:
        raise ValueError(f"{name} needs at least {min_points} points, got {arr.shape[0]}")
    arr = arr.astype(np.float32, copy=False)
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        raise ValueError(f"{name} has {int(bad.sum())} points with NaN or infinite coordinates "
                         f"(first at index {int(np.flatnonzero(bad)[0])}); remove them before predicting")
    return arr


def as_normals(name: str, x, n: int) -> np.ndarray:
    """Normals [n, 3] float32 (finite, non-zero; re-normalised to unit length)."""
    arr = as_cloud(name, x)
    if arr.shape[0] != n:
        raise ValueError(f"{name} has {arr.shape[0]} rows but the scene has {n} points")
    length = np.linalg.norm(arr, axis=1, keepdims=True)
    if (length[:, 0] < 1e-6).any():
        raise ValueError(f"{name} has zero-length normals (first at index {int(np.flatnonzero(length[:, 0] < 1e-6)[0])})")
    return (arr / length).astype(np.float32)


def positive_int(name: str, value, minimum: int = 1) -> int:
    """An int >= ``minimum`` or ValueError."""
    if isinstance(value, bool) or int(value) != value or int(value) < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)
