"""The learning-rate schedule of ``o2o train``: cosine annealing over the step budget, or StepLR.

``--lr-schedule`` (:data:`LR_SCHEDULES`):

* ``cosine`` (the default): optional linear warm-up over the first ``lr_warmup`` steps,
  then a half cosine from ``lr`` down to ``lr_min`` at step ``horizon`` (the run's
  ``--lr-horizon``, by default its ``--steps``), ``lr_min`` after it::

      lr(t) = lr * (t + 1) / W                                        t < W
      lr(t) = lr_min + (lr - lr_min) * (1 + cos(pi * (t - W) / (H - W))) / 2   W <= t < H
      lr(t) = lr_min                                                  t >= H

  where ``t`` is the 0-based step whose update uses the rate.
* ``step`` (the recipe before): ``torch.optim.lr_scheduler.StepLR``, ``lr`` times
  ``lr_decay`` every ``lr_decay_every`` steps, whatever the budget.

Both are torch schedulers stepped once per optimiser step, so their ``state_dict`` (saved in
``train_state.pt``) restores the rate of a resumed run exactly; the cosine factor is a pure
function of the step.
"""

from __future__ import annotations

import math

import torch

from o2o_core.training.config import LR_SCHEDULES


def cosine_lr(t: int, lr: float, lr_min: float, warmup: int, horizon: int) -> float:
    """The cosine schedule's rate for the update of 0-based step ``t`` (module docstring)."""
    if t < warmup:
        return lr * (t + 1) / warmup
    if t >= horizon:
        return lr_min
    span = max(1, horizon - warmup)
    return lr_min + (lr - lr_min) * 0.5 * (1.0 + math.cos(math.pi * (t - warmup) / span))


class _CosineFactor:
    """``LambdaLR``'s multiplier of the cosine schedule (an object, so its numbers are in
    the scheduler's ``state_dict`` and a resumed run can be checked against them)."""

    def __init__(self, lr: float, lr_min: float, warmup: int, horizon: int):
        self.lr, self.lr_min, self.warmup, self.horizon = float(lr), float(lr_min), int(warmup), int(horizon)

    def __call__(self, t: int) -> float:
        return cosine_lr(t, self.lr, self.lr_min, self.warmup, self.horizon) / self.lr


def build_scheduler(optimizer: torch.optim.Optimizer, config) -> torch.optim.lr_scheduler.LRScheduler:
    """The scheduler of ``config`` (a :class:`~o2o_core.training.config.TrainConfig`) on
    ``optimizer`` (built with ``lr=config.lr``)."""
    if config.lr_schedule == "step":
        return torch.optim.lr_scheduler.StepLR(optimizer, step_size=config.lr_decay_every, gamma=config.lr_decay)
    if config.lr_schedule == "cosine":
        factor = _CosineFactor(config.lr, config.lr_min, config.lr_warmup, config.schedule_horizon)
        return torch.optim.lr_scheduler.LambdaLR(optimizer, factor)
    raise ValueError(f"lr_schedule must be one of {', '.join(LR_SCHEDULES)}, got {config.lr_schedule!r}")
