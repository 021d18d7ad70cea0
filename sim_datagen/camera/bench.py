"""Time per scan of the two camera backends (open3d ray casting vs SAPIEN's Vulkan camera).

    python -m sim_datagen.camera.bench [--repeats 7] [--size 448] [--points 10000]

Scene: a 3 m ground slab, a table top and four items (box, cylinder, sphere, cone) - the
size of a placement scene.  Each backend renders once untimed (its warm-up: open3d's first
ray cast, SAPIEN's render system and shader compilation; reported as ``warmup_s``), then
the backends take turns for ``repeats`` random viewpoints; a scan is
:meth:`Camera.scan` (render + back-projection + FPS to ``points``), and ``render_ms`` is the
render alone.  Medians.  The last stdout line is one JSON object with the CPU's model and
``sapien_vs_open3d`` = SAPIEN's median scan time / open3d's (same run, same viewpoints).
Without a Vulkan device the SAPIEN side is skipped with the reason (``make setup-vulkan``
installs Mesa's software lavapipe).  Lavapipe's thread count is ``LP_NUM_THREADS``
(default: one per core).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import numpy as np

from sim_datagen.camera.intrinsics import DEFAULT_IMAGE_SIZE


def bench_scene():
    """[(trimesh, label)] of the benchmark scene (world frame, z up, metres)."""
    import trimesh

    ground = trimesh.creation.box((3.0, 3.0, 0.02)).apply_translation((0, 0, -0.01))
    table = trimesh.creation.box((1.2, 0.8, 0.04)).apply_translation((0, 0, 0.70))
    items = [trimesh.creation.box((0.15, 0.1, 0.2)).apply_translation((-0.3, 0.1, 0.82)),
             trimesh.creation.cylinder(radius=0.05, height=0.25).apply_translation((0.2, -0.2, 0.845)),
             trimesh.creation.icosphere(subdivisions=3, radius=0.08).apply_translation((0.35, 0.2, 0.80)),
             trimesh.creation.cone(radius=0.07, height=0.18).apply_translation((-0.1, -0.25, 0.72))]
    return [(ground, 0), (table, 1)] + [(mesh, 2 + i) for i, mesh in enumerate(items)]


def _timed(fn, *args) -> float:
    start = time.perf_counter()
    fn(*args)
    return time.perf_counter() - start


def run(repeats: int = 7, size: int = DEFAULT_IMAGE_SIZE, points: int = 10000, seed: int = 0) -> dict:
    """Benchmark both backends -> the result dict (see the module docstring)."""
    from o2o_core.platform.cpu_features import cpu_features
    from sim_datagen.camera import Camera
    from sim_datagen.camera.render_sapien import vulkan_unavailable_reason

    if repeats < 1 or size < 16 or points < 1:
        raise ValueError("repeats >= 1, size >= 16 and points >= 1 are required")
    meshes = bench_scene()
    backends = ["open3d"]
    skipped = vulkan_unavailable_reason()
    if skipped is None:
        backends.append("sapien")
    cams = {b: Camera(b, width=size, height=size) for b in backends}
    rng = np.random.default_rng(seed)
    poses = [cams["open3d"].sample_pose(rng, (0, 0, 0.75)) for _ in range(repeats + 1)]
    result = {"cpu": cpu_features().model, "size": size, "points": points, "repeats": repeats}
    times = {b: {"scan": [], "render": []} for b in backends}
    for b in backends:
        result[f"{b}_warmup_s"] = round(_timed(cams[b].render, meshes, poses[0]), 2)
    for i, pose in enumerate(poses[1:]):
        for b in backends:
            times[b]["render"].append(_timed(cams[b].render, meshes, pose))
            times[b]["scan"].append(_timed(cams[b].scan, meshes, pose, points, np.random.default_rng(i)))
        print(f"[camera bench] viewpoint {i + 1}/{repeats}", file=sys.stderr, flush=True)
    for b in backends:
        result[f"{b}_scan_ms"] = round(1e3 * statistics.median(times[b]["scan"]), 1)
        result[f"{b}_render_ms"] = round(1e3 * statistics.median(times[b]["render"]), 1)
    if skipped is None:
        result["sapien_vs_open3d"] = round(result["sapien_scan_ms"] / result["open3d_scan_ms"], 2)
    else:
        result["sapien_skipped"] = skipped
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sim_datagen.camera.bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=7, help="timed viewpoints per backend (median)")
    parser.add_argument("--size", type=int, default=DEFAULT_IMAGE_SIZE, help="image width = height in pixels")
    parser.add_argument("--points", type=int, default=10000, help="points per scan after FPS")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        result = run(args.repeats, args.size, args.points, args.seed)
    except ValueError as exc:
        print(f"camera bench: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
