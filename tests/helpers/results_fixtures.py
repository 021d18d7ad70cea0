"""A fabricated results run on disk, for the records / summary / tables / curves tests.

:func:`make_run` writes what ``experiments/pipeline.sh`` leaves behind, small: split
manifests (the data writer's ``write_manifest``) with fake shards next to them, run
directories with log.csv (the training logger), checkpoint.json (the checkpoint format)
and fake weights, optimiser state and TensorBoard files, and ``o2o eval`` reports (the
report format, metrics from ``binary_metrics``).  It returns the truth it wrote, so tests
can check what is read back against what was written, not against the code under test.

Borderline cases built in: the two tasks stop at different steps (placement 600, fitting
900); ours' log ends with a row after its last validation; ours trains with 2 threads and
the others with 1, one of them known only from its hardware record; placement's report
holds a b-3branch run at another step (with the best AP of all: it must be left out); one
method's per-trial lists are in another trial order than ours'; placement's report records
each trial's categories (one scene category without positives), fitting's does not.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from o2o_core.data.manifest import write_manifest
from o2o_core.data.splits import EVAL_SPLITS
from o2o_core.evaluation.metrics import binary_metrics
from o2o_core.methods import METHODS
from o2o_core.models.checkpoint import FORMAT, FORMAT_VERSION
from o2o_core.training.logger import TrainLogger

STOPS = {"placement": 600, "fitting": 900}
VAL_EVERY, LOG_EVERY = 100, 50
#: Score noise per method (smaller: better AP); ablated beats the baselines on purpose.
NOISE = {"ours": 0.45, "b-posnor": 1.2, "b-bbox": 0.9, "b-3branch": 1.5, "ablated": 0.6}


def _manifest(root: Path, task: str, split: str, trials: int, positives: int, truth: dict) -> None:
    split_dir = root / task / split
    write_manifest(split_dir, {"task": task, "split": split, "trials": trials, "positives": positives,
                               "scenes": trials // 10, "runs": [{"wall_s": 12.5, "trials": trials}]})
    (split_dir / "shard-0000-00000.h5").write_bytes(b"not small data" * 100)
    (split_dir / "plan.json").write_text("{}")
    truth.setdefault("manifests", {})[(root.name, task, split)] = {"trials": trials, "positives": positives}


def _log(run: Path, task: str, method: str, stop: int, threads: int, rng) -> list[dict]:
    logger = TrainLogger(run, tensorboard=False)
    rows, wall = [], 0.0
    last = stop + (LOG_EVERY if method == "ours" else 0)     # ours: one row past its last validation
    for step in range(LOG_EVERY, last + 1, LOG_EVERY):
        wall += 30.0 / threads + rng.random()
        row = {"wall_s": round(wall, 3), "lr": 1e-3, "loss": 0.6, "accuracy": 0.7,
               "samples_per_s": round(10 + 5 * rng.random(), 3)}
        if step % VAL_EVERY == 0 and step <= stop:
            row.update(val_loss=0.5, val_accuracy=0.7, val_ap=round(0.5 + 0.4 * step / last - 0.02 * rng.random(), 4),
                       val_f_score=0.6)
        logger.log(step, **row)
        rows.append({"step": step, **row})
    logger.close()
    return rows


def _checkpoint(run: Path, task: str, method: str, stop: int, threads: int, thread_flag) -> None:
    config = {"task": task, "method": method, "preset": {"name": "small"}}
    meta = {"format": FORMAT, "format_version": FORMAT_VERSION, "config": config, "method": method, "task": task,
            "weights_file": "checkpoint.safetensors", "weights_sha256": "0" * 64,
            "extra": {"step": stop, "train_config": {"task": task, "method": method, "steps": stop,
                                                     "threads": thread_flag, "val_size": 64},
                      "hardware": {"device": "cpu", "threads": threads}, "source": {"commit": "abc", "dirty": False}}}
    run.joinpath("checkpoint.json").write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
    for junk in ("checkpoint.safetensors", "train_state.pt", f"checkpoints/step-{stop:07d}.safetensors",
                 f"checkpoints/step-{stop:07d}.json", "tb/events.out.tfevents.1"):
        path = run / junk
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"\0" * 256)


def _per_trial(rng, trials: np.ndarray, labels: np.ndarray, noise: float, reverse: bool) -> dict:
    scores = 1 / (1 + np.exp(-(4 * (labels - 0.5) + rng.normal(0, 4 * noise, len(labels)))))
    scores = np.round(scores, 6)
    order = np.arange(len(labels))[::-1] if reverse else np.arange(len(labels))
    return {"trial": trials[order].tolist(), "label": labels[order].tolist(), "score": scores[order].tolist()}


def _categories(trials: np.ndarray, labels: np.ndarray) -> dict:
    """Each trial's scene and object category: two scene categories alternating, a third
    ("safe") on four negative trials only (a category without positives), objects in
    thirds; listed in reverse trial order (joined by trial id, not position)."""
    scene = np.where(np.arange(len(trials)) % 2 == 0, "table", "cabinet")
    scene[np.flatnonzero(labels == 0)[:4]] = "safe"
    obj = np.where(np.arange(len(trials)) % 3 == 0, "bowl", "mug")
    return {"trial": trials[::-1].tolist(), "scene": scene[::-1].tolist(), "object": obj[::-1].tolist()}


def _report(runs: Path, task: str, stop: int, rng, truth: dict) -> None:
    splits, entries = {}, []
    data = {}
    for split, count in zip(EVAL_SPLITS, (160, 220)):
        trials = np.sort(rng.choice(1000, count, replace=False))     # a subset: ids are not positions
        labels = (rng.random(count) < 0.3).astype(int)
        data[split] = (trials, labels)
        splits[split] = {"path": f"data-eval/{task}/{split}", "trials": count, "positives": int(labels.sum()),
                         "trials_in_split": 1000}
        if task == "placement":                             # fitting's report predates the categories
            splits[split]["categories"] = _categories(trials, labels)
    plan = [(m, stop) for m in METHODS]
    if task == "placement":
        plan[3] = ("b-3branch", stop // 2)                  # evaluated at another step: left out
    for method, step in plan:
        entry = {"run": f"runs/{task}-{method}/checkpoints/step-{step:07d}.safetensors", "method": method,
                 "preset": "small", "step": step, "metrics": {}, "per_trial": {}}
        for split, (trials, labels) in data.items():
            noise = 0.05 if step != stop else NOISE[method]
            per = _per_trial(rng, trials, labels, noise, reverse=method == "ablated")
            entry["per_trial"][split] = per
            entry["metrics"][split] = binary_metrics(per["score"], per["label"])
        entries.append(entry)
    report = {"task": task, "threshold": 0.5, "seed": 0, "splits": splits, "runs": entries}
    (runs / "eval").mkdir(parents=True, exist_ok=True)
    (runs / "eval" / f"{task}.json").write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    truth.setdefault("reports", {})[task] = report


def make_run(root: Path, seed: int = 0) -> dict:
    """Write a fabricated run under ``root`` (``data/``, ``data-eval/``, ``runs/``); returns
    ``{"manifests": {(dir name, task, split): counts}, "logs": {(task, method): rows},
    "threads": {(task, method): threads}, "stops": STOPS, "reports": {task: report}}``."""
    rng = np.random.default_rng(seed)
    truth: dict = {"logs": {}, "threads": {}, "stops": dict(STOPS)}
    for task, stop in STOPS.items():
        _manifest(root / "data", task, "train_cat_train_shape", 2000, 400 + stop // 10, truth)
        _manifest(root / "data", task, "train_cat_test_shape", 300, 41, truth)
        for split in EVAL_SPLITS:
            _manifest(root / "data-eval", task, split, 1000, 300 + len(split), truth)
        for method in METHODS:
            threads = 2 if method == "ours" else 1
            thread_flag = None if method == "b-bbox" else threads   # b-bbox: only the hardware record
            run = root / "runs" / f"{task}-{method}"
            run.mkdir(parents=True)
            truth["logs"][(task, method)] = _log(run, task, method, stop, threads, rng)
            truth["threads"][(task, method)] = threads
            _checkpoint(run, task, method, stop, threads, thread_flag)
        _report(root / "runs", task, stop, rng, truth)
    return truth
