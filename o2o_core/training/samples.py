"""From dataset trials to network inputs (shared by training, validation and evaluation).

A dataset here is anything with the dataset reader's interface
(:class:`o2o_core.data.TrialDataset`): ``len(ds)``, ``ds.labels`` [T],
``ds.scene_categories`` [T], and ``ds[i]`` -> dict(scene_xyz [n, 3] f32,
scene_normals [n, 3] f32, applicable [n] bool, possible [n] bool, object_xyz [m, 3] f32,
point_index int, label float, scene_category str, object_category str, ...).

Network inputs per sample (cambase, what ``model(...)`` takes once batched):
``scene_xyz`` [n', 3], ``scene_normals`` [n', 3], ``object_xyz`` [m', 3], ``query_index``
(the interaction point's row in the n' scene points), ``label`` (0./1.).
"""

from __future__ import annotations

import numpy as np
import torch

from o2o_core.training.augment import augment_trial
from o2o_core.training.config import AugmentConfig
from o2o_core.training.sampler import Draw


def subsample_scene(n: int, query_index: int, count: int | None,
                    rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """Rows of a scan of ``n`` points to keep so that ``count`` remain, query included.

    The query row lands at a random position (never always first: FPS-style encoders
    would otherwise always pick it as a centroid).  Rows repeat when ``count > n``.

    Returns:
        (rows [count] int64, new index of the query row).
    """
    if not 0 <= query_index < n:
        raise ValueError(f"query index {query_index} outside a scan of {n} points")
    if count is None or count == n:
        return np.arange(n), int(query_index)
    others = np.delete(np.arange(n), query_index)
    pick = rng.choice(others, size=count - 1, replace=count - 1 > len(others))
    where = int(rng.integers(0, count))
    rows = np.insert(pick, where, query_index)
    return rows, where


def subsample_object(m: int, count: int | None, rng: np.random.Generator) -> np.ndarray:
    """Rows of an acting cloud of ``m`` points to keep so that ``count`` remain."""
    if count is None or count == m:
        return np.arange(m)
    return rng.choice(m, size=count, replace=count > m)


def network_inputs(sample: dict, query_index: int, rng: np.random.Generator,
                   scene_points: int | None = None, object_points: int | None = None,
                   augment: AugmentConfig | None = None) -> dict:
    """One trial's network inputs as float32 numpy arrays (see module docstring).

    Args:
        sample: a reader sample dict.
        query_index: the interaction point's row in ``sample['scene_xyz']``.
        rng: decides subsampling and augmentation.
        scene_points, object_points: sizes fed to the network (None: all).
        augment: None for evaluation (no augmentation).
    """
    scene_xyz = np.asarray(sample["scene_xyz"], np.float32)
    normals = np.asarray(sample["scene_normals"], np.float32)
    object_xyz = np.asarray(sample["object_xyz"], np.float32)
    rows, query = subsample_scene(len(scene_xyz), int(query_index), scene_points, rng)
    obj_rows = subsample_object(len(object_xyz), object_points, rng)
    scene_xyz, normals, object_xyz = scene_xyz[rows], normals[rows], object_xyz[obj_rows]
    if augment is not None:
        scene_xyz, normals, object_xyz = augment_trial(scene_xyz, normals, object_xyz, rng, augment)
    return {"scene_xyz": scene_xyz, "scene_normals": normals, "object_xyz": object_xyz,
            "query_index": query}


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
        scene_points, object_points, augment: see :func:`network_inputs`.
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
        inputs = network_inputs(sample, query, rng, self.scene_points, self.object_points, self.augment)
        return {
            "scene_xyz": torch.from_numpy(inputs["scene_xyz"]),
            "scene_normals": torch.from_numpy(inputs["scene_normals"]),
            "object_xyz": torch.from_numpy(inputs["object_xyz"]),
            "query_index": torch.tensor([inputs["query_index"]], dtype=torch.long),
            "label": torch.tensor(label, dtype=torch.float32),
            "augmented": torch.tensor(bool(augmented)),
        }


class EvaluationSamples(torch.utils.data.Dataset):
    """Trials as they were simulated (no augmentation), subsampled deterministically.

    Item ``j`` is trial ``indices[j]``; subsampling is seeded by (seed, trial index), so
    every method and every run sees the same points of the same trial.
    """

    def __init__(self, dataset, indices: np.ndarray, scene_points: int | None,
                 object_points: int | None, seed: int = 0):
        self.dataset = dataset
        self.indices = np.asarray(indices, np.int64)
        self.scene_points, self.object_points, self.seed = scene_points, object_points, int(seed)

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, j: int) -> dict:
        trial = int(self.indices[j])
        sample = self.dataset[trial]
        rng = np.random.default_rng([self.seed, trial])
        inputs = network_inputs(sample, int(sample["point_index"]), rng, self.scene_points,
                                self.object_points, None)
        return {
            "scene_xyz": torch.from_numpy(inputs["scene_xyz"]),
            "scene_normals": torch.from_numpy(inputs["scene_normals"]),
            "object_xyz": torch.from_numpy(inputs["object_xyz"]),
            "query_index": torch.tensor([inputs["query_index"]], dtype=torch.long),
            "label": torch.tensor(float(sample["label"]), dtype=torch.float32),
            "trial": torch.tensor(trial, dtype=torch.long),
        }
