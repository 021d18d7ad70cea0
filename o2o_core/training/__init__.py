"""Training of the affordance networks (``o2o train``).

    from o2o_core.training import TrainConfig, AugmentConfig, train, BalancedBatchSampler

Modules: config (hyper-parameters, augmentation rules), sampler (balanced batches, natural
or category-balanced pools), schedule (cosine or StepLR), ema (the weight average),
batchnorm (BatchNorm statistics recomputed), convergence (the stopping rule),
grouped_sampler / grouped_samples (batches of G scans x Q trials, each scan and acting
object encoded once), augment, samples (one-query training samples, augmented), distributed
(torchrun/DDP), logger (CSV + TensorBoard), state (checkpoints, resume), trainer (the
loop), omp (OpenMP wait policy).
"""

from .config import AugmentConfig, TrainConfig
from .sampler import BalancedBatchSampler, Draw


def train(*args, **kwargs):
    """:func:`o2o_core.training.trainer.train` (imported on first use: it pulls in torch models)."""
    from .trainer import train as _train
    return _train(*args, **kwargs)


__all__ = ["AugmentConfig", "TrainConfig", "BalancedBatchSampler", "Draw", "train"]
