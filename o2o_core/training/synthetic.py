"""A tiny synthetic trial dataset written through the real shard writer.

For tests and throughput measurements that must not wait for physics: each scan is a
table top (the plane z = 0, a square of side 1 m, seen from a camera in front) with a few
boxes standing on it; the acting object is a random box.  The "outcome" is a geometric
rule in the spirit of placement: success when the query point is on the free table
surface (up-facing, not on a box) and the acting object's footprint fits there without
touching a box.  It is learnable from the inputs, which is all a smoke test needs.

Clouds are in cambase (z up), metres, like the real data.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from o2o_core.geometry.boxes import box_centred
from o2o_core.tasks import task_masks


def _box_surface(rng, center, size, count) -> tuple[np.ndarray, np.ndarray]:
    """Points [count, 3] and outward normals on the 5 visible faces of an axis-aligned box."""
    faces = rng.integers(0, 5, size=count)           # 0 top, 1 -x, 2 +x, 3 -y, 4 +y
    u = rng.uniform(-0.5, 0.5, size=(count, 3)) * size
    normal = np.zeros((count, 3))
    pts = u.copy()
    top = faces == 0
    pts[top, 2] = size[2] / 2
    normal[top, 2] = 1
    for face, axis, sign in ((1, 0, -1), (2, 0, 1), (3, 1, -1), (4, 1, 1)):
        sel = faces == face
        pts[sel, axis] = sign * size[axis] / 2
        normal[sel, axis] = sign
    return (pts + center).astype(np.float32), normal.astype(np.float32)


def synthetic_scan(rng: np.random.Generator, n: int, boxes: int = 3):
    """One table-top scan: (xyz [n, 3], normals [n, 3], box list [(centre, size)], ground [n])."""
    box_list = []
    for _ in range(boxes):
        size = rng.uniform([0.08, 0.08, 0.05], [0.25, 0.25, 0.3])
        center = np.r_[rng.uniform(-0.35, 0.35, size=2), size[2] / 2]
        box_list.append((center, size))
    on_boxes = n // 3
    xyz = [np.c_[rng.uniform(-0.5, 0.5, size=(n - on_boxes, 2)), np.zeros(n - on_boxes)].astype(np.float32)]
    normals = [np.tile(np.float32([0, 0, 1]), (n - on_boxes, 1))]
    per_box = np.diff(np.linspace(0, on_boxes, boxes + 1).astype(int))
    for (center, size), count in zip(box_list, per_box):
        p, nrm = _box_surface(rng, center, size, count)
        xyz.append(p)
        normals.append(nrm)
    xyz, normals = np.concatenate(xyz), np.concatenate(normals)
    xyz[:, 0] += 1.5                                   # the table is 1.5 m in front of the camera
    ground = xyz[:, 2] < 1e-6
    return xyz, normals, [(c + np.r_[1.5, 0, 0], s) for c, s in box_list], ground


def synthetic_label(point: np.ndarray, normal: np.ndarray, object_size: np.ndarray, box_list) -> bool:
    """True when the object's footprint centred at ``point`` on the table misses every box."""
    if normal[2] < 0.95 or point[2] > 1e-6:
        return False
    half = object_size[:2] / 2
    for center, size in box_list:
        if np.all(np.abs(point[:2] - center[:2]) < half + size[:2] / 2):
            return False
    return bool(np.all(np.abs(point[:2] - np.r_[1.5, 0]) < 0.5 - half))


def write_synthetic_split(out_dir: str | Path, task: str, split: str, scans: int = 4,
                          trials_per_scan: int = 8, n: int = 512, m: int = 64, seed: int = 0,
                          shards: int = 1, scene_categories=("table", "cabinet"),
                          object_categories=("box", "mug"), objects_per_scan: int | None = None) -> Path:
    """Write ``scans * trials_per_scan`` synthetic trials as ``shards`` shards under
    ``out_dir/<task>/<split>``; returns that directory.  Half the queries are drawn from
    the free table surface so positives are common.

    ``objects_per_scan`` None gives every trial its own acting object (as ``o2o datagen``
    does); K makes the trials of a scan cycle through K objects (identical clouds), to
    measure what shared acting objects would save."""
    from o2o_core.data import ShardWriter, shard_name, summarize_split, write_manifest
    from o2o_core.data import split_dir as split_dir_of

    rng = np.random.default_rng(seed)
    split_dir = split_dir_of(out_dir, task, split)
    per_shard = np.diff(np.linspace(0, scans, shards + 1).astype(int))
    for k, shard_scans in enumerate(per_shard):
        trials = positives = 0
        with ShardWriter(split_dir / shard_name(0, k), task=task, split=split, shard_id=f"0000-{k:05d}",
                         generator_version="o2o_core.training.synthetic 1",
                         config={"synthetic": True, "seed": seed}) as writer:
            for s in range(shard_scans):
                xyz, normals, box_list, ground = synthetic_scan(rng, n)
                applicable, possible = task_masks(task, xyz, normals, ground=ground)
                category = scene_categories[(k + s) % len(scene_categories)]
                row = writer.add_scan(xyz, normals, applicable, possible, category=category, meta={"synthetic": True})
                shared = []
                for t in range(trials_per_scan):
                    if objects_per_scan and t >= objects_per_scan:
                        obj = shared[t % objects_per_scan]
                    else:
                        size = rng.uniform([0.05, 0.05, 0.05], [0.2, 0.2, 0.2])
                        obj = (rng.uniform(-0.5, 0.5, size=(m, 3)) * size).astype(np.float32)
                        obj = box_centred(obj)
                        shared.append(obj)
                    table = np.flatnonzero(ground) if t % 2 == 0 and ground.any() else np.arange(n)
                    point = int(table[rng.integers(len(table))])
                    label = synthetic_label(xyz[point], normals[point], obj.max(0) - obj.min(0), box_list)
                    meta = {"synthetic": True}
                    if task == "stacking":        # as a real stacking trial: the query's distance to the "stack"
                        meta["stack_offset"] = float(np.linalg.norm(xyz[point][:2] - np.r_[1.5, 0.0]))
                    writer.add_trial(row, point, obj, label, object_category=object_categories[t % len(object_categories)],
                                     meta=meta)
                    trials, positives = trials + 1, positives + int(label)
            writer.summary = {"trials": trials, "positives": positives}
    write_manifest(split_dir, {"task": task, "split": split, **summarize_split(split_dir)})
    return split_dir
