"""Grouped balanced batches: G scene groups x Q queries, every group on one scan.

Every scanned scene serves 20-50 trials, so a batch can encode each scan once for several
of its trials (``AffordanceModel.forward(..., object_index=...)``).  A batch of
B = G x Q samples is drawn as G groups of Q draws that share one scan.  It keeps the
guarantees of :class:`~o2o_core.training.sampler.BalancedBatchSampler`:

* **half positives, half negatives** in every batch (and in every DDP share);
* **the pools' weighting** (``natural`` or ``category-balanced``,
  :data:`~o2o_core.training.sampler.POOL_WEIGHTS`): a group's scan is picked by an
  *anchor* drawn from the positive or the negative pool exactly as the one-query sampler
  draws a sample (``natural``: a member uniformly, so a scan is picked in proportion to
  its members of that class; ``category-balanced``: a category uniformly, then a member),
  so every group's category, shared by all its draws, is distributed as the one-query
  sampler's.  Draws are uniform over the scan's members of their class, so the positives of
  a positive-anchored group and the negatives of a negative-anchored group have exactly
  the one-query sampler's marginal probabilities; the other half of a mixed group follows
  its scan (scans rich in positives contribute their negatives more often);
* **augmented negatives** (placement, fitting): the negative pool holds one augmented
  slot per trial, as before;
* **a pure function of (seed, step)**, so a resumed run sees the same batches.

Groups come in pairs (2j, 2j + 1) anchored on a positive and on a negative.  With
``natural`` pools every pair is *pure*: group 2j holds Q positives of its scan, group
2j + 1 Q negatives of its scan, so every positive and every negative is drawn exactly as
often as by the one-query sampler.  With ``category-balanced`` pools (the recipe before),
when both anchors' scans hold positive and negative members and Q is even, both groups are
*mixed*: Q/2 positives and Q/2 negatives of their scan, so the network sees positives and
negatives at different points of the same scene; otherwise the pair is pure.  Either way
the pair holds Q positives and Q negatives (with Q = 1 this is the one-query sampler's
distribution).

Why natural pairs are never mixed: the other half of a mixed group follows its scan, so a
positive on a scan with few positives among many negatives is drawn every time a negative
anchor lands there.  Its draws grow with the scan's negatives-to-positives ratio relative to
the data's: the lone positive of a scan of 20 trials, in data with 50 % positives, is drawn
about 10 times as often as the others (tests/core/test_train_sampler.py), and categories that
succeed rarely get more positive draws than their share.  No choice of scans can keep both
classes' draws uniform inside mixed groups (it would need every scan's positives and
negatives in the data's ratio).

In a mixed group the i-th negative, when it is an augmented slot, is scored with the
acting object of the group's i-th positive (an applicable-but-not-possible point is a
failure whatever the object), so the two share one object encoding.  Its ``Draw.trial``
is then that positive's trial.  In a natural pure negative group every augmented slot
borrows the object of the group's first simulated negative (of its first draw where all
are augmented), so natural batches encode about as many objects as mixed ones.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from o2o_core.training.sampler import Draw, StepBatches, _Pool, class_pools


class Group(NamedTuple):
    """Q draws on one scan: the scan's id, the draws, and the seed of the group's
    subsampling and augmentation (one scene subsample and one transform per group)."""

    scan: int
    draws: tuple
    seed: int


class _ScanIndex:
    """Members of one pool grouped by scan: scan id -> positions in the pool."""

    def __init__(self, pool: _Pool, scan_ids: np.ndarray):
        scans = scan_ids[pool.trials]
        order = np.argsort(scans, kind="stable")
        self.order = order
        self.keys, self.starts, self.counts = np.unique(scans[order], return_index=True, return_counts=True)

    def members(self, scan: int) -> np.ndarray:
        """Positions (into the pool) of the members on ``scan``; empty when none."""
        k = np.searchsorted(self.keys, scan)
        if k >= len(self.keys) or self.keys[k] != scan:
            return self.order[:0]
        return self.order[self.starts[k]:self.starts[k] + self.counts[k]]


class GroupedBatchSampler(StepBatches):
    """Yields global batches (lists of :class:`Group`) for steps ``start_step .. steps - 1``.

    Args:
        labels: [T] 0/1 outcome of every trial.
        categories: [T] scene category of every trial (the key of ``category-balanced``).
        scan_ids: [T] int, the scan each trial was simulated on (trials of one scan share
            an id; :func:`scan_ids_of` builds it from a dataset).
        groups: G, even (groups come in positive/negative-anchored pairs).
        queries: Q, draws per group (B = G x Q).
        steps, seed, augmented_negatives, pool_weights, start_step: as in
            :class:`~o2o_core.training.sampler.BalancedBatchSampler`.
        rank, world_size: a DDP process gets the contiguous slice ``rank`` of the groups
            (G must split into ``world_size`` shares of whole pairs).
    """

    def __init__(self, labels, categories, scan_ids, groups: int, queries: int, steps: int, seed: int = 0,
                 augmented_negatives: bool = False, pool_weights: str = "natural",
                 start_step: int = 0, rank: int = 0, world_size: int = 1):
        labels = np.asarray(labels).astype(np.int64).reshape(-1)
        categories = np.asarray(categories).astype(str).reshape(-1)
        scan_ids = np.asarray(scan_ids).reshape(-1)
        if not (len(labels) == len(categories) == len(scan_ids)):
            raise ValueError(f"labels ({len(labels)}), categories ({len(categories)}) and scan_ids "
                             f"({len(scan_ids)}) differ in length")
        if not np.issubdtype(scan_ids.dtype, np.integer):
            raise ValueError(f"scan_ids must be integers, got {scan_ids.dtype}")
        if groups < 2 or groups % 2:
            raise ValueError(f"groups must be even and >= 2 (positive/negative-anchored pairs), got {groups}")
        if queries < 1:
            raise ValueError(f"queries must be >= 1, got {queries}")
        if world_size < 1 or not 0 <= rank < world_size or groups % (2 * world_size):
            raise ValueError(f"groups {groups} must split into {world_size} shares of whole pairs")
        self.scan_ids = scan_ids.astype(np.int64)
        self.positives, self.negatives = class_pools(labels, categories, augmented_negatives,
                                                     pool_weights)
        self.mixing = pool_weights == "category-balanced"         # natural pairs stay pure (module docstring)
        self._by_scan = (_ScanIndex(self.positives, self.scan_ids), _ScanIndex(self.negatives, self.scan_ids))
        self.groups, self.queries, self.batch_size = int(groups), int(queries), int(groups) * int(queries)
        self.steps, self.seed = steps, int(seed)
        self.start_step, self.rank, self.world_size = int(start_step), rank, world_size

    def _anchor_scan(self, rng: np.random.Generator, cls: int) -> int:
        pool = (self.negatives, self.positives)[cls]
        trials, _ = pool.draw(rng, 1)
        return int(self.scan_ids[trials[0]])

    def _members(self, rng: np.random.Generator, cls: int, scan: int, count: int) -> list[tuple[int, bool]]:
        """``count`` (trial, augmented) members of class ``cls`` on ``scan``, uniformly with replacement."""
        pool = (self.negatives, self.positives)[cls]
        where = self._by_scan[1 - cls].members(scan)
        picks = where[rng.integers(0, len(where), size=count)]
        return [(int(pool.trials[p]), bool(pool.augmented[p])) for p in picks]

    def _has_both(self, scan: int) -> bool:
        return len(self._by_scan[0].members(scan)) > 0 and len(self._by_scan[1].members(scan)) > 0

    def batch(self, step: int) -> list[Group]:
        """The whole global batch of ``step`` (all ranks): G groups, pairs (positive-, negative-anchored)."""
        rng = np.random.default_rng([self.seed, int(step), 1])
        q, out = self.queries, []
        for _ in range(self.groups // 2):
            scans = (self._anchor_scan(rng, 1), self._anchor_scan(rng, 0))
            mixed = self.mixing and q % 2 == 0 and all(self._has_both(s) for s in scans)
            for scan, cls in zip(scans, (1, 0)):
                if mixed:
                    pos = self._members(rng, 1, scan, q // 2)
                    neg = self._members(rng, 0, scan, q // 2)
                    # an augmented negative borrows the i-th positive's object (shared encoding)
                    neg = [(pos[i][0], True) if aug else (t, False) for i, (t, aug) in enumerate(neg)]
                    members = [m for pair in zip(pos, neg) for m in pair]
                else:
                    members = self._members(rng, cls, scan, q)
                    if cls == 0 and not self.mixing:
                        members = _share_objects(members)
                seeds = rng.integers(0, 2**31 - 1, size=q + 1)
                draws = tuple(Draw(t, aug, int(s)) for (t, aug), s in zip(members, seeds[1:]))
                out.append(Group(scan, draws, int(seeds[0])))
        return out

    def _batch_units(self) -> int:
        return self.groups


def _share_objects(members: list[tuple[int, bool]]) -> list[tuple[int, bool]]:
    """A pure negative group's members with every augmented draw scored with the acting
    object of the group's first simulated negative (of its first draw where all are
    augmented), so the group encodes as few objects as a mixed one: an augmented negative
    fails whatever the object, and the borrowed trial is on the same scan."""
    lender = next((t for t, aug in members if not aug), members[0][0])
    return [(lender, True) if aug else (t, False) for t, aug in members]


def scan_ids_of(dataset) -> np.ndarray:
    """[T] int64 scan id of every trial: trials simulated on one scan share it.

    Uses the reader's ``shard_index`` and ``scan_index`` arrays (a scan is a row of one
    shard); raises ValueError for a dataset without them.
    """
    shard, scan = getattr(dataset, "shard_index", None), getattr(dataset, "scan_index", None)
    if shard is None or scan is None:
        raise ValueError("grouped batches need the dataset's shard_index and scan_index (which scan each "
                         "trial was run on); train with queries=1 instead")
    shard, scan = np.asarray(shard, np.int64), np.asarray(scan, np.int64)
    return shard * (int(scan.max(initial=0)) + 1) + scan
