"""Components that turn the O2O-Afford network into the paper's baselines.

- :class:`PosNorSceneEncoder` (b-posnor): the scene's per-point feature is its centred
  position and its unit normal, [B, n, 6]; no scene PointNet++.
- :class:`BoxObjectEncoder` (b-bbox): the acting object is reduced to its 6-d
  axis-aligned box (min corner, max corner after box-centring, i.e. ±size/2).  Its global
  feature is an MLP of those 6 numbers; its object kernel is the 26 points of the box's
  3x3x3 surface lattice (corners, edge midpoints, face centres), each with an MLP feature
  of (lattice coordinate, box), so the correlation with the scene still happens but
  knows only the box, not the shape.
- :class:`SeedPositionBranch` (b-3branch): MLP of the centred seed position; b-3branch
  concatenates it with a global scene feature (max-pool of Enc_scene) and the object's
  global feature — three branches, no correlation between the two clouds.
"""

from __future__ import annotations

import itertools

import torch
from torch import nn

from .layers import apply_pointwise, shared_mlp

#: The 26 points of {-1, 0, 1}^3 without the centre, in units of half the box size.
BOX_LATTICE = torch.tensor([p for p in itertools.product((-1.0, 0.0, 1.0), repeat=3) if any(p)])


class PosNorSceneEncoder(nn.Module):
    """Centred scene [B, n, 3] + normals [B, n, 3] -> [B, n, 6] (no learned weights)."""

    out_dim = 6

    def forward(self, xyz: torch.Tensor, normals: torch.Tensor) -> torch.Tensor:
        return torch.cat([xyz, normals.to(xyz.dtype)], dim=-1)


class BoxObjectEncoder(nn.Module):
    """Centred object [B, m, 3] -> (F_O [B, 26, f] on the box lattice, F_g [B, f])."""

    def __init__(self, feat_dim: int = 128):
        super().__init__()
        self.point_mlp = shared_mlp([3 + 6, 128, feat_dim])
        self.global_mlp = shared_mlp([6, 128, feat_dim])
        self.register_buffer("lattice", BOX_LATTICE.clone(), persistent=False)
        self.out_dim = self.global_dim = feat_dim

    @staticmethod
    def box6(xyz: torch.Tensor) -> torch.Tensor:
        """[B, m, 3] -> [B, 6] = (min corner, max corner)."""
        return torch.cat([xyz.min(dim=1).values, xyz.max(dim=1).values], dim=-1)

    def kernel_points(self, xyz: torch.Tensor) -> torch.Tensor:
        """The lattice scaled to the box: [B, m, 3] -> [B, 26, 3] (box-centred frame)."""
        half = (xyz.max(dim=1).values - xyz.min(dim=1).values) / 2
        return self.lattice.to(xyz.dtype).unsqueeze(0) * half.unsqueeze(1)

    def forward(self, xyz: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        box = self.box6(xyz)
        lat = self.lattice.to(xyz.dtype).unsqueeze(0).expand(xyz.shape[0], -1, -1)
        per_point = torch.cat([lat, box.unsqueeze(1).expand(-1, lat.shape[1], -1)], dim=-1)
        return apply_pointwise(self.point_mlp, per_point), self.global_mlp(box)


class SeedPositionBranch(nn.Module):
    """Centred seed positions [B, q, 3] -> [B, q, f]: MLP [3, 64, f]."""

    def __init__(self, feat_dim: int = 128):
        super().__init__()
        self.mlp = shared_mlp([3, 64, feat_dim])
        self.out_dim = feat_dim

    def forward(self, seeds: torch.Tensor) -> torch.Tensor:
        return apply_pointwise(self.mlp, seeds)
