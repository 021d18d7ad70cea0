"""``o2o predict``: offline affordance prediction from PLY files, no ROS.

The PNG (o2o_core.io.heatmap_image) shows the heatmap as a shaded 3D view from the scan's
camera with a colour bar and the suggestions numbered, plus a top and a side projection.

Reads the scene scan (PLY, cambase-like frame: z up, metres) and the acting object - its
complete cloud (a PLY without faces) or a mesh file (.obj .stl .glb .gltf .off, or a PLY
with faces), whose surface is sampled as the node's ``object_mesh`` parameter does
(o2o_core.io.mesh: area-weighted, seeded, the model's object size) - writes the heatmap as
a coloured PLY (with an ``affordance`` field) and a PNG picture, and prints the best pose
suggestions.
"""

from __future__ import annotations


def register(subparsers) -> None:
    from o2o_core.tasks import START_CLEARANCE

    p = subparsers.add_parser(
        "predict", help="affordance heatmap + pose suggestions for PLY clouds",
        description="Predict where the acting object succeeds at the task on the scene: writes a coloured "
                    "heatmap PLY and a PNG, prints the top suggested start poses.")
    p.add_argument("--task", required=True, help="placement | fitting | pushing | stacking")
    p.add_argument("--scene", required=True, help="scene scan PLY (z up; normals used when present)")
    p.add_argument("--object", required=True,
                   help="acting object: its complete cloud (PLY) or a mesh file (.obj .stl .glb .gltf .off, "
                        "or a PLY with faces; its surface is sampled), held as it will be used (z up)")
    p.add_argument("--object-scale", type=float, default=1.0, metavar="S",
                   help="mesh only: scale of its vertices (0.001 for millimetres; default 1)")
    p.add_argument("--object-frame", type=float, nargs=6, default=[0.0] * 6,
                   metavar=("X", "Y", "Z", "ROLL", "PITCH", "YAW"),
                   help="mesh only: its pose in the object frame, m and rad (a vertex v becomes R (S v) + t)")
    p.add_argument("--object-points", type=int, default=None, metavar="M",
                   help="mesh only: surface points to sample (default: the model's object size)")
    p.add_argument("--weights", default=None,
                   help="checkpoint (.safetensors/.json/stem); default: the shipped o2o_core/weights/<task>")
    p.add_argument("--out", default="heat.png", help="PNG picture; the PLY goes next to it (default heat.png)")
    p.add_argument("--view-from", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"),
                   help="viewpoint of the PNG's 3D view (default: the scan's camera at the origin; "
                        "above the scene when the origin lies inside it)")
    p.add_argument("--top-k", type=int, default=5, metavar="K", help="pose suggestions to print (default 5)")
    p.add_argument("--min-distance", type=float, default=0.05, help="NMS distance between suggestions, metres")
    p.add_argument("--yaw-samples", type=int, default=1, metavar="Y", help="yaws of the object to search")
    p.add_argument("--num-seeds", type=int, default=None, help="FPS seeds (default: the preset's)")
    p.add_argument("--min-score", type=float, default=0.0, metavar="P",
                   help="drop suggestions scoring below P (the node's min_score; default 0)")
    p.add_argument("--smoothing", type=float, default=0.0, metavar="R",
                   help="rank seeds by the mean heatmap within R metres (the node's suggestion_smoothing; "
                        "0 = off, the default); printed scores stay each point's own")
    p.add_argument("--start-clearance", type=float, default=START_CLEARANCE, metavar="C",
                   help="skip a start pose whose object box, shrunk by C metres, holds scan points "
                        f"(the node's start_clearance; default {START_CLEARANCE})")
    p.add_argument("--no-start-check", action="store_true",
                   help="do not skip start poses that collide (the node's start_collision_check false)")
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
    if not 0.0 <= args.min_score <= 1.0:
        raise ValueError(f"--min-score must be within [0, 1], got {args.min_score}")
    if args.smoothing < 0 or args.start_clearance < 0:
        raise ValueError("--smoothing and --start-clearance are distances in metres, >= 0")
    scene = read_ply(args.scene)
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
    obj_xyz, obj_what = _acting_object(args, pred)
    res = pred.predict(scene.xyz, obj_xyz, num_seeds=args.num_seeds, scene_normals=scene.normals,
                       yaw_samples=args.yaw_samples)
    stats: dict = {}
    poses = pred.suggest_poses(res, scene.xyz, obj_xyz, top_k=args.top_k, min_distance=args.min_distance,
                               min_score=args.min_score, smoothing=args.smoothing, stats=stats,
                               start_clearance=None if args.no_start_check else args.start_clearance)
    png = Path(args.out)
    if png.suffix.lower() != ".png":
        png = png.with_suffix(".png")
    ply = write_ply(png.with_suffix(".ply"), scene.xyz, normals=scene.normals, colors=heat_colors(res.heatmap),
                    fields={"affordance": res.heatmap})
    marks = np.array([p.contact_point for p in poses]).reshape(-1, 3)
    render_heatmap_png(png, scene.xyz, res.heatmap, marks=marks, normals=scene.normals, eye=args.view_from,
                       applicable=res.applicable, boxes=[_start_box(poses[0], obj_xyz)] if poses else None,
                       title=f"{task}: {Path(args.scene).name} / {Path(args.object).name} (model {pred.model_id}, "
                             f"top {len(poses)} numbered; green: the object's box at #1)")
    print(f"task {task}, model {pred.model_id}, device {pred.device}, {pred.dtype}, {len(scene.xyz)} scene points, "
          f"{obj_what}, {res.inference_ms:.0f} ms")
    print(f"wrote {ply} and {png}")
    if not args.no_start_check:
        print(f"start-collision check: {stats.get('start_collisions', 0)} candidate(s) skipped "
              f"(clearance {args.start_clearance} m)")
    print("rank  score   contact_point (x y z)          start_position (x y z)         yaw_deg")
    for rank, p in enumerate(poses, 1):
        c, s = p.contact_point, p.position
        print(f"{rank:>4}  {p.score:.3f}  {c[0]:+.3f} {c[1]:+.3f} {c[2]:+.3f}   "
              f"{s[0]:+.3f} {s[1]:+.3f} {s[2]:+.3f}   {np.degrees(p.yaw):7.1f}")
    if not poses:
        print("no suggestion: no applicable seed point passed the filters")
    return 0


def _acting_object(args, pred):
    """The acting object's points [m, 3] f32 and a few words on where they come from."""
    from pathlib import Path

    from o2o_core.io import MESH_SUFFIXES, MeshSurface, ply_face_count, read_ply

    path = Path(args.object)
    is_ply = path.suffix.lower() == ".ply"
    if is_ply and ply_face_count(path) == 0:
        if args.object_scale != 1.0 or any(args.object_frame) or args.object_points is not None:
            raise ValueError(f"{path} is a point cloud (no faces); --object-scale/--object-frame/"
                             "--object-points apply to meshes only")
        xyz = read_ply(path).xyz
        return xyz, f"{len(xyz)} object points"
    if not is_ply and path.suffix.lower() not in MESH_SUFFIXES:
        raise ValueError(f"--object {path}: expected a PLY cloud or a mesh ({', '.join(MESH_SUFFIXES)})")
    count = args.object_points if args.object_points is not None else int(pred.model.preset.n_object)
    if count < 8:
        raise ValueError(f"--object-points must be at least 8, got {count}")
    xyz = MeshSurface(path, args.object_scale, args.object_frame).cloud(count)
    return xyz, f"{count} object points sampled on the mesh"


def _start_box(pose, object_xyz):
    """(centre [3], size [3]) of the acting object's box at a suggestion's start pose (cambase)."""
    import numpy as np
    import torch

    from o2o_core.geometry.boxes import box_center_and_size
    from o2o_core.inference.yaw import rotate_about_z

    turned = rotate_about_z(torch.as_tensor(np.asarray(object_xyz, np.float32)),
                            torch.tensor([float(pose.yaw)]))[0].numpy()
    return np.asarray(pose.position, np.float64), box_center_and_size(turned)[1]
