"""Training samples: one trial per sample, possibly as an augmented negative, augmented.

:class:`TrainingSamples` is what one-query batches (:class:`~o2o_core.training.sampler.BalancedBatchSampler`)
index; the grouped batches have :class:`~o2o_core.training.grouped_samples.GroupedSamples`.
Subsampling to the network's sizes is the evaluation's (:mod:`o2o_core.data.samples`); the
augmentation (:func:`o2o_core.training.augment.augment_trial`) is drawn from the same
per-sample generator right after it.  Network inputs per sample: ``scene_xyz`` [n', 3],
``scene_normals`` [n', 3], ``object_xyz`` [m', 3] (cambase), ``query_index`` [1],
``label`` (0./1.), ``augmented`` (bool).
"""

from __future__ import annotations

import numpy as np
import torch

from o2o_core.data.samples import network_inputs
from o2o_core.training.augment import augment_trial
from o2o_core.training.config import AugmentConfig
from o2o_core.training.sampler import Draw


def augmented_negative_point(sample: dict, rng: np.random.Generator) -> int | None:
    """A random applicable-but-not-possible row of the scan, or None when there is none."""
    candidates = np.flatnonzero(np.asarray(sample["applicable"], bool) & ~np.asarray(sample["possible"], bool))
    if not len(candidates):
        return None
    return int(candidates[rng.integers(len(candidates))])


class TrainingSamples(torch.utils.data.Dataset):
    """Map-style dataset indexed by :class:`Draw`: the trial, possibly as an augmented negative.

    An augmented draw moves the query to a random applicable-but-not-possible point of
    that trial's scan with label 0 (reference exps/data.py).  When the scan has no such
    point, an original negative (drawn from ``negatives`` by the same seed) takes its
    place, so the batch stays balanced; with no original negatives either, the trial
    is used unchanged.

    Args:
        dataset: a :class:`o2o_core.data.TrialDataset` (or anything with its interface).
        negatives: [k] trial indices with label 0 (the fallback pool).
        scene_points, object_points: sizes fed to the network (None: all), see
            :func:`o2o_core.data.samples.network_inputs`.
        augment: the augmentation drawn per sample after subsampling (None: none).
    """

    def __init__(self, dataset, negatives: np.ndarray, scene_points: int | None,
                 object_points: int | None, augment: AugmentConfig | None):
        self.dataset = dataset
        self.negatives = np.asarray(negatives, np.int64)
        self.scene_points, self.object_points, self.augment = scene_points, object_points, augment

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, draw: Draw) -> dict:
        trial, augmented, seed = draw
        rng = np.random.default_rng(seed)
        sample = self.dataset[int(trial)]
        query, label = int(sample["point_index"]), float(sample["label"])
        if augmented:
            point = augmented_negative_point(sample, rng)
            if point is not None:
                query, label = point, 0.0
            elif len(self.negatives):
                sample = self.dataset[int(self.negatives[rng.integers(len(self.negatives))])]
                query, label = int(sample["point_index"]), float(sample["label"])
        inputs = network_inputs(sample, query, rng, self.scene_points, self.object_points)
        scene_xyz, normals, object_xyz = inputs["scene_xyz"], inputs["scene_normals"], inputs["object_xyz"]
        if self.augment is not None:
            scene_xyz, normals, object_xyz = augment_trial(scene_xyz, normals, object_xyz, rng, self.augment)
        return {
            "scene_xyz": torch.from_numpy(scene_xyz),
            "scene_normals": torch.from_numpy(normals),
            "object_xyz": torch.from_numpy(object_xyz),
            "query_index": torch.tensor([inputs["query_index"]], dtype=torch.long),
            "label": torch.tensor(label, dtype=torch.float32),
            "augmented": torch.tensor(bool(augmented)),
        }
