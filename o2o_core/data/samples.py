"""From dataset trials to network inputs, without augmentation (shared by training,
validation and evaluation; training's augmented samples: :mod:`o2o_core.training.samples`).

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
                   scene_points: int | None = None, object_points: int | None = None) -> dict:
    """One trial's network inputs as float32 numpy arrays (see module docstring), subsampled.

    Args:
        sample: a reader sample dict.
        query_index: the interaction point's row in ``sample['scene_xyz']``.
        rng: decides subsampling (scene rows first, then object rows; training goes on to
            draw its augmentation from the same generator).
        scene_points, object_points: sizes fed to the network (None: all).
    """
    scene_xyz = np.asarray(sample["scene_xyz"], np.float32)
    normals = np.asarray(sample["scene_normals"], np.float32)
    object_xyz = np.asarray(sample["object_xyz"], np.float32)
    rows, query = subsample_scene(len(scene_xyz), int(query_index), scene_points, rng)
    obj_rows = subsample_object(len(object_xyz), object_points, rng)
    return {"scene_xyz": scene_xyz[rows], "scene_normals": normals[rows],
            "object_xyz": object_xyz[obj_rows], "query_index": query}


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
                                self.object_points)
        return {
            "scene_xyz": torch.from_numpy(inputs["scene_xyz"]),
            "scene_normals": torch.from_numpy(inputs["scene_normals"]),
            "object_xyz": torch.from_numpy(inputs["object_xyz"]),
            "query_index": torch.tensor([inputs["query_index"]], dtype=torch.long),
            "label": torch.tensor(float(sample["label"]), dtype=torch.float32),
            "trial": torch.tensor(trial, dtype=torch.long),
        }
