"""Score simulated trials with a trained model (``o2o eval`` and training-time validation).

A model's success probabilities on dataset trials, as simulated (no augmentation).  Used by
``o2o eval`` and by :mod:`o2o_core.training`'s validation, which imports evaluation (never
the other way round: docs/architecture.md).
"""

from __future__ import annotations

import numpy as np
import torch

from o2o_core.data.samples import EvaluationSamples

#: Keys of ``model.config`` (or its ``preset`` sub-dict) that name the network's input sizes.
_SCENE_KEYS = ("n_scene", "scene_points", "num_scene_points")
_OBJECT_KEYS = ("n_object", "object_points", "num_object_points")


def _lookup(config: dict, keys: tuple[str, ...]) -> int | None:
    for where in (config, config.get("preset") if isinstance(config.get("preset"), dict) else {}):
        for key in keys:
            if isinstance(where.get(key), int):
                return int(where[key])
    return None


def model_input_sizes(model: torch.nn.Module) -> tuple[int | None, int | None]:
    """(scene points n, object points m) the model was built for, None where it does not say."""
    config = getattr(model, "config", None) or {}
    return _lookup(config, _SCENE_KEYS), _lookup(config, _OBJECT_KEYS)


def forward_batch(model: torch.nn.Module, batch: dict, device: torch.device) -> torch.Tensor:
    """Logits [B] of one collated batch (query_index [B, 1])."""
    logits = model(batch["scene_xyz"].to(device, non_blocking=True),
                   batch["scene_normals"].to(device, non_blocking=True),
                   batch["object_xyz"].to(device, non_blocking=True),
                   batch["query_index"].to(device, non_blocking=True))
    return logits.reshape(-1)


def grouped_logits(model: torch.nn.Module, batch: dict, device: torch.device) -> torch.Tensor:
    """Logits [G * Q] (group-major) of a batch of G scans x Q queries (scene_xyz /
    scene_normals [G, n, 3], object_xyz [U, m, 3], query_index and object_index [G, Q]):
    each scene and object encoded once (training's grouped batches, grouped scoring)."""
    logits = model(batch["scene_xyz"].to(device, non_blocking=True),
                   batch["scene_normals"].to(device, non_blocking=True),
                   batch["object_xyz"].to(device, non_blocking=True),
                   batch["query_index"].to(device, non_blocking=True),
                   batch["object_index"].to(device, non_blocking=True))
    return logits.reshape(-1)


def scan_batches(dataset, indices: np.ndarray, batch_size: int) -> list[list[np.ndarray]]:
    """Positions into ``indices`` batched by scan: each batch a list of chunks, a chunk the
    positions of trials on one scan (at most ``batch_size``), a batch at most ``batch_size``
    trials unless one chunk alone fills it.  Scans keep their first appearance's order.

    ``dataset`` needs ``shard_index`` and ``scan_index`` [T] (a TrialDataset's columns).
    """
    indices = np.asarray(indices, np.int64)
    keys = np.stack([np.asarray(dataset.shard_index)[indices], np.asarray(dataset.scan_index)[indices]], 1)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    chunks = []
    for scan in np.argsort(first, kind="stable"):
        positions = np.flatnonzero(inverse.reshape(-1) == scan)
        chunks += [positions[i:i + batch_size] for i in range(0, len(positions), batch_size)]
    batches, current, size = [], [], 0
    for chunk in chunks:
        if current and size + len(chunk) > batch_size:
            batches.append(current)
            current, size = [], 0
        current.append(chunk)
        size += len(chunk)
    if current:
        batches.append(current)
    return batches


def _same_scene(items: list[dict]) -> bool:
    """Whether every item of a chunk feeds the network the same scene points and normals."""
    first = items[0]
    return all(torch.equal(it["scene_xyz"], first["scene_xyz"]) and
               torch.equal(it["scene_normals"], first["scene_normals"]) for it in items[1:])


def _grouped_batch(chunks: list[list[dict]]) -> tuple[dict, np.ndarray]:
    """One forward's inputs from chunks of items that share their scene: scene_xyz /
    scene_normals [G, n, 3], object_xyz [B, m, 3] (every trial its own), query_index and
    object_index [G, q] (q: the largest chunk; shorter chunks repeat their last query) ->
    (batch, flat positions [B] of the real queries in the [G * q] logits)."""
    q = max(len(c) for c in chunks)
    query, object_index, keep, offset = [], [], [], 0
    for g, chunk in enumerate(chunks):
        rows = [int(it["query_index"][0]) for it in chunk]
        objects = list(range(offset, offset + len(chunk)))
        query.append(rows + [rows[-1]] * (q - len(chunk)))
        object_index.append(objects + [objects[-1]] * (q - len(chunk)))
        keep += [g * q + k for k in range(len(chunk))]
        offset += len(chunk)
    items = [it for chunk in chunks for it in chunk]
    batch = {"scene_xyz": torch.stack([c[0]["scene_xyz"] for c in chunks]),
             "scene_normals": torch.stack([c[0]["scene_normals"] for c in chunks]),
             "object_xyz": torch.stack([it["object_xyz"] for it in items]),
             "query_index": torch.tensor(query, dtype=torch.long),
             "object_index": torch.tensor(object_index, dtype=torch.long)}
    return batch, np.asarray(keep, np.int64)


def _grouped_logits(model, samples, batches, device, progress, desc) -> np.ndarray:
    """Logits [T] (positions order) of every trial, each scan's scene encoded once per batch;
    a chunk whose trials see different scene points is scored one trial per sample."""
    out = np.empty(len(samples), np.float64)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(samples), desc=desc, unit="trial", leave=False)
    for batch_chunks in batches:
        shared, alone = [], []
        for chunk in batch_chunks:
            items = [samples[int(j)] for j in chunk]
            (shared if _same_scene(items) else alone).append((chunk, items))
        if shared:
            batch, keep = _grouped_batch([items for _, items in shared])
            logits = grouped_logits(model, batch, device).float().cpu().double().numpy()
            out[np.concatenate([chunk for chunk, _ in shared])] = logits[keep]
        for chunk, items in alone:
            collated = torch.utils.data.default_collate(items)
            out[chunk] = forward_batch(model, collated, device).float().cpu().double().numpy()
        if bar is not None:
            bar.update(sum(len(c) for c in batch_chunks))
    if bar is not None:
        bar.close()
    return out


@torch.no_grad()
def score_trials(model: torch.nn.Module, dataset, indices=None, batch_size: int = 32,
                 device: str | torch.device = "cpu", scene_points: int | None = None,
                 object_points: int | None = None, seed: int = 0, num_workers: int = 0,
                 progress: bool = False, desc: str = "eval", grouped: bool = True) -> dict[str, np.ndarray]:
    """Success probabilities of trials ``indices`` (default: all) of ``dataset``.

    Inputs are the trials as simulated (no augmentation); scene and object clouds are
    subsampled to the model's sizes with a generator seeded by (seed, trial), so every
    method sees the same points.

    ``grouped`` (default): trials on one scan whose scene input is the same (the scan is
    fed whole: ``scene_points`` equals its size or is None) are scored in one forward that
    encodes their scene once (``AffordanceModel.forward`` with ``object_index``; each
    trial keeps its own acting object and query), up to ``batch_size`` trials per forward.
    In eval mode the logits equal those of one trial per sample up to float rounding
    (docs/PERFORMANCE.md, "Evaluation"); ``grouped=False`` is that reference path
    (``batch_size`` trials per forward, ``num_workers`` loader processes).

    Returns:
        dict(scores [T] f64 in [0, 1], labels [T] int64, trials [T] int64, logits [T] f64),
        in the order of ``indices``.
    """
    device = torch.device(device)
    if indices is None:
        indices = np.arange(len(dataset))
    indices = np.asarray(indices, np.int64)
    default_n, default_m = model_input_sizes(model)
    samples = EvaluationSamples(dataset, indices, scene_points or default_n,
                                object_points or default_m, seed)
    if grouped and hasattr(dataset, "scan_index") and len(indices):
        was_training = model.training
        model.eval()
        try:
            logits_np = _grouped_logits(model, samples, scan_batches(dataset, indices, batch_size), device,
                                        progress, desc)
        finally:
            model.train(was_training)
        logits_all = torch.from_numpy(logits_np)
        return {"scores": torch.sigmoid(logits_all).numpy(),
                "labels": np.asarray(dataset.labels)[indices].astype(np.int64),
                "trials": indices.copy(), "logits": logits_np}
    loader = torch.utils.data.DataLoader(samples, batch_size=batch_size, shuffle=False,
                                         num_workers=num_workers)
    was_training = model.training
    model.eval()
    logits, labels, trials = [], [], []
    try:
        batches = loader
        if progress:
            from tqdm import tqdm
            batches = tqdm(loader, desc=desc, unit="batch", leave=False)
        for batch in batches:
            logits.append(forward_batch(model, batch, device).float().cpu())
            labels.append(batch["label"])
            trials.append(batch["trial"])
    finally:
        model.train(was_training)
    if not logits:
        empty = np.zeros(0)
        return {"scores": empty, "labels": empty.astype(np.int64), "trials": empty.astype(np.int64),
                "logits": empty}
    logits_all = torch.cat(logits).double()
    return {"scores": torch.sigmoid(logits_all).numpy(), "labels": torch.cat(labels).long().numpy(),
            "trials": torch.cat(trials).numpy(), "logits": logits_all.numpy()}
