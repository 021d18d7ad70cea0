"""Micro-benchmarks of two fast-path pieces, on one thread, against their plain forms.

    python -m o2o_core.benchmarks.inference_micro [--repeats 5]

On the bench scene of ``o2o bench`` (paper preset: 10 000 scene points, the 1000-point mug,
1000 FPS seeds), it prints one JSON object with median times (ms) of:

- ``knn_scalar_ms`` / ``knn_vector_ms``: the native exact 3-NN of the 1M kernel points
  (kernel_knn.py), scalar search vs 16 kernel points per AVX-512 step; ``knn_same``
  says whether both returned the same rows bit for bit.  Absent without the C kernels.
- ``encode_<dtype>_plain_ms`` / ``encode_<dtype>_inference_form_ms``: Enc_object on 8
  yaws of the mug plus Enc_scene on the scene (BN-folded random network), with the set
  abstractions in their plain and their inference form (pointnet2.py), fp32 and bf16
  autocast; ``encode_max_abs_diff_<dtype>`` compares the two forms' features.

Medians over ``--repeats`` runs after one warm-up; the plain and fast forms alternate, so
a drift of the shared machine hits both.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch


def _median_ms(fn, repeats: int) -> float:
    fn()
    runs = []
    for _ in range(repeats):
        tick = time.perf_counter()
        fn()
        runs.append(1e3 * (time.perf_counter() - tick))
    return round(statistics.median(runs), 1)


def knn_figures(scene: torch.Tensor, obj: torch.Tensor, repeats: int) -> dict:
    """Scalar vs vector native 3-NN of every kernel point (centred frame); {} without the C kernels."""
    from o2o_core import native
    from o2o_core.geometry.boxes import box_center_and_size
    from o2o_core.inference.kernel_knn import KernelNN, median_cut_groups, vector_lanes
    from o2o_core.ops import farthest_point_sample
    from o2o_core.tasks import get_task

    lib = native.load()
    if lib is None:
        return {}
    centred = scene - box_center_and_size(scene.unsqueeze(0))[0][0]
    centre, size = (v[0] for v in box_center_and_size(obj.unsqueeze(0)))
    base = obj - centre + get_task("placement").start_offset(size)       # kernel points at a seed
    seeds = centred[farthest_point_sample(centred.unsqueeze(0), 1000)[0]]
    order, starts = median_cut_groups(base.numpy())
    base = base[torch.from_numpy(order)]
    search = KernelNN(centred, 3, lib)
    out = {"knn_vector_lanes": vector_lanes(lib), "kernel_points": int(seeds.shape[0] * base.shape[0])}
    scalar = search.query(base, starts, seeds, vector=False)
    vector = search.query(base, starts, seeds, vector=True)
    out["knn_same"] = bool(torch.equal(scalar[0], vector[0]) and torch.equal(scalar[1], vector[1]))
    times = {False: [], True: []}
    for _ in range(repeats):
        for vec in (False, True):
            times[vec].append(_median_ms(lambda vec=vec: search.query(base, starts, seeds, vector=vec), 1))
    out["knn_scalar_ms"], out["knn_vector_ms"] = statistics.median(times[False]), statistics.median(times[True])
    return out


def encoder_figures(scene: torch.Tensor, obj: torch.Tensor, repeats: int) -> dict:
    """Plain vs inference-form set abstractions, 8 yaws of the object + the scene, fp32 and bf16."""
    from o2o_core.benchmarks.random_model import randomised_model
    from o2o_core.inference.folding import fold_model_batchnorm
    from o2o_core.inference.yaw import rotate_about_z, yaw_grid
    from o2o_core.models.pointnet2 import use_inference_form
    from o2o_core.presets import PRESETS

    model = fold_model_batchnorm(randomised_model("ours", PRESETS["paper"], "placement", seed=0))
    objects = rotate_about_z(obj, torch.from_numpy(yaw_grid(8)))
    out = {}
    for dtype in ("fp32", "bf16"):
        def run(form: bool, dtype: str = dtype):
            use_inference_form(model, form)
            with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=dtype == "bf16"):
                feats, glob = model.encode_object(objects)
                return feats.float(), glob.float(), model.encode_scene(scene.unsqueeze(0), None).float()

        diff = max(float((a - b).abs().max()) for a, b in zip(run(False), run(True)))
        times = {False: [], True: []}
        for _ in range(repeats):
            for form in (False, True):
                times[form].append(_median_ms(lambda form=form: run(form), 1))
        out[f"encode_{dtype}_plain_ms"] = statistics.median(times[False])
        out[f"encode_{dtype}_inference_form_ms"] = statistics.median(times[True])
        out[f"encode_max_abs_diff_{dtype}"] = diff
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per figure (default 5)")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    from o2o_core.benchmarks.scene import mug_cloud, table_scan

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        scene = torch.from_numpy(table_scan(10000, items=4, seed=0, dense=400000)[0]).float()
        obj = torch.from_numpy(mug_cloud(1000, seed=0)).float()
        result = {"threads": 1, "repeats": args.repeats, **knn_figures(scene, obj, args.repeats),
                  **encoder_figures(scene, obj, args.repeats)}
    finally:
        torch.set_num_threads(before)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
