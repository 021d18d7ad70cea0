"""A randomly initialised network with non-trivial BatchNorm statistics, for benchmarks and tests.

A freshly built model has BN running mean 0 / var 1 and gamma 1 / beta 0, which would
make BN folding a no-op, and a critic whose logits hardly vary over the scene, which
would make "fast == reference" checks on probabilities meaningless.  This helper draws
the BN statistics and affine parameters at random and scales the critic's last layer so
the seed logits spread over several units.  It is not a trained model: say so wherever
its outputs are reported.
"""

from __future__ import annotations

import torch
from torch import nn


def randomised_model(method: str = "ours", preset="small", task: str = "placement", seed: int = 0,
                     logit_gain: float = 20.0):
    """``build_model(method, preset, task)`` with seeded random weights and BN statistics (eval mode)."""
    from o2o_core.models import build_model

    torch.manual_seed(int(seed))
    model = build_model(method, preset, task)
    gen = torch.Generator().manual_seed(int(seed) + 1)
    with torch.no_grad():
        for mod in model.modules():
            if isinstance(mod, nn.BatchNorm1d):
                c = mod.num_features
                mod.running_mean.copy_((torch.rand(c, generator=gen) - 0.5) * 0.2)
                mod.running_var.copy_(0.5 + torch.rand(c, generator=gen))
                if mod.weight is not None:
                    mod.weight.copy_(0.5 + torch.rand(c, generator=gen))
                    mod.bias.copy_((torch.rand(c, generator=gen) - 0.5) * 0.2)
        last = [m for m in model.critic.modules() if isinstance(m, nn.Linear)][-1]
        last.weight.mul_(float(logit_gain))
    return model.eval()


def calibrate_logits(model, seed_logits, target_std: float = 2.0) -> None:
    """Rescale the critic's last layer in place so ``seed_logits`` (from this model) get mean 0, std ``target_std``.

    Used by ``o2o bench`` on its own scene so that the random network's heatmap spans
    [0, 1] instead of sitting near one value (otherwise any fast-vs-reference difference
    would look tiny).  ``seed_logits``: any array of logits the model produced.
    """
    import numpy as np

    logits = np.asarray(seed_logits, dtype=np.float64).ravel()
    std = float(logits.std())
    if not np.isfinite(std) or std <= 0:
        raise ValueError("cannot calibrate: the logits do not vary")
    gain = float(target_std) / std
    last = [m for m in model.critic.modules() if isinstance(m, nn.Linear)][-1]
    with torch.no_grad():
        last.weight.mul_(gain)
        last.bias.mul_(gain).sub_(float(logits.mean()) * gain)
