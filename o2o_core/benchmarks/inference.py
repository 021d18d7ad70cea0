"""``o2o bench``: fast path vs the straightforward reference vs the FLOP floor, in one run.

Inputs are realistic (scene.py: a z-buffered scan of a table with a few items and a
mug-sized acting object) and the network is **randomly initialised** (random_model.py;
BN statistics drawn at random, critic calibrated on this scene so the heatmap spans
[0, 1]).  Timings are medians over ``repeats`` full ``Predictor.predict`` calls made in
the same process; ratios are what to compare across machines.

The reference (seed_scoring.reference_seed_logits) is timed on all k seeds when it is
expected to take at most ``reference_budget_s``; otherwise on k' FPS seeds and its
seed-scoring time is scaled by k / k' (the per-seed cost is constant).  ``max_abs_diff``
then compares the heatmaps of the fast path and the reference both built from the same
k' seeds, ``max_abs_diff_seeds`` their per-seed probabilities.
"""

from __future__ import annotations

import os
import statistics
import sys

import numpy as np

from o2o_core.evaluation.metrics import average_precision
from o2o_core.presets import PRESETS, Preset

#: Extra preset for quick runs and tests (not a training preset).
TINY = Preset("tiny", n_scene=512, n_object=64, n_seeds=32, scene_npoints=(128, 64, 16, 8),
              scene_nsample=8, object_npoints=(32, 16), object_nsample=8)
BENCH_PRESETS = {**PRESETS, "tiny": TINY}


def _log(msg: str) -> None:
    print(f"[bench] {msg}", file=sys.stderr, flush=True)


def _median_predict(pred, scene, normals, obj, repeats, label, **kw):
    from tqdm import tqdm

    runs = []
    for _ in tqdm(range(repeats), desc=label, file=sys.stderr, leave=False):
        runs.append(pred.predict(scene, obj, scene_normals=normals, **kw))
    mid = sorted(runs, key=lambda r: r.inference_ms)[len(runs) // 2]
    return statistics.median(r.inference_ms for r in runs), mid


def _yaw_split(yaw_ms: float, one_ms: float, yaws: int) -> dict:
    """What each extra yaw costs, and what it may cost for a Y-yaw search within 4x one yaw.

    ``yaw_extra_ms`` = (Y-yaw latency - one-yaw latency) / (Y - 1);
    ``yaw_extra_for_4x_ms`` = 3 * one-yaw latency / (Y - 1) (the issue's goal: 8 yaws <= 4x).
    """
    return {"yaw_extra_ms": round((yaw_ms - one_ms) / (yaws - 1), 2),
            "yaw_extra_for_4x_ms": round(3.0 * one_ms / (yaws - 1), 2)}


def _knn_used(pred) -> str:
    """Which 3-NN the Predictor's fast path runs: native | kdtree | brute."""
    from o2o_core.inference.seed_scoring import native_kernels

    if pred.device.type != "cpu" or pred.knn == "brute":
        return "brute"
    if pred.knn == "kdtree":
        return "kdtree"
    return "native" if native_kernels(pred.knn, pred.device) is not None else "kdtree"


def _native_lanes(pred) -> int | None:
    """Kernel points per step of the native 3-NN (16 with AVX-512, 1 scalar), None without it."""
    from o2o_core.inference.kernel_knn import vector_lanes
    from o2o_core.inference.seed_scoring import native_kernels

    lib = native_kernels(pred.knn, pred.device)
    return vector_lanes(lib) if lib is not None else None


def run_benchmark(preset: str = "paper", device: str = "cpu", yaw_samples: int = 1, repeats: int = 5,
                  bf16: bool = False, reference_budget_s: float = 60.0, seed: int = 0,
                  features=None, dense_points: int = 0) -> dict:
    """Run the benchmark and return the result dict (what ``o2o bench`` prints as JSON).

    ``dense_points`` > n also times the fast path on a scan of that many points with
    ``max_points = n`` (FPS down-sampling first, o2o_core.inference.dense), as the node
    does with a camera cloud: ``latency_dense_ms`` and ``dense_timings_ms`` (its
    ``downsample_ms`` holds the FPS and the nearest-sample spreading).

    ``cpu_features`` in the result is the detected CPU (``o2o_core.platform.cpu_features``;
    ``features`` overrides it, for tests).  With ``bf16`` on a CPU without native bf16 the
    bf16 timings are skipped and ``bf16_fallback`` says why: there the Predictor runs fp32
    for ``dtype='bf16'``, so a "bf16" timing would be the fp32 path again.
    """
    import torch

    from o2o_core.benchmarks.flop_floor import gemm_throughput, kernel_mlp_flops
    from o2o_core.benchmarks.random_model import calibrate_logits, randomised_model
    from o2o_core.benchmarks.scene import mug_cloud, table_scan
    from o2o_core.inference.predictor import Predictor
    from o2o_core.platform.cpu_features import cpu_features, resolve_cpu_dtype

    if preset not in BENCH_PRESETS:
        raise ValueError(f"unknown preset {preset!r}; expected one of {', '.join(BENCH_PRESETS)}")
    if repeats < 1 or yaw_samples < 1:
        raise ValueError("repeats and yaw_samples must be >= 1")
    features = features if features is not None else cpu_features()
    sizes = BENCH_PRESETS[preset]
    n, m, k = sizes.n_scene, sizes.n_object, sizes.n_seeds
    _log(f"inputs: table scan n={n}, mug m={m}; k={k} seeds; random-init network, preset {preset}")
    scene, normals = table_scan(n, items=4, seed=seed, dense=max(100000, 40 * n))
    obj = mug_cloud(m, seed=seed)
    model = randomised_model("ours", sizes, "placement", seed=seed)
    pred = Predictor(model, device=device, dtype="fp32")
    calib = pred.predict(scene, obj, scene_normals=normals, num_seeds=min(k, 128))
    calibrate_logits(model, calib.seed_logits)
    pred = Predictor(model, device=device, dtype="fp32")        # rebuilt: it copies the weights

    _log("warm-up, then the fast path (fp32)")
    pred.predict(scene, obj, scene_normals=normals)
    fast_ms, fast = _median_predict(pred, scene, normals, obj, repeats, "fast fp32")

    dense = None
    if dense_points and dense_points > n:
        _log(f"dense scan: {dense_points} points down-sampled to {n} (max_points), the fast path (fp32)")
        d_scene, d_normals = table_scan(dense_points, items=4, seed=seed, dense=20 * dense_points)
        pred.predict(d_scene, obj, scene_normals=d_normals, max_points=n)
        dense = (dense_points,) + _median_predict(pred, d_scene, d_normals, obj, repeats, "fast fp32, dense",
                                                  max_points=n)

    _log("reference: timing a few seeds to size it")
    probe_k = min(k, 4)
    probe = pred.predict(scene, obj, scene_normals=normals, num_seeds=probe_k, reference=True)
    per_seed_ms = probe.timings["seed_scoring_ms"] / probe_k
    fixed_ms = probe.inference_ms - probe.timings["seed_scoring_ms"]
    estimate_s = (fixed_ms + per_seed_ms * k) / 1e3
    ref_k = k if estimate_s <= reference_budget_s else max(probe_k, int(k * reference_budget_s / estimate_s / 2))
    _log(f"reference estimated at {estimate_s:.1f} s for k={k}; timing it on {ref_k} seeds")
    ref = pred.predict(scene, obj, scene_normals=normals, num_seeds=ref_k, reference=True)
    ref_scoring = ref.timings["seed_scoring_ms"]
    reference_ms = ref.inference_ms - ref_scoring + ref_scoring * k / ref_k
    fast_same = fast if ref_k == k else pred.predict(scene, obj, scene_normals=normals, num_seeds=ref_k)
    max_abs_diff = float(np.abs(fast_same.heatmap - ref.heatmap).max())
    max_abs_diff_seeds = float(np.abs(fast_same.seed_scores - ref.seed_scores).max())

    _log("floor: FLOPs of the object-kernel MLP / measured GEMM throughput")
    widths = [model.kernel_conv.mlp[0].in_features] + [
        lin.out_features for lin in model.kernel_conv.mlp if isinstance(lin, torch.nn.Linear)]
    points = k * m
    rows = pred.scorer.seed_chunk * m
    flops = kernel_mlp_flops(widths, points)
    fp32_rate = gemm_throughput(widths, rows, points, torch.float32, pred.device)
    result = {
        "latency_ms": round(fast_ms, 2),
        "reference_ms": round(reference_ms, 2),
        "floor_ms": round(1e3 * flops / fp32_rate, 2),
        "speedup": round(reference_ms / fast_ms, 2),
        "max_abs_diff": max_abs_diff,
        "max_abs_diff_seeds": max_abs_diff_seeds,
        "device": str(pred.device) if pred.device.type == "cuda" else f"cpu ({features.model})",
        "cpu_features": features.as_dict(),
        "preset": preset, "n_scene": n, "n_object": m, "n_seeds": k, "feat_dim": sizes.feat_dim,
        "repeats": repeats, "threads": torch.get_num_threads(), "cores": os.cpu_count(),
        "reference_scaled": ref_k < k, "reference_seeds_timed": ref_k,
        "kernel_mlp_gflop": round(flops / 1e9, 3),
        "floor_split_ms": round(1e3 * kernel_mlp_flops(widths, points, split=True) / fp32_rate, 2),
        "gemm_gflops_fp32": round(fp32_rate / 1e9, 1),
        "fast_timings_ms": {key: round(val, 1) for key, val in fast.timings.items()},
        "knn": _knn_used(pred),
        "native_vector_lanes": _native_lanes(pred),
        "model": "randomly initialised (seeded), critic calibrated on the bench scene; not trained",
    }
    if pred.device.type == "cuda":
        result["device_name"] = torch.cuda.get_device_name(pred.device)
    if dense is not None:
        result.update(dense_points=dense[0], latency_dense_ms=round(dense[1], 2),
                      dense_timings_ms={key: round(val, 1) for key, val in dense[2].timings.items()})
    if result["knn"] == "native":
        _log("the same fast path with the k-d tree 3-NN instead of the native search")
        pred_kd = Predictor(model, device=device, dtype="fp32", knn="kdtree")
        pred_kd.predict(scene, obj, scene_normals=normals)
        kd_ms, kd = _median_predict(pred_kd, scene, normals, obj, repeats, "fast fp32, k-d tree")
        result.update(latency_kdtree_ms=round(kd_ms, 2), native_speedup_vs_kdtree=round(kd_ms / fast_ms, 2),
                      kdtree_timings_ms={key: round(val, 1) for key, val in kd.timings.items()},
                      max_abs_diff_native_vs_kdtree=float(np.abs(kd.heatmap - fast.heatmap).max()))
    bf16_dtype, bf16_warning = (resolve_cpu_dtype("bf16", features) if pred.device.type == "cpu"
                                else ("bf16", None))
    if bf16 and bf16_warning:
        _log(f"warning: {bf16_warning}; bf16 timings skipped")
        result.update(bf16_fallback=bf16_warning, bf16_dtype_used=bf16_dtype)
    bf16 = bf16 and not bf16_warning
    if bf16:
        _log("bf16 fast path")
        result["bf16_dtype_used"] = "bf16"
        pred_bf = Predictor(model, device=device, dtype="bf16", features=features)
        pred_bf.predict(scene, obj, scene_normals=normals)
        bf_ms, bf = _median_predict(pred_bf, scene, normals, obj, repeats, "fast bf16")
        positives = fast.applicable & (fast.heatmap >= 0.5)
        # AP in points, tied scores one step (bf16 rounds many heatmap values alike)
        mask = fast.applicable
        ap_fp32 = 100.0 * average_precision(fast.heatmap[mask], positives[mask])
        ap_bf16 = 100.0 * average_precision(bf.heatmap[mask], positives[mask])
        bf_rate = gemm_throughput(widths, rows, points, torch.bfloat16, pred.device)
        result.update(latency_bf16_ms=round(bf_ms, 2), bf16_speedup_vs_fp32=round(fast_ms / bf_ms, 2),
                      bf16_max_abs_diff=float(np.abs(bf.heatmap - fast.heatmap).max()),
                      bf16_ap_change_points=round(ap_fp32 - ap_bf16, 3),
                      bf16_ap_note="AP of the bf16 heatmap at finding the fp32 heatmap's points >= 0.5 "
                                   "(fp32 itself scores 100); labelled-data AP needs trained weights",
                      floor_bf16_ms=round(1e3 * flops / bf_rate, 2), gemm_gflops_bf16=round(bf_rate / 1e9, 1),
                      floor_split_bf16_ms=round(1e3 * kernel_mlp_flops(widths, points, split=True) / bf_rate, 2),
                      bf16_timings_ms={key: round(val, 1) for key, val in bf.timings.items()})
    if yaw_samples > 1:
        _log(f"yaw search with {yaw_samples} yaws")
        pred.predict(scene, obj, scene_normals=normals, yaw_samples=yaw_samples)
        yaw_ms, _ = _median_predict(pred, scene, normals, obj, repeats, f"fast {yaw_samples} yaws",
                                    yaw_samples=yaw_samples)
        result.update(yaw_samples=yaw_samples, latency_yaw_ms=round(yaw_ms, 2),
                      yaw_cost_ratio=round(yaw_ms / fast_ms, 2), **_yaw_split(yaw_ms, fast_ms, yaw_samples))
        if bf16:
            pred_bf.predict(scene, obj, scene_normals=normals, yaw_samples=yaw_samples)
            yaw_bf_ms, _ = _median_predict(pred_bf, scene, normals, obj, repeats, f"fast bf16 {yaw_samples} yaws",
                                           yaw_samples=yaw_samples)
            result.update(latency_yaw_bf16_ms=round(yaw_bf_ms, 2), yaw_cost_ratio_bf16=round(yaw_bf_ms / bf_ms, 2),
                          **{f"{key}_bf16": val for key, val in _yaw_split(yaw_bf_ms, bf_ms, yaw_samples).items()})
    return result
