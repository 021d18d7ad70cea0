"""Fold eval-mode BatchNorm into the preceding Linear, for the fast inference path.

``shared_mlp`` blocks (o2o_core.models.layers) are ``Linear(no bias) -> BatchNorm1d ->
ReLU``.  In eval mode BN is the affine map ``(y - mean) * s + beta`` with
``s = gamma / sqrt(var + eps)``, so ``BN(W x) = (s * W) x + (beta - mean * s)``: one
Linear with weight ``W' = diag(s) W`` and bias ``b' = beta - mean * s``.  Exact up to
float rounding (computed in float64, stored in float32).
"""

from __future__ import annotations

import torch
from torch import nn


def fold_linear_bn(linear: nn.Linear, bn: nn.BatchNorm1d | None) -> tuple[torch.Tensor, torch.Tensor]:
    """(weight [out, in], bias [out]) float32 of ``bn(linear(x))`` in eval mode."""
    w = linear.weight.detach().double()
    b = linear.bias.detach().double() if linear.bias is not None else torch.zeros(w.shape[0], dtype=torch.float64,
                                                                                   device=w.device)
    if bn is not None:
        if bn.running_mean is None or bn.running_var is None:
            raise ValueError("cannot fold a BatchNorm without running statistics")
        scale = bn.running_var.detach().double().add(bn.eps).rsqrt()
        if bn.weight is not None:
            scale = scale * bn.weight.detach().double()
        shift = -bn.running_mean.detach().double() * scale
        if bn.bias is not None:
            shift = shift + bn.bias.detach().double()
        w = w * scale[:, None]
        b = b * scale + shift
    return w.float(), b.float()


def fold_shared_mlp(mlp: nn.Sequential) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """Folded (weight, bias) per Linear of a Linear/BN/ReLU stack, in order.

    Every Linear must be followed (optionally through a BN) by a ReLU, as in
    ``shared_mlp``; anything else raises ValueError (the fast path would be wrong).
    """
    mods = list(mlp.children())
    out, i = [], 0
    while i < len(mods):
        lin = mods[i]
        if not isinstance(lin, nn.Linear):
            raise ValueError(f"expected a Linear at position {i} of the MLP, got {type(lin).__name__}")
        bn = mods[i + 1] if i + 1 < len(mods) and isinstance(mods[i + 1], nn.BatchNorm1d) else None
        j = i + (2 if bn is not None else 1)
        if j >= len(mods) or not isinstance(mods[j], nn.ReLU):
            raise ValueError("every Linear(+BN) of the kernel MLP must be followed by a ReLU")
        out.append(fold_linear_bn(lin, bn))
        i = j + 1
    return out


def fold_model_batchnorm(model: nn.Module) -> nn.Module:
    """A deep copy of ``model`` (eval mode) with every Linear -> BatchNorm1d pair folded.

    Inside each ``nn.Sequential`` a Linear directly followed by a BatchNorm1d becomes one
    Linear with bias (:func:`fold_linear_bn`) and the BatchNorm becomes ``nn.Identity``:
    the same function in eval mode, one pass over the activations fewer per layer.
    """
    import copy

    folded = copy.deepcopy(model).eval()
    for seq in folded.modules():
        if not isinstance(seq, nn.Sequential):
            continue
        names = list(seq._modules)
        for a, b in zip(names[:-1], names[1:]):
            lin, bn = seq._modules[a], seq._modules[b]
            if isinstance(lin, nn.Linear) and isinstance(bn, nn.BatchNorm1d):
                w, bias = fold_linear_bn(lin, bn)
                new = nn.Linear(lin.in_features, lin.out_features, bias=True).to(w.device)
                with torch.no_grad():
                    new.weight.copy_(w)
                    new.bias.copy_(bias)
                seq._modules[a] = new
                seq._modules[b] = nn.Identity()
    return folded
