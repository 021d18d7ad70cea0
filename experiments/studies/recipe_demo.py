"""The training recipe before against the recipe now, on a small synthetic split (a demonstration).

    python -m experiments.studies.recipe_demo [--out DIR] [--steps 600] [--json result.json]

What it trains, each from the same seed on the same data for the same steps:

* ``before``: ``--sampler category-balanced --lr-schedule step --ema-decay 0`` (StepLR x0.9
  every 5000 steps: a constant rate over a short run);
* ``now``: the defaults (natural pools, cosine to 1e-5 over the steps, EMA 0.999);
* ``now+bn``: ``now`` with ``--bn-recompute N`` (the only difference from ``now``, so the
  two differ by the BatchNorm statistics alone).

The data: synthetic table-top placement scans (:mod:`o2o_core.training.synthetic`, two
scene categories, a geometric success rule) whose training split keeps only a few of the
``cabinet`` scans' positives (``--keep-cabinet-positives``), so that one category succeeds
rarely, as pushing's bottles do.  The category-balanced sampler then replays those few
positives far more often than the others; the natural one replays every positive equally.
Validation scores a separate synthetic split with both categories at the rule's own rate.
The grouped batches of the recorded runs (``--queries 4``) and the small preset at reduced
clouds (``--scene-points``, ``--object-points``) keep a run to minutes on a CPU.

Besides each run's validation AP (last step, and the best of its validations), it reports
training seconds per step (``train_seconds / steps``, validation excluded), the cost of one
EMA update and of one batch draw of each sampler, a grouped training step on each
recipe's grouped training step timed interleaved (before: category-balanced batches; now:
natural batches and the EMA update), and how often each sampler replays the rare
category's positives.  One seed per recipe: it demonstrates the pieces, it does not
decide adoption (that needs the real data, paired bootstrap, two seeds: experiments/recipe_ab.py).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

RECIPES: dict[str, dict] = {
    "before": dict(sampler="category-balanced", lr_schedule="step", ema_decay=0.0),
    "now": dict(),
    "now+bn": dict(bn_recompute=None),           # filled with --bn-batches
}


class TrialView:
    """The trials ``indices`` of a :class:`~o2o_core.data.TrialDataset`, with the interface the
    trainer reads (labels, scene_categories, shard_index, scan_index, ``[i]``)."""

    def __init__(self, dataset, indices: np.ndarray):
        self.dataset, self.indices = dataset, np.asarray(indices, np.int64)
        self.labels = np.asarray(dataset.labels)[self.indices]
        self.scene_categories = np.asarray(dataset.scene_categories)[self.indices]
        self.shard_index = np.asarray(dataset.shard_index)[self.indices]
        self.scan_index = np.asarray(dataset.scan_index)[self.indices]

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, i: int) -> dict:
        return self.dataset[int(self.indices[i])]


def skewed_training_view(dataset, keep_cabinet_positives: int, seed: int) -> TrialView:
    """All trials but the ``cabinet`` positives, of which ``keep_cabinet_positives`` stay."""
    labels, cats = np.asarray(dataset.labels), np.asarray(dataset.scene_categories)
    rare = np.flatnonzero((cats == "cabinet") & (labels == 1))
    keep = np.random.default_rng(seed).choice(rare, size=min(keep_cabinet_positives, len(rare)), replace=False)
    return TrialView(dataset, np.sort(np.r_[np.flatnonzero(~((cats == "cabinet") & (labels == 1))), keep]))


def replay_by_category(view: TrialView, pool_weights: str, steps: int, batch: int, queries: int) -> dict:
    """Mean draws per positive trial of each scene category over ``steps`` grouped batches."""
    from o2o_core.training.grouped_sampler import GroupedBatchSampler, scan_ids_of

    sampler = GroupedBatchSampler(view.labels, view.scene_categories, scan_ids_of(view), batch // queries, queries,
                                  steps, pool_weights=pool_weights)
    counts = np.zeros(len(view.labels))
    for step in range(steps):
        for group in sampler.batch(step):
            for draw in group.draws:
                if not draw.augmented and view.labels[draw.trial]:
                    counts[draw.trial] += 1
    pos = view.labels == 1
    return {str(c): float(counts[pos & (view.scene_categories == c)].mean()) for c in np.unique(view.scene_categories)}


def step_costs(view: TrialView, preset: str, batch: int, queries: int, repeats: int = 200) -> dict:
    """Milliseconds of one EMA update (the preset's model) and of one batch draw of each sampler."""
    import torch

    from o2o_core.models import build_model
    from o2o_core.training.ema import WeightAverage
    from o2o_core.training.grouped_sampler import GroupedBatchSampler, scan_ids_of

    model = build_model("ours", preset, "placement")
    ema = WeightAverage(model, 0.999)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        ema.update()
        times.append(time.perf_counter() - t0)
    out = {"ema_update_ms": 1e3 * statistics.median(times),
           "parameters": int(sum(p.numel() for p in model.parameters())), "torch_threads": torch.get_num_threads()}
    for weights in ("natural", "category-balanced"):
        sampler = GroupedBatchSampler(view.labels, view.scene_categories, scan_ids_of(view), batch // queries,
                                      queries, repeats, pool_weights=weights)
        times = []
        for step in range(repeats):
            t0 = time.perf_counter()
            sampler.batch(step)
            times.append(time.perf_counter() - t0)
        out[f"draw_ms_{weights}"] = 1e3 * statistics.median(times)
    return out


def grouped_step_ms(view: TrialView, preset: str, batch: int, queries: int, scene_points: int,
                    object_points: int, repeats: int = 30) -> dict:
    """Median ms of a grouped training step of the recipe before (category-balanced batches,
    forward, BCE, backward, Adam) and of the recipe now (natural batches, the same, then the
    EMA update), on two copies of one model, interleaved step by step with the order swapped
    every step so that machine load hits both alike; and the distinct acting objects per batch
    (natural pairs are pure; their augmented negatives borrow one object per group)."""
    import copy

    import torch

    from o2o_core.evaluation.scoring import grouped_logits
    from o2o_core.models import build_model
    from o2o_core.training.config import AugmentConfig
    from o2o_core.training.ema import WeightAverage
    from o2o_core.training.grouped_sampler import GroupedBatchSampler, scan_ids_of
    from o2o_core.training.grouped_samples import GroupedSamples, collate_groups

    scan_ids = scan_ids_of(view)
    samples = GroupedSamples(view, scan_ids, scene_points, object_points, AugmentConfig.for_task("placement"))
    torch.manual_seed(0)
    model = build_model("ours", preset, "placement").train()
    runs = {}
    for name, weights, ema_decay in (("before", "category-balanced", 0.0), ("now", "natural", 0.999)):
        sampler = GroupedBatchSampler(view.labels, view.scene_categories, scan_ids, batch // queries, queries,
                                      repeats + 1, augmented_negatives=True, pool_weights=weights)
        net = copy.deepcopy(model)
        runs[name] = (net, torch.optim.Adam(net.parameters(), lr=1e-3, foreach=True),
                      WeightAverage(net, ema_decay) if ema_decay else None,
                      [collate_groups([samples[g] for g in sampler.batch(k)]) for k in range(repeats + 1)], [])
    order = list(runs)
    for k in range(repeats + 1):                   # step 0 warms up
        for name in (order if k % 2 else order[::-1]):
            net, opt, ema, batches, times = runs[name]
            t0 = time.perf_counter()
            logits = grouped_logits(net, batches[k], torch.device("cpu"))
            loss = torch.nn.functional.binary_cross_entropy_with_logits(logits, batches[k]["label"].reshape(-1))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if ema is not None:
                ema.update()
            if k:
                times.append(time.perf_counter() - t0)
    out = {name: {"step_ms": 1e3 * statistics.median(times),
                  "distinct_objects_per_batch": float(np.mean([len(b["object_xyz"]) for b in batches]))}
           for name, (_, _, _, batches, times) in runs.items()}
    ratios = [a / b for a, b in zip(runs["now"][4], runs["before"][4])]
    out["now_over_before_median_ratio"] = statistics.median(ratios)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.studies.recipe_demo", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=None, help="directory for the data and the runs (default: a temporary one)")
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--scans", type=int, default=64, help="training scans (validation: a third of it)")
    p.add_argument("--trials-per-scan", type=int, default=16)
    p.add_argument("--keep-cabinet-positives", type=int, default=6)
    p.add_argument("--scene-points", type=int, default=256)
    p.add_argument("--object-points", type=int, default=64)
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--queries", type=int, default=4)
    p.add_argument("--bn-batches", type=int, default=16, help="--bn-recompute of now+bn")
    p.add_argument("--val-every", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--recipes", nargs="*", default=list(RECIPES), choices=list(RECIPES),
                   help="recipes to train (none: only the data statistics and the step costs)")
    p.add_argument("--json", default=None, help="also write the result here")
    args = p.parse_args(argv)

    import torch

    from o2o_core.data import TrialDataset
    from o2o_core.platform.cpu_features import cpu_features
    from o2o_core.training.config import TrainConfig
    from o2o_core.training.logger import read_log
    from o2o_core.training.synthetic import write_synthetic_split
    from o2o_core.training.trainer import train

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory(prefix="o2o-recipe-demo-") as tmp:
        root = Path(args.out or tmp)
        data = root / "data"
        if not (data / "placement" / "train").exists():
            write_synthetic_split(data, "placement", "train", scans=args.scans, trials_per_scan=args.trials_per_scan,
                                  n=512, m=96, seed=args.seed, shards=2)
            write_synthetic_split(data, "placement", "val", scans=max(2, args.scans // 3),
                                  trials_per_scan=args.trials_per_scan, n=512, m=96, seed=args.seed + 1)
        full = TrialDataset(data / "placement" / "train")
        view = skewed_training_view(full, args.keep_cabinet_positives, args.seed)
        val = TrialDataset(data / "placement" / "val")
        cats = view.scene_categories
        result = {
            "cpu": cpu_features().model, "steps": args.steps, "seed": args.seed,
            "train": {str(c): {"trials": int(np.sum(cats == c)), "positives": int(view.labels[cats == c].sum())}
                      for c in np.unique(cats)},
            "val": {"trials": len(val), "positives": int(np.asarray(val.labels).sum())},
            "replays_per_positive": {w: replay_by_category(view, w, 300, args.batch_size, args.queries)
                                     for w in ("natural", "category-balanced")},
            "step_costs": step_costs(view, "small", args.batch_size, args.queries),
            "grouped_step": grouped_step_ms(view, "small", args.batch_size, args.queries, args.scene_points,
                                            args.object_points),
            "runs": {},
        }
        for name in args.recipes:
            recipe = dict(RECIPES[name])
            if "bn_recompute" in recipe:
                recipe["bn_recompute"] = args.bn_batches
            config = TrainConfig(task="placement", steps=args.steps, batch_size=args.batch_size, queries=args.queries,
                                 scene_points=args.scene_points, object_points=args.object_points, threads=1,
                                 seed=args.seed, val_every=args.val_every, checkpoint_every=args.steps,
                                 log_every=args.val_every, **recipe)
            run_dir = root / "runs" / name
            t0 = time.perf_counter()
            out = train(config, view, run_dir, val_data=val, progress=False, tensorboard=False)
            aps = [r["val_ap"] for r in read_log(run_dir / "log.csv") if r.get("val_ap") is not None]
            result["runs"][name] = {
                "recipe": {k: getattr(config, k) for k in ("sampler", "lr_schedule", "ema_decay", "bn_recompute")},
                "val_ap": out["val"]["val_ap"], "val_ap_se": out["val"]["val_ap_se"],
                "val_accuracy": out["val"]["val_accuracy"], "best_val_ap": max(aps), "val_aps": aps,
                "seconds_per_step": out["train_seconds"] / args.steps, "wall_s": time.perf_counter() - t0,
            }
            print(f"{name}: val AP {out['val']['val_ap']:.3f} +- {out['val']['val_ap_se']:.3f} "
                  f"(best {max(aps):.3f}), {1e3 * out['train_seconds'] / args.steps:.0f} ms/step", flush=True)
        full.close()
        val.close()
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
