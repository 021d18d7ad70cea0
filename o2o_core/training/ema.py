"""Exponential moving average of a model's weights (``o2o train --ema-decay``).

After every optimiser step, every floating-point tensor of the model's ``state_dict``
(parameters *and* BatchNorm running means and variances) is averaged::

    ema <- d * ema + (1 - d) * live,      d = min(decay, (1 + u) / (10 + u))

where ``u`` is the number of updates made so far.  The warm-up of ``d`` (as in timm's
``ModelEmaV2`` and TensorFlow's ``ExponentialMovingAverage(num_updates=...)``) keeps the
average from being dominated by the initial weights in a short run: after 100 steps
``d`` is 0.92, and it reaches 0.999 after about 9 000 updates.  Integer buffers (BatchNorm's
``num_batches_tracked``) are copied.  The BatchNorm statistics that come out of this are
an average over weights that changed; :mod:`o2o_core.training.batchnorm` recomputes them
for the averaged weights where ``--bn-recompute`` asks.

The average lives in its own copy of the model (eval mode, no gradients); its
:meth:`state_dict` (the averaged tensors and ``u``) goes into ``train_state.pt`` so a
resumed run continues the same average bit for bit.
"""

from __future__ import annotations

import copy

import torch


class WeightAverage:
    """The EMA of ``model``'s floating-point state (module docstring).

    Args:
        model: the live model (its current state is the average's start).
        decay: the long-run decay in (0, 1).
    """

    def __init__(self, model: torch.nn.Module, decay: float):
        if not 0.0 < decay < 1.0:
            raise ValueError(f"ema decay must be in (0, 1), got {decay}")
        self.decay = float(decay)
        self.updates = 0
        self.module = copy.deepcopy(model).eval()
        for p in self.module.parameters():
            p.requires_grad_(False)
        self._pairs = self._tensor_pairs(model)

    def _tensor_pairs(self, model: torch.nn.Module):
        """(averaged float tensors, live float tensors, averaged other tensors, live other tensors)."""
        mine, live = self.module.state_dict(keep_vars=True), model.state_dict(keep_vars=True)
        if mine.keys() != live.keys():
            raise ValueError("the averaged model and the live model hold different tensors")
        floats = [k for k, v in mine.items() if v.is_floating_point()]
        others = [k for k, v in mine.items() if not v.is_floating_point()]
        return ([mine[k].data for k in floats], [live[k].data for k in floats],
                [mine[k].data for k in others], [live[k].data for k in others])

    def current_decay(self) -> float:
        """The ``d`` of the next update."""
        return min(self.decay, (1.0 + self.updates) / (10.0 + self.updates))

    @torch.no_grad()
    def update(self) -> None:
        """Average in the live model's current state (call after each optimiser step)."""
        d = self.current_decay()
        avg_f, live_f, avg_o, live_o = self._pairs
        torch._foreach_lerp_(avg_f, live_f, 1.0 - d)
        for a, b in zip(avg_o, live_o):
            a.copy_(b)
        self.updates += 1

    def state_dict(self) -> dict:
        """``{"decay", "updates", "model"}`` (the averaged model's tensors), for ``train_state.pt``."""
        return {"decay": self.decay, "updates": int(self.updates),
                "model": {k: v.detach().clone() for k, v in self.module.state_dict().items()}}

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict`; ValueError when its decay is another run's."""
        if float(state["decay"]) != self.decay:
            raise ValueError(f"the saved weight average has decay {state['decay']}, this run {self.decay}")
        self.module.load_state_dict(state["model"])
        self.updates = int(state["updates"])
