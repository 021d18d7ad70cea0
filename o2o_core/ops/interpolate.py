"""Inverse-distance-weighted feature interpolation (paper eq. 1; PointNet++ feature propagation).

``F(o) = sum_l w_l F(e_l) / sum_l w_l`` with ``w_l = 1 / (||o - e_l||_2 + eps)`` over the
t nearest reference points e_l (t = 3 in the paper).  A query point that coincides with
a reference point gets (numerically) exactly that point's feature.
"""

from __future__ import annotations

import torch

from .gather import gather_points
from .neighbors import knn

#: Added to distances so coincident points do not divide by zero (as the reference code).
IDW_EPS = 1e-8


def idw_weights(query: torch.Tensor, ref: torch.Tensor, t: int = 3,
                backend: str = "auto") -> tuple[torch.Tensor, torch.Tensor]:
    """Neighbours and normalised weights: query [B, Q, 3], ref [B, N, 3] -> (idx [B, Q, t], w [B, Q, t]).

    The weights sum to 1 over t and carry no gradient (positions are not learned).
    """
    dist, idx = knn(query, ref, t, backend=backend)
    recip = 1.0 / (dist + IDW_EPS)
    return idx, recip / recip.sum(dim=-1, keepdim=True)


def interpolate_features(features: torch.Tensor, idx: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Apply precomputed neighbours: features [B, N, C], idx/weights [B, Q, t] -> [B, Q, C].

    Linear in ``features`` (gradients flow into them), so W·interp(F) = interp(W·F).
    """
    if idx.shape != weights.shape:
        raise ValueError(f"idx {tuple(idx.shape)} and weights {tuple(weights.shape)} differ")
    picked = gather_points(features, idx)                   # [B, Q, t, C]
    return (picked * weights.unsqueeze(-1).to(picked.dtype)).sum(dim=2)


def interpolate_idw(query: torch.Tensor, ref: torch.Tensor, features: torch.Tensor, t: int = 3,
                    backend: str = "auto") -> torch.Tensor:
    """Features at ``query`` [B, Q, 3] from ``features`` [B, N, C] living on ``ref`` [B, N, 3] -> [B, Q, C]."""
    if features.dim() != 3 or features.shape[:2] != ref.shape[:2]:
        raise ValueError(f"features must have shape [B, N, C] matching ref {tuple(ref.shape[:2])}, "
                         f"got {tuple(features.shape)}")
    idx, w = idw_weights(query, ref, t, backend=backend)
    return interpolate_features(features, idx, w)
