"""Single-scale-grouping PointNet++ (segmentation version): Enc_scene and Enc_object.

Frames: both encoders take clouds that the caller has already zero-centred (the
:class:`~o2o_core.models.affordance.AffordanceModel` centres the scene on its box centre
and the object on its box centre).  Following the reference code, the initial per-point
feature is the point's own (centred) position, so the first SA MLP sees 3 + 3 inputs
(relative offset to the ball centre + the point's position) and the last FP layer gets
128 + 3 channels.

Layer sizes (paper appendix; reference ``PointNet2SemSegSSG`` / ``...Shape``):

- Enc_scene: SA MLPs [3,32,32,64], [64,64,64,128], [128,128,128,256], [256,256,256,512];
  FP MLPs [131,128,128,128], [320,256,128], [384,256,256], [768,256,256]; fc 128 -> f.
- Enc_object: SA MLPs [3,64,64,128], [128,128,128,256], global [256,256,256,256];
  FP MLPs [131,128,128,128], [384,256,128], [512,256,256]; fc 128 -> f per point and
  Linear 256 -> f (+BN+ReLU) for the global feature.  (The appendix prints the second
  object FP as [384,256,256]; its output must be 128 to feed the [131,...] layer, as in
  the reference code, so we use [384,256,128].)
"""

from __future__ import annotations

import torch
from torch import nn

from o2o_core.presets import GROUPINGS

from ..ops import (
    ball_query,
    farthest_point_sample,
    gather_points,
    group_points,
    interpolate_idw,
    nearest_in_radius,
)
from .layers import apply_pointwise, apply_pointwise_max, shared_mlp


class SetAbstraction(nn.Module):
    """One SA level: FPS centres, grouping (``"knn"`` or ``"ball"``, :meth:`group`), shared MLP, max-pool.

    forward(xyz [B, N, 3], feats [B, N, C]) -> (new_xyz [B, S, 3], new_feats [B, S, C_out]).
    ``npoint=None`` is the global level: one centre at the origin, every point grouped,
    absolute positions as the offsets (the cloud is zero-centred).

    ``inference_form`` (off by default; :func:`use_inference_form`) computes the same
    function with fewer operations when no gradient is recorded:

    - where the first layer does not widen its input (every level but the first), it is
      split by input block: ``W [x_k - c; f_k] + b`` becomes a per-point part
      ``Wa x_k + Wb f_k`` (N rows, not S·K) that is then gathered, minus a per-centre part
      ``Wa c - b`` (S rows); computed in float32 even under autocast, because the two
      parts nearly cancel for points close to the centre;
    - when the last Linear has no BatchNorm after it (a BN-folded model), its bias and
      ReLU move after the max-pool (``max_k relu(z_k + b) = relu(max_k z_k + b)``, exact
      because both maps are monotonic, also in float rounding), and the pool is ``amax``.

    Equal to the plain form up to float rounding (tested).
    """

    def __init__(self, npoint: int | None, radius: float | None, nsample: int | None, mlp: list[int],
                 grouping: str = "knn"):
        super().__init__()
        if grouping not in GROUPINGS:
            raise ValueError(f"unknown grouping {grouping!r}; expected one of {', '.join(GROUPINGS)}")
        self.npoint, self.radius, self.nsample, self.grouping = npoint, radius, nsample, grouping
        self.mlp = shared_mlp([mlp[0] + 3] + list(mlp[1:]))
        self.inference_form = False

    def group(self, xyz: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Centres and their neighbourhoods: xyz [B, N, 3] -> (new_xyz [B, S, 3], idx [B, S, K] long).

        ``"knn"``: FPS centres in the sampler's order, the K nearest points clipped to the
        radius (:func:`~o2o_core.ops.nearest_in_radius`).  ``"ball"``: FPS centres in
        ascending index order (the FPS backends return the same set in different orders,
        and the next level's ball query depends on its points' order), the first K points
        inside the radius (:func:`~o2o_core.ops.ball_query`).
        """
        centers = farthest_point_sample(xyz, self.npoint)                  # [B, S]
        if self.grouping == "ball":
            centers = centers.sort(dim=-1).values
            new_xyz = gather_points(xyz, centers)                          # [B, S, 3]
            return new_xyz, ball_query(new_xyz, xyz, self.radius, self.nsample)
        new_xyz = gather_points(xyz, centers)
        return new_xyz, nearest_in_radius(new_xyz, xyz, self.radius, self.nsample)

    def forward(self, xyz: torch.Tensor, feats: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.inference_form and not torch.is_grad_enabled():
            return self._forward_inference(xyz, feats)
        if self.npoint is None:
            new_xyz = xyz.new_zeros(xyz.shape[0], 1, 3)
            grouped = torch.cat([xyz, feats], dim=-1).unsqueeze(1)          # [B, 1, N, 3+C]
        else:
            new_xyz, idx = self.group(xyz)                                 # [B, S, 3], [B, S, K]
            # one gather of [x; f] per point, then x_k - c in place: the same values as
            # gathering x and f separately and concatenating [x_k - c; f_k] (S·K rows)
            grouped = group_points(torch.cat([xyz, feats], dim=-1), idx)  # [B, S, K, 3+C]
            grouped[..., :3] -= new_xyz.unsqueeze(2)
        return new_xyz, apply_pointwise_max(self.mlp, grouped, dim=2)

    def _forward_inference(self, xyz: torch.Tensor, feats: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The ``inference_form`` of :meth:`forward` (see the class docstring)."""
        mods = list(self.mlp.children())
        first, rest = mods[0], mods[1:]
        if self.npoint is None:
            new_xyz = xyz.new_zeros(xyz.shape[0], 1, 3)
            h = first(torch.cat([xyz, feats], dim=-1).unsqueeze(1))        # [B, 1, N, c1]
        else:
            new_xyz, idx = self.group(xyz)                                 # [B, S, 3], [B, S, K]
            if first.in_features < first.out_features:
                # a narrow input (the first level: 3 + 3) is cheaper to gather than the
                # wider split layer, so this layer runs as in forward()
                rel = group_points(xyz, idx) - new_xyz.unsqueeze(2)
                h = first(torch.cat([rel, group_points(feats, idx)], dim=-1))  # [B, S, K, c1]
            else:
                h = _split_first_layer(first, xyz, feats, new_xyz, idx)    # [B, S, K, c1]
        lead = h.shape[:-1]
        h = h.reshape(-1, h.shape[-1])
        defer = (len(rest) >= 3 and isinstance(rest[-3], nn.Linear) and isinstance(rest[-2], nn.Identity)
                 and isinstance(rest[-1], nn.ReLU))
        for mod in (rest[:-3] if defer else rest):
            h = mod(h)
        if not defer:
            return new_xyz, h.reshape(*lead, -1).amax(dim=2)
        last = rest[-3]
        pooled = nn.functional.linear(h, last.weight).reshape(*lead, -1).amax(dim=2)
        if last.bias is not None:
            pooled = pooled + last.bias.to(pooled.dtype)
        return new_xyz, pooled.relu_()


def _split_first_layer(first: nn.Linear, xyz, feats, new_xyz, idx) -> torch.Tensor:
    """``first([x_k - c; f_k])`` for every centre c and grouped point k, as gathered
    per-point part minus per-centre part (float32, autocast off).

    xyz [B, N, 3], feats [B, N, C], new_xyz [B, S, 3], idx [B, S, K] -> [B, S, K, c1].
    """
    with torch.autocast(xyz.device.type, enabled=False):
        w = first.weight.float()
        per_point = xyz.float() @ w[:, :3].t() + feats.float() @ w[:, 3:].t()     # [B, N, c1]
        per_centre = new_xyz.float() @ w[:, :3].t()                              # [B, S, c1]
        if first.bias is not None:
            per_centre = per_centre - first.bias.float()
        return group_points(per_point, idx) - per_centre.unsqueeze(2)


def use_inference_form(model: nn.Module, enabled: bool = True) -> nn.Module:
    """Switch every :class:`SetAbstraction` in ``model`` to (or off) its inference form; returns ``model``."""
    for mod in model.modules():
        if isinstance(mod, SetAbstraction):
            mod.inference_form = bool(enabled)
    return model


class FeaturePropagation(nn.Module):
    """One FP level: eq.-1 interpolation (t=3) of coarse features, skip concat, shared MLP.

    forward(xyz [B, N, 3], coarse_xyz [B, S, 3], feats [B, N, C1], coarse_feats [B, S, C2])
    -> [B, N, C_out].  A single coarse point (global level) is broadcast.
    """

    def __init__(self, mlp: list[int], t: int = 3):
        super().__init__()
        self.t = t
        self.mlp = shared_mlp(mlp)

    def forward(self, xyz, coarse_xyz, feats, coarse_feats):
        if coarse_xyz.shape[1] == 1:
            up = coarse_feats.expand(-1, xyz.shape[1], -1)
        else:
            up = interpolate_idw(xyz, coarse_xyz, coarse_feats, self.t)
        return apply_pointwise(self.mlp, torch.cat([up, feats], dim=-1))


class _PointNet2Seg(nn.Module):
    """Shared SA/FP plumbing; subclasses give the level sizes."""

    def _run(self, xyz: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        level_xyz, level_feats = [xyz], [xyz]
        for sa in self.sa:
            new_xyz, new_feats = sa(level_xyz[-1], level_feats[-1])
            level_xyz.append(new_xyz)
            level_feats.append(new_feats)
        bottleneck = level_feats[-1]
        for i in range(len(self.fp) - 1, -1, -1):
            level_feats[i] = self.fp[i](level_xyz[i], level_xyz[i + 1], level_feats[i], level_feats[i + 1])
        return level_feats[0], bottleneck


class SceneEncoder(_PointNet2Seg):
    """Enc_scene: centred scene [B, n, 3] -> per-point features F_S [B, n, f]."""

    def __init__(self, npoints, radii, nsample: int, feat_dim: int = 128, t: int = 3, grouping: str = "knn"):
        super().__init__()
        mlps = [[3, 32, 32, 64], [64, 64, 64, 128], [128, 128, 128, 256], [256, 256, 256, 512]]
        self.sa = nn.ModuleList(SetAbstraction(p, r, nsample, m, grouping) for p, r, m in zip(npoints, radii, mlps))
        fps_ = [[131, 128, 128, 128], [320, 256, 128], [384, 256, 256], [768, 256, 256]]
        self.fp = nn.ModuleList(FeaturePropagation(m, t) for m in fps_)
        self.fc = shared_mlp([128, feat_dim])
        self.out_dim = feat_dim

    def forward(self, xyz: torch.Tensor) -> torch.Tensor:
        per_point, _ = self._run(xyz)
        return apply_pointwise(self.fc, per_point)


class ObjectEncoder(_PointNet2Seg):
    """Enc_object: centred object [B, m, 3] -> (F_O [B, m, f], F_g [B, f]).

    ``per_point=False`` (methods without Conv_object: ablated, b-3branch) builds only the
    SA levels and the global head, so no parameter goes unused (DDP-safe); F_O is then an
    empty [B, m, 0] tensor.
    """

    def __init__(self, npoints, radii, nsample: int, feat_dim: int = 128, t: int = 3, per_point: bool = True,
                 grouping: str = "knn"):
        super().__init__()
        self.per_point = per_point
        self.sa = nn.ModuleList([
            SetAbstraction(npoints[0], radii[0], nsample, [3, 64, 64, 128], grouping),
            SetAbstraction(npoints[1], radii[1], nsample, [128, 128, 128, 256], grouping),
            SetAbstraction(None, None, None, [256, 256, 256, 256], grouping),   # global: no grouping
        ])
        fp_mlps = [[131, 128, 128, 128], [384, 256, 128], [512, 256, 256]] if per_point else []
        self.fp = nn.ModuleList(FeaturePropagation(m, t) for m in fp_mlps)
        self.fc = shared_mlp([128, feat_dim]) if per_point else None
        self.fc_global = shared_mlp([256, feat_dim])
        self.out_dim = feat_dim if per_point else 0
        self.global_dim = feat_dim

    def forward(self, xyz: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        per_point, bottleneck = self._run(xyz)
        global_feat = self.fc_global(bottleneck.squeeze(1))
        if self.fc is None:
            return xyz.new_zeros(*xyz.shape[:2], 0), global_feat
        return apply_pointwise(self.fc, per_point), global_feat
