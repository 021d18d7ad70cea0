"""Recompute a model's BatchNorm running statistics over training batches (``--bn-recompute N``).

The running means and variances a model carries are an exponential average over the
batches it trained on, taken while its weights moved; averaged weights
(:mod:`o2o_core.training.ema`) carry an average of those averages.  Neither need be the
statistics of the weights that are evaluated.  :func:`recompute_batchnorm` resets every
``BatchNorm*`` layer, runs the model in train mode without gradients over the given
batches with ``momentum=None`` (a cumulative average: each batch counts equally), and
restores the layers' momentum and the model's mode (as
``torch.optim.swa_utils.update_bn``, for batches that are dicts scored by a
``forward(model, batch, device)`` of :mod:`o2o_core.evaluation.scoring`).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable

import torch


def batchnorm_layers(model: torch.nn.Module) -> list[torch.nn.modules.batchnorm._BatchNorm]:
    """The model's BatchNorm layers that track running statistics."""
    return [m for m in model.modules()
            if isinstance(m, torch.nn.modules.batchnorm._BatchNorm) and m.track_running_stats]


@torch.no_grad()
def recompute_batchnorm(model: torch.nn.Module, batches: Iterable[dict], forward: Callable,
                        device: torch.device) -> int:
    """Replace ``model``'s BatchNorm running statistics by their average over ``batches``.

    Args:
        model: changed in place (its mode is restored afterwards).
        batches: collated training batches (what ``forward`` takes).
        forward: ``forward(model, batch, device) -> logits`` (``forward_batch`` or
            ``grouped_logits``).
        device: where the model is.

    Returns:
        The number of batches averaged (0: no batch, the statistics are left unchanged).
    """
    layers = batchnorm_layers(model)
    batches = iter(batches)
    first = next(batches, None)
    if first is None or not layers:
        return 0
    momenta = [m.momentum for m in layers]
    was_training = model.training
    for m in layers:
        m.reset_running_stats()
        m.momentum = None
    model.train()
    count = 0
    try:
        for batch in itertools.chain([first], batches):
            forward(model, batch, device)
            count += 1
    finally:
        for m, momentum in zip(layers, momenta):
            m.momentum = momentum
        model.train(was_training)
    return count
