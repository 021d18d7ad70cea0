"""Scoring benchmark (``o2o eval`` and training-time validation): trials grouped by scan vs one per sample.

    o2o bench-eval --preset small --method ours [--scans 8 --trials-per-scan 10] [--threads 2]

Both paths score the *same* trials of a synthetic split in one process, repeat by repeat
alternating, after one warm-up each, so that machine load hits them alike:

* inputs: :mod:`o2o_core.training.synthetic` table-top scans at the preset's scene size
  (fed whole, as ``o2o datagen``'s scans are to the ``small`` preset), ``--trials-per-scan``
  trials per scan, each with its own acting object (``o2o datagen`` writes 10 per scanned
  scene into evaluation splits), object clouds twice the preset's size (subsampled per
  trial, as in evaluation);
* **grouped**: ``score_trials(..., grouped=True)``: a scan's trials in one forward that
  encodes its scene once (``--batch-size`` trials per forward);
* **reference**: ``score_trials(..., grouped=False)``: one trial per sample, ``--batch-size``
  samples per forward (the path before grouping);
* ``max_abs_logit_diff``: grouped vs reference logits of every trial, on a copy of the
  network whose critic output is rescaled to unit logit spread over these trials.

With ``--data SPLIT_DIR --weights CHECKPOINT`` both paths score the first ``--scans`` scans'
trials of a real split instead (``o2o eval``'s inputs: the checkpoint's sizes and method),
and the logit difference is that of the trained network as it is.

Timed: the whole ``score_trials`` call (trial reads from the HDF5 shards, subsampling,
forwards), median over ``--repeats``.  The last stdout line is one JSON object.
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

#: Keys every result holds (the command's contract; more keys follow them).
RESULT_KEYS = ("trials_per_s", "reference_trials_per_s", "speedup", "max_abs_logit_diff", "method", "preset",
               "trials", "trials_per_scan", "batch_size", "threads", "device", "cpu")


def _first_scans(data, scans: int) -> np.ndarray:
    """Trial indices [T] of the first ``scans`` scans (by first appearance) of a TrialDataset."""
    keys = np.stack([data.shard_index, data.scan_index], 1)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    keep = np.argsort(first, kind="stable")[:scans]
    return np.flatnonzero(np.isin(inverse.reshape(-1), keep))


def run_bench_eval(preset: str = "small", method: str = "ours", scans: int = 8, trials_per_scan: int = 10,
                   batch_size: int = 32, threads: int | None = None, repeats: int = 5, seed: int = 0,
                   progress: bool = True, data: str | None = None, weights: str | None = None) -> dict:
    """Time grouped vs one-trial-per-sample scoring; returns the result dict (module docstring).

    ``data`` (a split directory) and ``weights`` (a checkpoint) go together: the real trials
    of the split's first ``scans`` scans, scored by that network (``preset``, ``method`` and
    ``trials_per_scan`` then come from the checkpoint and the split)."""
    from o2o_core.benchmarks.grouped_training import set_torch_threads, unit_spread_copy
    from o2o_core.data import TrialDataset
    from o2o_core.evaluation.scoring import model_input_sizes, score_trials
    from o2o_core.models import build_model, get_preset
    from o2o_core.platform.cpu_features import cpu_features
    from o2o_core.training.synthetic import write_synthetic_split

    for name, value in (("scans", scans), ("trials_per_scan", trials_per_scan), ("batch_size", batch_size),
                        ("repeats", repeats)):
        if value < 1:
            raise ValueError(f"{name} must be >= 1, got {value}")
    set_torch_threads(threads)
    if (data is None) != (weights is None):
        raise ValueError("--data and --weights go together (a real split and the network to score it)")
    if weights is not None:
        from o2o_core.models.checkpoint import load_checkpoint

        model, meta = load_checkpoint(str(weights), device="cpu")
        model.eval()
        trained = (meta.get("extra") or {}).get("train_config") or {}
        method, preset = model.config["method"], model.config["preset"]["name"]
        kwargs = dict(batch_size=batch_size, scene_points=trained.get("scene_points"),
                      object_points=trained.get("object_points"), seed=seed)
    else:
        p = get_preset(preset)
        preset = p.name
        torch.manual_seed(seed)
        model = build_model(method, p).eval()
        kwargs = dict(batch_size=batch_size, scene_points=p.n_scene, object_points=p.n_object, seed=seed)
    with tempfile.TemporaryDirectory(prefix="o2o-bench-eval-") as tmp:
        if data is None:
            split = write_synthetic_split(Path(tmp), "placement", "bench", scans=scans,
                                          trials_per_scan=trials_per_scan, n=p.n_scene, m=2 * p.n_object, seed=seed)
        else:
            split = data
        data = TrialDataset(split)
        kwargs["indices"] = _first_scans(data, scans)
        scans_used = len({(int(data.shard_index[i]), int(data.scan_index[i])) for i in kwargs["indices"]})
        times: tuple[list, list] = ([], [])
        rounds = range(repeats + 1)
        if progress:
            from tqdm import tqdm
            rounds = tqdm(rounds, desc=f"bench-eval {preset}/{method}", unit="repeat", file=sys.stderr)
        for i in rounds:                                  # round 0 is the warm-up of both paths
            for k, grouped in enumerate((True, False)):
                t0 = time.perf_counter()
                score_trials(model, data, grouped=grouped, **kwargs)
                if i:
                    times[k].append(time.perf_counter() - t0)
        reference = score_trials(model, data, grouped=False, **kwargs)["logits"]
        probe = model if weights is not None else unit_spread_copy(model, float(np.std(reference)))
        diff = float(np.abs(score_trials(probe, data, grouped=True, **kwargs)["logits"]
                            - score_trials(probe, data, grouped=False, **kwargs)["logits"]).max())
        data.close()
    trials = len(kwargs["indices"])
    n_scene, n_object = model_input_sizes(model)
    grouped_s, reference_s = statistics.median(times[0]), statistics.median(times[1])
    return {
        "trials_per_s": trials / grouped_s, "reference_trials_per_s": trials / reference_s,
        "speedup": reference_s / grouped_s, "max_abs_logit_diff": diff, "method": method, "preset": preset,
        "trials": trials, "scans": scans_used, "trials_per_scan": trials / scans_used,
        "batch_size": batch_size, "data": str(split) if weights else "synthetic",
        "weights": str(weights) if weights else "random",
        "threads": torch.get_num_threads(), "device": "cpu", "cpu": cpu_features().model,
        "cpu_features": cpu_features().as_dict(), "seconds": grouped_s, "reference_seconds": reference_s,
        "repeats": repeats, "n_scene": n_scene, "n_object": n_object, "torch": torch.__version__,
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }
