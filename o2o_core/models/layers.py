"""Plain building blocks: point-wise shared MLPs made of Linear + BatchNorm1d + ReLU.

Every block is a named ``nn.Sequential`` of ``nn.Linear`` (no bias: the BatchNorm that
follows has one), ``nn.BatchNorm1d`` and ``nn.ReLU``, so the inference code can fold the
BatchNorm into the Linear and split a first layer's weight by input channel blocks.
Point-wise application flattens any leading dims: ``x`` [..., C_in] -> [..., C_out].
"""

from __future__ import annotations

import torch
from torch import nn


def shared_mlp(channels: list[int] | tuple[int, ...]) -> nn.Sequential:
    """MLP over channels ``[c0, c1, ..., cL]``: L blocks, each Linear(no bias) -> BN -> ReLU.

    Child names are ``lin{i}``, ``bn{i}``, ``relu{i}`` (i = 0..L-1).
    """
    if len(channels) < 2:
        raise ValueError(f"an MLP needs at least input and output widths, got {channels}")
    layers = []
    for i, (c_in, c_out) in enumerate(zip(channels[:-1], channels[1:])):
        layers += [(f"lin{i}", nn.Linear(c_in, c_out, bias=False)),
                   (f"bn{i}", nn.BatchNorm1d(c_out)),
                   (f"relu{i}", nn.ReLU(inplace=True))]
    from collections import OrderedDict
    return nn.Sequential(OrderedDict(layers))


def apply_pointwise(mlp: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """Run ``mlp`` (which takes [P, C_in]) on every point of ``x`` [..., C_in] -> [..., C_out]."""
    lead = x.shape[:-1]
    y = mlp(x.reshape(-1, x.shape[-1]))
    return y.reshape(*lead, y.shape[-1])


def apply_pointwise_max(mlp: nn.Sequential, x: torch.Tensor, dim: int) -> torch.Tensor:
    """``apply_pointwise(mlp, x).max(dim=dim).values`` with a trailing ReLU applied after the pool.

    ``max_k relu(z_k) = relu(max_k z_k)`` holds exactly in float arithmetic (ReLU is
    monotonic), and so do the gradients: ``max`` routes the gradient to the first maximal
    entry, which is the same entry before and after a ReLU whenever the maximum is
    positive, and the ReLU zeroes it otherwise in both orders.  Only the ReLU runs on the
    pooled tensor instead of the K-times larger one (forward and backward).

    x [..., K, ..., C_in] with the pooled axis ``dim`` among the leading ones -> the shape
    without ``dim``, C_out last.
    """
    mods = list(mlp.children())
    if mods and isinstance(mods[-1], nn.ReLU):
        return mods[-1](apply_pointwise(mlp[:-1], x).max(dim=dim).values)
    return apply_pointwise(mlp, x).max(dim=dim).values
