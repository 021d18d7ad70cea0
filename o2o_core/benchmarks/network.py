"""Benchmark of the network's training step and of the point ops (not a test).

    python -m o2o_core.benchmarks.network [--preset small] [--batch 32] [--repeats 5]
                                        [--threads 0] [--device cpu|cuda] [--skip-ops] [--bf16] [--bf16-ab]
                                        [--compare small,small-ball,...] [--extents DATA_ROOT]

Training step: forward + BCE + backward + Adam on random clouds of the preset's sizes,
median over ``--repeats`` (after one warm-up).  In the same run it measures fp32 GEMM
throughput and counts the FLOPs of every Linear layer of the forward pass (hooks), so the
step is reported against a floor: 3 x forward-Linear FLOPs (forward + two backward GEMMs)
over the measured GEMM rate.  Point ops: FPS, 3-NN by k-d tree vs brute force (same run,
ratio), ball query at the preset's first SA level; on CPU also FPS of scan clouds 10000 -> 1000,
40000 -> 10000 and 100000 -> 10000 with each backend (o2o_core/benchmarks/fps.py, ``fps_scan_*``
keys).  ``--compare`` times the training step of several presets interleaved in one run
(``compare_<preset>_step_ms`` and the ratio to the first).  ``--extents`` measures the
scans and acting objects of a data root (:func:`scale_report`), the figures the ball
presets' radii are scaled by.  The last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _median_s(fn, repeats: int, device: torch.device) -> float:
    fn()
    _sync(device)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        _sync(device)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def gemm_gflops(device: torch.device, repeats: int = 5) -> float:
    """Measured fp32 GEMM throughput (GFLOP/s) at a point-MLP-like shape [65536,128] x [128,128]."""
    a = torch.randn(65536, 128, device=device)
    b = torch.randn(128, 128, device=device)
    sec = _median_s(lambda: a @ b, repeats, device)
    return 2 * 65536 * 128 * 128 / sec / 1e9


def forward_linear_flops(model: torch.nn.Module, run) -> int:
    """FLOPs (2 per multiply-add) of all nn.Linear layers during ``run()``."""
    total = [0]

    def hook(mod, inp, _out):
        total[0] += 2 * inp[0].numel() // mod.in_features * mod.in_features * mod.out_features

    handles = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, torch.nn.Linear)]
    try:
        with torch.no_grad():
            run()
    finally:
        for h in handles:
            h.remove()
    return total[0]


def bench_train_step(preset: str, batch: int, repeats: int, device: torch.device, method: str = "ours",
                     bf16: bool = False, bf16_ab: bool = False) -> dict:
    from o2o_core.models import build_model, get_preset

    p = get_preset(preset)
    g = torch.Generator().manual_seed(0)
    scene = (torch.rand(batch, p.n_scene, 3, generator=g) * torch.tensor([1.2, 0.8, 0.4])).to(device)
    normals = torch.nn.functional.normalize(torch.randn(batch, p.n_scene, 3, generator=g), dim=-1).to(device)
    obj = ((torch.rand(batch, p.n_object, 3, generator=g) - 0.5) * 0.2).to(device)
    query = torch.randint(0, p.n_scene, (batch, 1), generator=g).to(device)
    labels = torch.randint(0, 2, (batch, 1), generator=g).float().to(device)
    model = build_model(method, p).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)

    def step_in(use_bf16: bool):
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=use_bf16):
            logits = model(scene, normals, obj, query)
        loss = torch.nn.functional.binary_cross_entropy_with_logits(logits.float(), labels)
        opt.zero_grad()
        loss.backward()
        opt.step()

    def step():
        step_in(bf16)

    flops = forward_linear_flops(model, lambda: model(scene, normals, obj, query))
    step_s = _median_s(step, repeats, device)
    extra = {}
    if bf16_ab:   # fp32 and bf16-autocast steps interleaved on the same model, same run
        times = {False: [], True: []}
        for mode in (False, True):
            step_in(mode)
        for _ in range(repeats):
            for mode in (False, True):
                t0 = time.perf_counter()
                step_in(mode)
                _sync(device)
                times[mode].append(time.perf_counter() - t0)
        extra = {"ab_fp32_step_ms": 1e3 * statistics.median(times[False]),
                 "ab_bf16_step_ms": 1e3 * statistics.median(times[True]),
                 "ab_bf16_speedup": statistics.median(times[False]) / statistics.median(times[True])}
    rate = gemm_gflops(device)
    floor_s = 3 * flops / (rate * 1e9)
    return {"train_step_ms": 1e3 * step_s, "train_forward_gflop": flops / 1e9, "gemm_gflops": rate,
            "train_floor_ms": 1e3 * floor_s, "train_step_over_floor": step_s / floor_s,
            "train_autocast_bf16": bf16, "batch": batch, "preset": p.name, "method": method, "n_scene": p.n_scene,
            "n_object": p.n_object, **extra}


def bench_ops(preset: str, repeats: int, device: torch.device) -> dict:
    from o2o_core.models import get_preset
    from o2o_core.ops import ball_query, farthest_point_sample, knn, nearest_in_radius

    p = get_preset(preset)
    g = torch.Generator().manual_seed(1)
    scene = torch.rand(1, 10000, 3, generator=g).to(device)
    queries = torch.rand(1, 200000, 3, generator=g).to(device)
    batch_scene = torch.rand(32, p.n_scene, 3, generator=g).to(device)
    out = {
        "fps_10000_to_1000_ms": 1e3 * _median_s(lambda: farthest_point_sample(scene, 1000), repeats, device),
        f"fps_b32_{p.n_scene}_to_{p.scene_npoints[0]}_ms":
            1e3 * _median_s(lambda: farthest_point_sample(batch_scene, p.scene_npoints[0]), repeats, device),
        f"ball_query_b32_{p.scene_npoints[0]}x{p.n_scene}_ms":
            1e3 * _median_s(lambda: ball_query(batch_scene[:, :p.scene_npoints[0]], batch_scene,
                                               p.scene_radii[0], p.scene_nsample), repeats, device),
        f"nearest_in_radius_b32_{p.scene_npoints[0]}x{p.n_scene}_ms":
            1e3 * _median_s(lambda: nearest_in_radius(batch_scene[:, :p.scene_npoints[0]], batch_scene,
                                                      p.scene_radii[0], p.scene_nsample), repeats, device),
    }
    # brute force is timed on the first 1/10 of the queries and scaled linearly (it is
    # linear in Q); the k-d tree on all of them
    sub = queries[:, : queries.shape[1] // 10]
    brute_s = 10 * _median_s(lambda: knn(sub, scene, 3, backend="brute"), max(1, repeats // 2), device)
    out["knn3_200k_into_10k_brute_ms_scaled_from_20k"] = 1e3 * brute_s
    if device.type == "cpu":
        tree_s = _median_s(lambda: knn(queries, scene, 3, backend="kdtree"), repeats, device)
        out["knn3_200k_into_10k_kdtree_ms"] = 1e3 * tree_s
        out["knn_kdtree_speedup"] = brute_s / tree_s
        out["fps_10000_to_1000_torch_ms"] = 1e3 * _median_s(
            lambda: farthest_point_sample(scene, 1000, backend="torch"), repeats, device)
        from o2o_core.benchmarks.fps import bench_fps

        out.update(bench_fps("scan", repeats=max(1, repeats // 2)))   # each backend, 10k..100k points
    return out


def _random_batch(p, batch: int, device: torch.device, seed: int = 0):
    """Random clouds of a preset's sizes: scene [B, n, 3] in a 1.2 x 0.8 x 0.4 m box, normals,
    object [B, m, 3] in a 20 cm cube, one query and label per row."""
    g = torch.Generator().manual_seed(seed)
    scene = (torch.rand(batch, p.n_scene, 3, generator=g) * torch.tensor([1.2, 0.8, 0.4])).to(device)
    normals = torch.nn.functional.normalize(torch.randn(batch, p.n_scene, 3, generator=g), dim=-1).to(device)
    obj = ((torch.rand(batch, p.n_object, 3, generator=g) - 0.5) * 0.2).to(device)
    query = torch.randint(0, p.n_scene, (batch, 1), generator=g).to(device)
    labels = torch.randint(0, 2, (batch, 1), generator=g).float().to(device)
    return scene, normals, obj, query, labels


def compare_presets(presets: list[str], batch: int, repeats: int, device: torch.device,
                    method: str = "ours") -> dict:
    """Training steps (forward + BCE + backward + Adam) of several presets, interleaved.

    Each repeat runs one step of every preset in turn (after one warm-up step each), so a
    change in the machine's load hits all of them alike.  Returns per preset the median
    step (``compare_<name>_step_ms``), its ratio to the first preset's
    (``compare_<name>_over_<first>``) and the grouping.
    """
    from o2o_core.models import build_model, get_preset

    runs = []
    for name in presets:
        p = get_preset(name)
        model = build_model(method, p).to(device)
        opt = torch.optim.Adam(model.parameters(), lr=1e-3)
        scene, normals, obj, query, labels = _random_batch(p, batch, device)

        def step(model=model, opt=opt, args=(scene, normals, obj, query), labels=labels):
            loss = torch.nn.functional.binary_cross_entropy_with_logits(model(*args), labels)
            opt.zero_grad()
            loss.backward()
            opt.step()
        runs.append((p, step))
        step()
        _sync(device)
    times = {p.name: [] for p, _ in runs}
    for _ in range(repeats):
        for p, step in runs:
            t0 = time.perf_counter()
            step()
            _sync(device)
            times[p.name].append(time.perf_counter() - t0)
    first = runs[0][0].name
    out = {"compare_batch": batch, "compare_repeats": repeats}
    for p, _ in runs:
        out[f"compare_{p.name}_step_ms"] = 1e3 * statistics.median(times[p.name])
        out[f"compare_{p.name}_over_{first}"] = statistics.median(times[p.name]) / statistics.median(times[first])
        out[f"compare_{p.name}_grouping"] = p.grouping
    return out


def scale_report(data_root, max_shards: int = 20, preset: str = "small-ball") -> dict:
    """How large the scans and acting objects of a data root are, per task.

    Reads up to ``max_shards`` shards of the first split folder of every task under
    ``data_root`` (``<root>/<task>/<split>/shard-*.h5``, as ``o2o gen`` writes them).
    Per task: percentiles 10/50/90 of the scan's and the acting cloud's box diagonal (m),
    and for the preset's first scene SA level (FPS centres on up to 50 scans) the number of
    scan points inside the radius (how full a ball of ``nsample`` is) and the distance of
    the ``nsample``-th nearest point (the reach of kNN grouping at the same count).
    """
    import glob
    from pathlib import Path

    import h5py
    import numpy as np

    from o2o_core.models import get_preset
    from o2o_core.ops import farthest_point_sample, gather_points, knn, neighbors

    p = get_preset(preset)
    out = {}
    for task_dir in sorted(Path(data_root).iterdir()):
        shards = sorted(glob.glob(str(task_dir / "*" / "shard-*.h5")))[:max_shards]
        if not shards:
            continue
        scene_diag, object_diag, scans = [], [], []
        for f in shards:
            with h5py.File(f, "r") as h:
                xyz = h["scans/xyz"][:]
                obj = h["trials/object_xyz"][:]
            scene_diag += np.linalg.norm(xyz.max(1) - xyz.min(1), axis=1).tolist()
            object_diag += np.linalg.norm(obj.max(1) - obj.min(1), axis=1).tolist()
            scans += list(xyz)
        clouds = torch.from_numpy(np.stack(scans[:50]))
        centres = gather_points(clouds, farthest_point_sample(clouds, p.scene_npoints[0]))
        r2 = torch.tensor(p.scene_radii[0]).square()
        inside = (neighbors.squared_distances(centres, clouds) < r2).sum(-1).float()
        reach = knn(centres, clouds, p.scene_nsample)[0][..., -1]
        pct = lambda a: [round(float(v), 3) for v in np.percentile(np.asarray(a), [10, 50, 90])]
        out[task_dir.name] = {
            "scans": len(scene_diag), "trials": len(object_diag),
            "scene_diag_m_p10_50_90": pct(scene_diag), "object_diag_m_p10_50_90": pct(object_diag),
            f"points_inside_r{p.scene_radii[0]}_p10_50_90": pct(inside.flatten()),
            f"knn{p.scene_nsample}_reach_m_p10_50_90": pct(reach.flatten()),
        }
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="small")
    ap.add_argument("--method", default="ours")
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=0, help="torch intra-op threads (0: leave torch's default)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--skip-ops", action="store_true")
    ap.add_argument("--bf16", action="store_true", help="train step under torch.autocast(bfloat16)")
    ap.add_argument("--bf16-ab", action="store_true", help="also time fp32 vs bf16-autocast steps interleaved")
    ap.add_argument("--compare", default=None,
                    help="comma-separated presets: their training steps interleaved, ratios to the first "
                         "(instead of the single-preset step)")
    ap.add_argument("--extents", default=None, metavar="DATA_ROOT",
                    help="only measure the scans and objects of a data root (scale_report)")
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    result = {"device": str(device), "threads": torch.get_num_threads(), "torch": torch.__version__}
    if device.type == "cuda":
        result["device_name"] = torch.cuda.get_device_name(device)
    from o2o_core.platform.cpu_features import cpu_features

    result["cpu"] = cpu_features().model
    if args.extents:
        result.update(scale_report(args.extents, preset=args.preset))
        print(json.dumps(result))
        return 0
    if args.compare:
        result.update(compare_presets(args.compare.split(","), args.batch, args.repeats, device, args.method))
    else:
        result.update(bench_train_step(args.preset, args.batch, args.repeats, device, args.method, args.bf16,
                                       args.bf16_ab))
        print(f"train step {result['train_step_ms']:.0f} ms (floor {result['train_floor_ms']:.0f} ms)", flush=True)
    if not args.skip_ops:
        result.update(bench_ops(args.preset, args.repeats, device))
    print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in result.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
