"""From a :class:`~o2o_core.training.grouped_sampler.Group` to network inputs, and batches of groups.

One group is Q trials on one scan.  Its inputs share

* **one scene subsample** (``subsample_scene_queries``) that keeps every query point of
  the group, each at a random position;
* **one augmentation** (yaw, mirror, scale) of the scan and of all its acting objects;
* **one encoding per distinct acting object**: trials whose complete object clouds are
  identical (same instance, same pose: a trial drawn twice, or an augmented negative that
  borrows a positive's object) get one object subsample and one row of ``object_xyz``.

A collated batch of G groups (cambase, float32 unless said):
``scene_xyz`` [G, n, 3], ``scene_normals`` [G, n, 3], ``object_xyz`` [U, m, 3] (the U
distinct objects of the batch), ``object_index`` [G, Q] long (row of ``object_xyz`` of each
query), ``query_index`` [G, Q] long (row in its group's scene), ``label`` [G, Q],
``augmented`` [G, Q] bool.  :func:`o2o_core.evaluation.scoring.grouped_logits` scores it, :func:`flatten_groups` turns
it into the one-query-per-sample batch of the same samples (the reference path).
"""

from __future__ import annotations

import numpy as np
import torch

from o2o_core.data.samples import subsample_object
from o2o_core.training.augment import augment_group
from o2o_core.training.config import AugmentConfig
from o2o_core.training.grouped_sampler import Group
from o2o_core.training.samples import augmented_negative_point


def subsample_scene_queries(n: int, query_rows, count: int | None,
                            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Rows of a scan of ``n`` points to keep so that ``count`` remain, every query row included.

    The distinct query rows land at random positions of the subsample; the other rows are
    drawn from the rest of the scan (repeating only when ``count`` exceeds the scan).

    Args:
        n: points in the scan.
        query_rows: [Q] rows of the scan (repeats allowed).
        count: size of the subsample (None or n: the whole scan, in order).
        rng: decides the subsample.

    Returns:
        (rows [count] int64, positions [Q] int64 with ``rows[positions] == query_rows``).
    """
    query_rows = np.asarray(query_rows, np.int64).reshape(-1)
    if not len(query_rows) or query_rows.min() < 0 or query_rows.max() >= n:
        raise ValueError(f"query rows {query_rows.tolist()} outside a scan of {n} points")
    if count is None or count == n:
        return np.arange(n), query_rows.copy()
    distinct, inverse = np.unique(query_rows, return_inverse=True)
    if len(distinct) > count:
        raise ValueError(f"a group has {len(distinct)} distinct query points but the scene subsample "
                         f"keeps only {count}; use fewer queries per group or more scene points")
    others = np.setdiff1d(np.arange(n), distinct, assume_unique=True)
    rest = count - len(distinct)
    pick = rng.choice(others, size=rest, replace=rest > len(others)) if rest else others[:0]
    where = rng.choice(count, size=len(distinct), replace=False)
    rows = np.empty(count, np.int64)
    mask = np.zeros(count, bool)
    mask[where] = True
    rows[where] = distinct
    rows[~mask] = pick
    return rows, where[inverse].astype(np.int64)


class GroupedSamples(torch.utils.data.Dataset):
    """Map-style dataset indexed by :class:`Group`: one group's network inputs.

    Augmented draws move the query to a random applicable-but-not-possible point of the
    scan with label 0 (as :class:`~o2o_core.training.samples.TrainingSamples`).  When the
    scan has no such point, a simulated negative *of the same scan* (drawn by the draw's
    seed) takes its place; with none on the scan, the trial is used unchanged.

    Args:
        dataset: a :class:`o2o_core.data.TrialDataset` (``ds[i]`` sample dicts, ``labels``).
        scan_ids: [T] scan id of every trial (:func:`~o2o_core.training.grouped_sampler.scan_ids_of`).
        scene_points, object_points: sizes fed to the network (None: all).
        augment: None for no augmentation.
    """

    def __init__(self, dataset, scan_ids, scene_points: int | None, object_points: int | None,
                 augment: AugmentConfig | None):
        self.dataset = dataset
        self.scan_ids = np.asarray(scan_ids, np.int64)
        self.labels = np.asarray(dataset.labels).astype(np.int64)
        self.scene_points, self.object_points, self.augment = scene_points, object_points, augment

    def __len__(self) -> int:
        return len(self.dataset)

    def _resolve(self, draw, read) -> tuple[dict, int, float]:
        """(sample, query row, label) of one draw, augmented negatives resolved; ``read(trial)`` loads a trial."""
        trial, augmented, seed = draw
        sample = read(int(trial))
        query, label = int(sample["point_index"]), float(sample["label"])
        if augmented:
            rng = np.random.default_rng(seed)
            point = augmented_negative_point(sample, rng)
            if point is not None:
                return sample, point, 0.0
            same_scan = np.flatnonzero((self.scan_ids == self.scan_ids[int(trial)]) & (self.labels == 0))
            if len(same_scan):
                sample = read(int(same_scan[rng.integers(len(same_scan))]))
                query, label = int(sample["point_index"]), float(sample["label"])
        return sample, query, label

    def __getitem__(self, group: Group) -> dict:
        _, draws, seed = group
        if not draws:
            raise ValueError("a group needs at least one draw")
        rng = np.random.default_rng(seed)
        loaded: dict[int, dict] = {}

        def read(trial: int) -> dict:            # a trial drawn twice (or lending its object) is read once
            if trial not in loaded:
                loaded[trial] = self.dataset[trial]
            return loaded[trial]

        resolved = [self._resolve(d, read) for d in draws]
        keys = {tuple(s["scan_key"]) for s, _, _ in resolved if "scan_key" in s}
        if len(keys) > 1:
            raise ValueError(f"a group's trials lie on different scans {sorted(keys)}")
        first = resolved[0][0]
        scene_xyz = np.asarray(first["scene_xyz"], np.float32)
        normals = np.asarray(first["scene_normals"], np.float32)
        rows, positions = subsample_scene_queries(len(scene_xyz), [q for _, q, _ in resolved],
                                                  self.scene_points, rng)
        objects, object_index, seen = [], [], {}
        for sample, _, _ in resolved:
            cloud = np.asarray(sample["object_xyz"], np.float32)
            key = (cloud.shape, cloud.tobytes())
            if key not in seen:
                seen[key] = len(objects)
                objects.append(cloud[subsample_object(len(cloud), self.object_points, rng)])
            object_index.append(seen[key])
        scene_xyz, normals = scene_xyz[rows], normals[rows]
        if self.augment is not None:
            scene_xyz, normals, objects = augment_group(scene_xyz, normals, objects, rng, self.augment)
        return {
            "scene_xyz": torch.from_numpy(scene_xyz),
            "scene_normals": torch.from_numpy(normals),
            "object_xyz": torch.from_numpy(np.stack(objects)),
            "object_index": torch.tensor(object_index, dtype=torch.long),
            "query_index": torch.from_numpy(positions),
            "label": torch.tensor([label for _, _, label in resolved], dtype=torch.float32),
            "augmented": torch.tensor([bool(d[1]) for d in draws]),
        }


def collate_groups(items: list[dict]) -> dict:
    """Batch of groups (see the module docstring) from :class:`GroupedSamples` items."""
    offsets = np.cumsum([0] + [len(item["object_xyz"]) for item in items[:-1]])
    return {
        "scene_xyz": torch.stack([item["scene_xyz"] for item in items]),
        "scene_normals": torch.stack([item["scene_normals"] for item in items]),
        "object_xyz": torch.cat([item["object_xyz"] for item in items]),
        "object_index": torch.stack([item["object_index"] + int(o) for item, o in zip(items, offsets)]),
        "query_index": torch.stack([item["query_index"] for item in items]),
        "label": torch.stack([item["label"] for item in items]),
        "augmented": torch.stack([item["augmented"] for item in items]),
    }


def flatten_groups(batch: dict) -> dict:
    """The same G * Q samples as a one-query-per-sample batch (group-major order):
    scene_xyz / scene_normals [B, n, 3] (each group's scene repeated), object_xyz [B, m, 3],
    query_index [B, 1], label [B] — what :func:`o2o_core.evaluation.scoring.forward_batch` takes."""
    g, q = batch["query_index"].shape
    return {
        "scene_xyz": batch["scene_xyz"].repeat_interleave(q, dim=0),
        "scene_normals": batch["scene_normals"].repeat_interleave(q, dim=0),
        "object_xyz": batch["object_xyz"][batch["object_index"].reshape(-1)],
        "query_index": batch["query_index"].reshape(-1, 1),
        "label": batch["label"].reshape(-1),
        "augmented": batch["augmented"].reshape(-1),
    }
