"""Conv_object (object-kernel point convolution PointNet) and Dec_critic.

Both are plain named Sequentials so the inference code can fold BatchNorm and split the
first Linear's weight by input block (``[:, :f_scene]`` acts on the interpolated scene
features, ``[:, f_scene:]`` on the object's per-point features).
"""

from __future__ import annotations

from collections import OrderedDict

import torch
from torch import nn

from .layers import apply_pointwise_max, shared_mlp


class ObjectKernelConv(nn.Module):
    """PointNet over the object kernel at each seed: MLP [f_s + f_o, 128, 128, 128] + max over m.

    forward(scene_at_kernel [B, q, m, f_s], object_feats [B, m, f_o] or [B, q, m, f_o]) -> [B, q, 128].
    Object features [B, m, f_o] are shared by every seed of a row (broadcast, not copied);
    [B, q, m, f_o] gives each seed its own acting object (grouped training batches).
    """

    def __init__(self, scene_dim: int, object_dim: int, widths=(128, 128, 128)):
        super().__init__()
        self.scene_dim, self.object_dim = scene_dim, object_dim
        self.mlp = shared_mlp([scene_dim + object_dim, *widths])
        self.out_dim = widths[-1]

    def forward(self, scene_at_kernel: torch.Tensor, object_feats: torch.Tensor) -> torch.Tensor:
        b, q, m, _ = scene_at_kernel.shape
        obj = object_feats if object_feats.dim() == 4 else object_feats.unsqueeze(1)
        obj = obj.expand(b, q, m, object_feats.shape[-1])
        x = torch.cat([scene_at_kernel, obj], dim=-1)
        return apply_pointwise_max(self.mlp, x, dim=2)


class Critic(nn.Module):
    """Dec_critic: Linear(in, hidden) -> LeakyReLU -> Linear(hidden, 1), no BatchNorm; logits.

    forward(x [..., in_dim]) -> [...] pre-sigmoid logits.
    """

    def __init__(self, in_dim: int, hidden: int = 128):
        super().__init__()
        self.in_dim = in_dim
        self.mlp = nn.Sequential(OrderedDict([
            ("lin0", nn.Linear(in_dim, hidden)),
            ("act0", nn.LeakyReLU()),
            ("lin1", nn.Linear(hidden, 1)),
        ]))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.mlp(x).squeeze(-1)
