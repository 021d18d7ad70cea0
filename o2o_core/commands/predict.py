"""``o2o predict``: offline affordance prediction from PLY files, no ROS.

Reads the scene scan and the acting object's complete cloud (cambase-like frame: z up,
metres), writes the heatmap as a coloured PLY (with an ``affordance`` field) and a PNG
picture, and prints the best pose suggestions.
"""

from __future__ import annotations


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "predict", help="affordance heatmap + pose suggestions for PLY clouds",
        description="Predict where the acting object succeeds at the task on the scene: writes a coloured "
                    "heatmap PLY and a PNG, prints the top suggested start poses.")
    p.add_argument("--task", required=True, help="placement | fitting | pushing | stacking")
    p.add_argument("--scene", required=True, help="scene scan PLY (z up; normals used when present)")
    p.add_argument("--object", required=True, help="acting object's complete cloud PLY (z up)")
    p.add_argument("--weights", default=None,
                   help="checkpoint (.safetensors/.json/stem); default: the shipped o2o_core/weights/<task>")
    p.add_argument("--out", default="heat.png", help="PNG picture; the PLY goes next to it (default heat.png)")
    p.add_argument("--top-k", type=int, default=5, metavar="K", help="pose suggestions to print (default 5)")
    p.add_argument("--min-distance", type=float, default=0.05, help="NMS distance between suggestions, metres")
    p.add_argument("--yaw-samples", type=int, default=1, metavar="Y", help="yaws of the object to search")
    p.add_argument("--num-seeds", type=int, default=None, help="FPS seeds (default: the preset's)")
    p.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"))
    p.add_argument("--bf16", action="store_true",
                   help="bf16 kernel MLP (faster on AMX CPUs / GPUs); on a CPU without native bf16 "
                        "it runs fp32 with a warning")
    p.set_defaults(func=_run)


def _run(args) -> int:
    import sys
    import warnings
    from pathlib import Path

    import numpy as np

    from o2o_core.inference import Predictor
    from o2o_core.io import heat_colors, read_ply, render_heatmap_png, write_ply
    from o2o_core.tasks import get_task

    task = get_task(args.task).name
    scene = read_ply(args.scene)
    obj = read_ply(args.object)
    dtype = "bf16" if args.bf16 else "fp32"
    with warnings.catch_warnings():  # a bf16 fallback is reported below, as one line
        warnings.simplefilter("ignore", RuntimeWarning)
        if args.weights:
            pred = Predictor.from_checkpoint(args.weights, device=args.device, dtype=dtype)
        else:
            pred = Predictor.default(task, device=args.device, dtype=dtype)
    if pred.dtype_warning:
        print(f"o2o predict: warning: {pred.dtype_warning}", file=sys.stderr)
    if pred.task != task:
        raise ValueError(f"the weights were trained for task {pred.task!r}, not {task!r}")
    res = pred.predict(scene.xyz, obj.xyz, num_seeds=args.num_seeds, scene_normals=scene.normals,
                       yaw_samples=args.yaw_samples)
    poses = pred.suggest_poses(res, scene.xyz, obj.xyz, top_k=args.top_k, min_distance=args.min_distance)
    png = Path(args.out)
    if png.suffix.lower() != ".png":
        png = png.with_suffix(".png")
    ply = write_ply(png.with_suffix(".ply"), scene.xyz, normals=scene.normals, colors=heat_colors(res.heatmap),
                    fields={"affordance": res.heatmap})
    marks = np.array([p.contact_point for p in poses]).reshape(-1, 3)
    render_heatmap_png(png, scene.xyz, res.heatmap, marks=marks,
                       title=f"{task}: {Path(args.scene).name} / {Path(args.object).name} (model {pred.model_id})")
    print(f"task {task}, model {pred.model_id}, device {pred.device}, {pred.dtype}, {len(scene.xyz)} scene points, "
          f"{len(obj.xyz)} object points, {res.inference_ms:.0f} ms")
    print(f"wrote {ply} and {png}")
    print("rank  score   contact_point (x y z)          start_position (x y z)         yaw_deg")
    for rank, p in enumerate(poses, 1):
        c, s = p.contact_point, p.position
        print(f"{rank:>4}  {p.score:.3f}  {c[0]:+.3f} {c[1]:+.3f} {c[2]:+.3f}   "
              f"{s[0]:+.3f} {s[1]:+.3f} {s[2]:+.3f}   {np.degrees(p.yaw):7.1f}")
    if not poses:
        print("no suggestion: no applicable seed point passed the filters")
    return 0
