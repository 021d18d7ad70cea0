"""Balanced batches: equal positives and negatives, each pool weighted naturally or by category.

Paper appendix: "It is also important to equally sample positive and negative data points
in every batch".  The reference trainer (exps/data.py) keeps two pools, *true* trials and
*false* trials, where the false pool also holds one augmented negative per trial for
placement and fitting (the query moved to a random applicable-but-not-possible point,
label 0).

Here every batch is a pure function of ``(seed, step)``: half its draws come from the
positive pool, half from the negative pool.  Inside a pool, :data:`POOL_WEIGHTS` names
how a member is drawn:

* ``natural`` (the default): uniformly over the pool's members, so each scene category
  gets its natural share of the class (its positives' share of all positives, its
  negatives' share of all negatives), every positive is replayed equally often, and the
  per-category positive rate a batch shows is the data's up to the one class-balance
  factor common to every category;
* ``category-balanced`` (the recipe before): a scene category first, uniformly among the
  categories present in the pool, then a member of it uniformly.  A category with 4
  positives in 16 000 trials then gets as many positive draws as one with 2 000, so its
  positives are replayed hundreds of times more often and the network learns that it
  succeeds as often as any other.  ("We equally sample data from different object
  categories", in the paper's appendix, is about which objects are simulated.)

  A draw is a :class:`Draw` ``(trial, augmented, seed)``;
``augmented`` draws are resolved to a concrete point by
:class:`o2o_core.training.samples.TrainingSamples`.  Draws alternate positive, negative,
so any even-sized contiguous slice of a batch (one DDP process's share) is balanced too.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import NamedTuple

import numpy as np


class Draw(NamedTuple):
    """One sample of a batch: trial index, augmented-negative flag, per-sample seed."""

    trial: int
    augmented: bool
    seed: int


#: How a pool's members are weighted (module docstring); the first is the default.
POOL_WEIGHTS: tuple[str, ...] = ("natural", "category-balanced")


def check_pool_weights(pool_weights: str) -> str:
    """``pool_weights`` when it is one of :data:`POOL_WEIGHTS`, else ValueError."""
    if pool_weights not in POOL_WEIGHTS:
        raise ValueError(f"sampler must be one of {', '.join(POOL_WEIGHTS)}, got {pool_weights!r}")
    return pool_weights


class _Pool:
    """Members (trial, augmented) of one label class, drawn with :data:`POOL_WEIGHTS` weights."""

    def __init__(self, trials: np.ndarray, augmented: np.ndarray, categories: np.ndarray,
                 pool_weights: str):
        self.trials = trials.astype(np.int64)
        self.augmented = augmented.astype(bool)
        if check_pool_weights(pool_weights) == "category-balanced" and len(trials):
            _, inverse, counts = np.unique(categories, return_inverse=True, return_counts=True)
            weights = 1.0 / counts[inverse]
        else:
            weights = np.ones(len(trials))
        self.p = weights / weights.sum() if len(trials) else weights

    def __len__(self) -> int:
        return len(self.trials)

    def draw(self, rng: np.random.Generator, count: int) -> tuple[np.ndarray, np.ndarray]:
        picks = rng.choice(len(self.trials), size=count, replace=True, p=self.p)
        return self.trials[picks], self.augmented[picks]


def class_pools(labels: np.ndarray, categories: np.ndarray, augmented_negatives: bool,
                pool_weights: str) -> tuple[_Pool, _Pool]:
    """(positive pool, negative pool) of the trials with ``labels`` [T] (0/1) and
    ``categories`` [T], weighted by ``pool_weights`` (:data:`POOL_WEIGHTS`); with
    ``augmented_negatives`` every trial also enters the negative pool as an augmented draw.  ValueError when labels are not 0/1 or a pool is empty."""
    if not np.isin(labels, (0, 1)).all():
        raise ValueError("labels must be 0 or 1")
    positives = np.flatnonzero(labels == 1)
    negatives = np.flatnonzero(labels == 0)
    if not len(positives):
        raise ValueError("the training data has no positive trial; generate more trials")
    neg_trials, neg_aug = [negatives], [np.zeros(len(negatives), bool)]
    if augmented_negatives:
        neg_trials.append(np.arange(len(labels)))
        neg_aug.append(np.ones(len(labels), bool))
    neg_trials = np.concatenate(neg_trials)
    if not len(neg_trials):
        raise ValueError("the training data has no negative trial and the task has no augmented negatives")
    return (_Pool(positives, np.zeros(len(positives), bool), categories[positives], pool_weights),
            _Pool(neg_trials, np.concatenate(neg_aug), categories[neg_trials], pool_weights))


class StepBatches:
    """Iteration shared by the batch samplers: one batch per step in [start_step, steps),
    each rank taking its contiguous share.

    Subclasses define ``batch(step) -> list`` (the global batch, a pure function of the
    seed and the step), ``_batch_units()`` (its length) and the attributes ``steps``,
    ``start_step``, ``rank`` and ``world_size``.
    """

    def _batch_units(self) -> int:
        raise NotImplementedError

    def local_batch(self, step: int) -> list:
        """This process's share of :meth:`batch` (all of it without DDP)."""
        share = self._batch_units() // self.world_size
        return self.batch(step)[self.rank * share:(self.rank + 1) * share]

    def __iter__(self) -> Iterator[list]:
        for step in range(self.start_step, self.steps):
            yield self.local_batch(step)

    def __len__(self) -> int:
        return max(0, self.steps - self.start_step)


class BalancedBatchSampler(StepBatches):
    """Yields global batches of :class:`Draw` for steps ``start_step .. steps - 1``.

    Args:
        labels: [T] 0/1 outcome of every trial.
        categories: [T] scene category of every trial (the key of ``category-balanced``).
        batch_size: even global batch size.
        steps: the last step is ``steps - 1``.
        seed: batches are a pure function of (seed, step).
        augmented_negatives: add one augmented-negative slot per trial to the negative
            pool (placement, fitting), as the reference code does.
        pool_weights: ``natural`` draws each pool uniformly over its members,
            ``category-balanced`` a category uniformly first (:data:`POOL_WEIGHTS`).
        start_step: first step to yield (``--resume``).
        rank, world_size: a DDP process gets the contiguous slice ``rank`` of each batch.
    """

    def __init__(self, labels, categories, batch_size: int, steps: int, seed: int = 0,
                 augmented_negatives: bool = False, pool_weights: str = "natural",
                 start_step: int = 0, rank: int = 0, world_size: int = 1):
        labels = np.asarray(labels).astype(np.int64).reshape(-1)
        categories = np.asarray(categories).astype(str).reshape(-1)
        if len(labels) != len(categories):
            raise ValueError(f"labels ({len(labels)}) and categories ({len(categories)}) differ in length")
        if batch_size < 2 or batch_size % 2:
            raise ValueError(f"batch_size must be even and >= 2, got {batch_size}")
        if world_size < 1 or not 0 <= rank < world_size or batch_size % (2 * world_size):
            raise ValueError(f"batch_size {batch_size} must split into {world_size} even shares")
        self.positives, self.negatives = class_pools(labels, categories, augmented_negatives,
                                                     pool_weights)
        self.batch_size, self.steps, self.seed = batch_size, steps, int(seed)
        self.start_step, self.rank, self.world_size = int(start_step), rank, world_size

    def batch(self, step: int) -> list[Draw]:
        """The whole global batch of ``step`` (all ranks), alternating positive/negative."""
        rng = np.random.default_rng([self.seed, int(step)])
        half = self.batch_size // 2
        pos_t, pos_a = self.positives.draw(rng, half)
        neg_t, neg_a = self.negatives.draw(rng, half)
        seeds = rng.integers(0, 2**31 - 1, size=self.batch_size)
        draws: list[Draw] = []
        for j in range(half):
            draws.append(Draw(int(pos_t[j]), bool(pos_a[j]), int(seeds[2 * j])))
            draws.append(Draw(int(neg_t[j]), bool(neg_a[j]), int(seeds[2 * j + 1])))
        return draws

    def _batch_units(self) -> int:
        return self.batch_size
