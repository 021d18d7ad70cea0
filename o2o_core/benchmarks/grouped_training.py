"""Training-step benchmark: grouped batches (G scans x Q queries) vs one query per sample.

    o2o bench-train --preset small --method ours [--groups 4 --queries 8] [--threads 2] [--bf16]

Both paths train on the *same* samples, in one process, interleaved step by step so that
machine load hits them alike:

* inputs: a synthetic split (:mod:`o2o_core.training.synthetic`: table-top scans with
  boxes, ``--trials-per-scan`` trials per scan, every trial with its own acting object
  as ``o2o datagen`` writes them, or ``--objects-per-scan K`` shared ones) at the preset's
  cloud sizes, drawn by the real :class:`GroupedBatchSampler` and :class:`GroupedSamples`
  of placement (augmented negatives on), so the number of distinct acting objects per
  batch is what training sees;
* **grouped step**: ``model(scenes [G], ..., objects [U], query_index [G, Q],
  object_index [G, Q])`` + BCE + backward + Adam;
* **reference step**: the same G·Q samples as today's batches, one query per sample
  (each sample its own copy of its group's scene and object), on a second model with the
  same initial weights;
* ``batch_prep_ms``: median time to prepare one grouped batch from the HDF5 shards
  (trial reads, subsample, augmentation, collation; the one-query path reads as many trials);
* ``max_abs_logit_diff``: eval mode, grouped vs per-sample logits of the first batch, on a
  copy of the grouped model whose critic output is rescaled to unit spread over that batch
  (a fresh critic is nearly constant, which would make any difference look small).

Timed: forward + backward + optimiser only (batches are prepared beforehand), median over
``--repeats`` after one warm-up step each.  The last stdout line is one JSON object.

Profile of the grouped step (phases, the point ops' cumulative time, the top ATen ops):
``OMP_WAIT_POLICY=PASSIVE python -m o2o_core.benchmarks.grouped_training --profile --method M``
(:func:`profile_train_step`).
"""

from __future__ import annotations

import copy
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

#: Keys every result holds (the command's contract; more keys follow them).
RESULT_KEYS = ("samples_per_s", "reference_samples_per_s", "speedup", "max_abs_logit_diff", "method",
               "preset", "groups", "queries", "threads", "device", "cpu")


def _synthetic_batches(preset, groups: int, queries: int, count: int, trials_per_scan: int,
                       objects_per_scan: int | None, seed: int, root: Path) -> tuple[list[dict], list[float]]:
    """``count`` collated grouped batches of placement drawn from a synthetic split, and the
    seconds each took to prepare (trial reads, subsample, augmentation, collation)."""
    from o2o_core.data import TrialDataset
    from o2o_core.training.config import AugmentConfig
    from o2o_core.training.grouped_sampler import GroupedBatchSampler, scan_ids_of
    from o2o_core.training.grouped_samples import GroupedSamples, collate_groups
    from o2o_core.training.synthetic import write_synthetic_split

    split = write_synthetic_split(root, "placement", "bench", scans=max(8, 2 * groups), trials_per_scan=trials_per_scan,
                                  n=2 * preset.n_scene, m=2 * preset.n_object, seed=seed,
                                  objects_per_scan=objects_per_scan)
    data = TrialDataset(split)
    scan_ids = scan_ids_of(data)
    sampler = GroupedBatchSampler(data.labels, data.scene_categories, scan_ids, groups, queries, count,
                                  seed=seed, augmented_negatives=True)
    samples = GroupedSamples(data, scan_ids, preset.n_scene, preset.n_object, AugmentConfig.for_task("placement"))
    batches, seconds = [], []
    for step in range(count):
        t0 = time.perf_counter()
        batches.append(collate_groups([samples[g] for g in sampler.batch(step)]))
        seconds.append(time.perf_counter() - t0)
    data.close()
    return batches, seconds


def set_torch_threads(threads: int | None) -> None:
    """torch's intra-op threads for a benchmark (None: leave torch's default); ValueError below 1."""
    if threads is not None:
        if threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        torch.set_num_threads(threads)


def unit_spread_copy(model, spread: float) -> torch.nn.Module:
    """Eval copy of ``model`` with its critic's output layer divided by ``spread`` (the
    standard deviation of its logits on some inputs), so that on those inputs the copy's
    logits have unit spread: a fresh critic is nearly constant, which would make any
    difference between two scoring paths look small."""
    probe = copy.deepcopy(model).eval()
    with torch.no_grad():
        probe.critic.mlp.lin1.weight /= max(float(spread), 1e-12)
    return probe


def _unit_spread_copy(model, flat: dict) -> torch.nn.Module:
    """Eval copy of ``model`` whose critic logits have unit standard deviation on ``flat``."""
    with torch.no_grad():
        spread = copy.deepcopy(model).eval()(flat["scene_xyz"], flat["scene_normals"], flat["object_xyz"],
                                             flat["query_index"]).std()
    return unit_spread_copy(model, float(spread))


def max_abs_logit_diff(model, batch: dict) -> float:
    """Largest |grouped - per-sample| logit in eval mode on ``batch`` (critic rescaled to unit spread)."""
    from o2o_core.evaluation.scoring import grouped_logits
    from o2o_core.training.grouped_samples import flatten_groups

    flat = flatten_groups(batch)
    probe = _unit_spread_copy(model, flat)
    with torch.no_grad():
        grouped = grouped_logits(probe, batch, torch.device("cpu"))
        single = probe(flat["scene_xyz"], flat["scene_normals"], flat["object_xyz"], flat["query_index"]).reshape(-1)
    return float((grouped - single).abs().max())


def run_bench_train(preset: str = "small", method: str = "ours", groups: int = 4, queries: int = 8,
                    threads: int | None = None, bf16: bool = False, repeats: int = 5, trials_per_scan: int = 32,
                    objects_per_scan: int | None = None, seed: int = 0, progress: bool = True) -> dict:
    """Time grouped vs one-query training steps; returns the result dict (see the module docstring)."""
    from o2o_core.evaluation.scoring import forward_batch, grouped_logits
    from o2o_core.models import build_model, get_preset
    from o2o_core.platform.cpu_features import cpu_features, resolve_cpu_dtype
    from o2o_core.training.grouped_samples import flatten_groups

    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    set_torch_threads(threads)
    dtype, warning = resolve_cpu_dtype("bf16" if bf16 else "fp32")
    if warning:
        print(f"warning: {warning}", file=sys.stderr, flush=True)
    p = get_preset(preset)
    with tempfile.TemporaryDirectory(prefix="o2o-bench-train-") as tmp:
        batches, prep_s = _synthetic_batches(p, groups, queries, repeats + 1, trials_per_scan, objects_per_scan, seed,
                                     Path(tmp))
    cpu = torch.device("cpu")
    models, optims = [], []
    for _ in range(2):
        torch.manual_seed(seed)
        models.append(build_model(method, p).train())
        optims.append(torch.optim.Adam(models[-1].parameters(), lr=1e-3, foreach=True))   # as o2o train

    def step(k: int, batch: dict) -> float:
        model, opt = models[k], optims[k]
        data = batch if k == 0 else flatten_groups(batch)
        t0 = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=dtype == "bf16"):
            logits = grouped_logits(model, data, cpu) if k == 0 else forward_batch(model, data, cpu)
        loss = torch.nn.functional.binary_cross_entropy_with_logits(logits.float(), data["label"].reshape(-1))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        return time.perf_counter() - t0

    times: tuple[list, list] = ([], [])
    steps = range(len(batches))
    if progress:
        from tqdm import tqdm
        steps = tqdm(steps, desc=f"bench-train {p.name}/{method}", unit="step", file=sys.stderr)
    for i in steps:                                    # step 0 is the warm-up of both paths
        for k in (0, 1):
            seconds = step(k, batches[i])
            if i:
                times[k].append(seconds)
    grouped_s, reference_s = statistics.median(times[0]), statistics.median(times[1])
    batch_size = groups * queries
    distinct = [len(b["object_xyz"]) for b in batches]
    result = {
        "samples_per_s": batch_size / grouped_s,
        "reference_samples_per_s": batch_size / reference_s,
        "speedup": reference_s / grouped_s,
        "max_abs_logit_diff": max_abs_logit_diff(models[0], batches[0]),
        "method": method, "preset": p.name, "groups": groups, "queries": queries,
        "threads": torch.get_num_threads(), "device": "cpu", "cpu": cpu_features().model,
        "cpu_features": cpu_features().as_dict(), "dtype": dtype, "bf16_requested": bool(bf16),
        "step_ms": 1e3 * grouped_s, "reference_step_ms": 1e3 * reference_s, "repeats": repeats,
        "batch_size": batch_size, "distinct_objects_per_batch": float(np.mean(distinct)),
        "batch_prep_ms": 1e3 * statistics.median(prep_s),
        "trials_per_scan": trials_per_scan, "objects_per_scan": objects_per_scan,
        "n_scene": p.n_scene, "n_object": p.n_object, "torch": torch.__version__,
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }
    return result


#: Python functions whose cumulative time :func:`profile_train_step` reports (module, name).
PROFILED_FUNCTIONS = (
    ("o2o_core.models.affordance", "encode_scene"), ("o2o_core.models.affordance", "encode_object"),
    ("o2o_core.models.affordance", "score"), ("o2o_core.ops.fps", "farthest_point_sample"),
    ("o2o_core.ops.neighbors", "nearest_in_radius"), ("o2o_core.ops.neighbors", "ball_query"),
    ("o2o_core.ops.neighbors", "knn"),
    ("o2o_core.ops.neighbors", "_knn_kdtree"), ("o2o_core.ops.neighbors", "_knn_brute"),
)


def profile_train_step(preset: str = "small", method: str = "ours", groups: int = 4, queries: int = 8,
                       threads: int | None = 2, steps: int = 3, top: int = 12, seed: int = 0,
                       foreach_adam: bool = True) -> dict:
    """Where a grouped training step's time goes (the step ``o2o bench-train`` times).

    Three passes over the same ``steps`` batches after one warm-up step: plain timing of
    the forward (+ BCE), backward and Adam phases (medians); ``cProfile`` for the
    cumulative time of :data:`PROFILED_FUNCTIONS` (encoders, scoring, the point ops);
    ``torch.profiler`` for the ``top`` ATen ops by self CPU time (summed over the step's
    threads, so shares are of CPU time, not of wall time).  All times are ms per step.
    ``foreach_adam=False`` steps Adam tensor by tensor (torch's CPU default; the result is
    bit-identical), to profile code from before ``o2o train`` used ``foreach``.
    """
    import cProfile
    import pstats

    from torch.profiler import ProfilerActivity, profile

    from o2o_core.evaluation.scoring import grouped_logits
    from o2o_core.models import build_model, get_preset

    if threads is not None:
        torch.set_num_threads(threads)
    p = get_preset(preset)
    with tempfile.TemporaryDirectory(prefix="o2o-profile-train-") as tmp:
        batches, _ = _synthetic_batches(p, groups, queries, steps + 1, 32, None, seed, Path(tmp))
    torch.manual_seed(seed)
    model = build_model(method, p).train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, foreach=True if foreach_adam else None)
    cpu = torch.device("cpu")

    def step(batch: dict) -> tuple[float, float, float]:
        t0 = time.perf_counter()
        logits = grouped_logits(model, batch, cpu)
        loss = torch.nn.functional.binary_cross_entropy_with_logits(logits, batch["label"].reshape(-1))
        t1 = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        t2 = time.perf_counter()
        opt.step()
        return t1 - t0, t2 - t1, time.perf_counter() - t2

    step(batches[0])
    phases = [step(b) for b in batches[1:]]
    forward, backward, optimiser = (1e3 * statistics.median(ph[i] for ph in phases) for i in range(3))
    profiler = cProfile.Profile()
    profiler.enable()
    for b in batches[1:]:
        step(b)
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    functions = {}
    for module, name in PROFILED_FUNCTIONS:
        path = sys.modules[module].__file__
        cum = sum(v[3] for (file, _, func), v in stats.items() if func == name and file == path)
        functions[f"{module.rsplit('.', 1)[1]}.{name}"] = 1e3 * cum / steps
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for b in batches[1:]:
            step(b)
    events = sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)
    total = sum(e.self_cpu_time_total for e in events)
    ops = [{"op": e.key, "self_cpu_ms": e.self_cpu_time_total / 1e3 / steps,
            "share": e.self_cpu_time_total / total, "calls": e.count // steps} for e in events[:top]]
    return {"method": method, "preset": p.name, "groups": groups, "queries": queries,
            "threads": torch.get_num_threads(), "steps": steps, "foreach_adam": foreach_adam, "step_ms": forward + backward + optimiser,
            "forward_ms": forward, "backward_ms": backward, "optimiser_ms": optimiser,
            "functions_ms": functions, "top_ops": ops,
            "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None}


def main(argv=None) -> None:
    """``OMP_WAIT_POLICY=PASSIVE python -m o2o_core.benchmarks.grouped_training --profile``:
    :func:`profile_train_step` as one JSON object (the A/B timing itself is ``o2o bench-train``;
    set the wait policy as ``o2o bench-train`` does, before torch loads)."""
    import argparse
    import json

    parser = argparse.ArgumentParser(description="Where a grouped training step's time goes (one JSON object).")
    parser.add_argument("--profile", action="store_true", required=True, help="profile one grouped step")
    parser.add_argument("--preset", default="small")
    parser.add_argument("--method", default="ours")
    parser.add_argument("--groups", type=int, default=4)
    parser.add_argument("--queries", type=int, default=8)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--per-tensor-adam", action="store_true", help="Adam tensor by tensor (the code before)")
    args = parser.parse_args(argv)
    result = profile_train_step(args.preset, args.method, args.groups, args.queries, args.threads, args.steps,
                                foreach_adam=not args.per_tensor_adam)
    print(json.dumps({**result, "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY", "unset")}))


if __name__ == "__main__":
    main()
