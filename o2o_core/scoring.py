"""Score simulated trials with a trained model (``o2o eval`` and training-time validation).

A model's success probabilities on dataset trials, as simulated (no augmentation).  Shared
by :mod:`o2o_core.training` (validation) and :mod:`o2o_core.evaluation`, so it sits below
both (docs/architecture.md).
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


@torch.no_grad()
def score_trials(model: torch.nn.Module, dataset, indices=None, batch_size: int = 32,
                 device: str | torch.device = "cpu", scene_points: int | None = None,
                 object_points: int | None = None, seed: int = 0, num_workers: int = 0,
                 progress: bool = False, desc: str = "eval") -> dict[str, np.ndarray]:
    """Success probabilities of trials ``indices`` (default: all) of ``dataset``.

    Inputs are the trials as simulated (no augmentation); scene and object clouds are
    subsampled to the model's sizes with a generator seeded by (seed, trial), so every
    method sees the same points.

    Returns:
        dict(scores [T] f64 in [0, 1], labels [T] int64, trials [T] int64, logits [T] f64).
    """
    device = torch.device(device)
    if indices is None:
        indices = np.arange(len(dataset))
    default_n, default_m = model_input_sizes(model)
    samples = EvaluationSamples(dataset, indices, scene_points or default_n,
                                object_points or default_m, seed)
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
