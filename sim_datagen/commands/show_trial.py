"""``o2o show-trial SHARD INDEX --out F.png``: a picture of one stored trial, to audit its label."""

from __future__ import annotations

import numpy as np

from o2o_core.geometry.rotations import quat_wxyz_to_matrix


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "show-trial", help="picture of one trial of a shard (scan masks, point, acting object, label)",
        description="Draw trial INDEX of SHARD: the scan coloured by applicable/possible, the interaction "
                    "point, the acting object at its start (and final) pose, and the label.")
    p.add_argument("shard", help="a shard-*.h5 file")
    p.add_argument("index", type=int, help="trial index within the shard")
    p.add_argument("--out", required=True, help="output PNG")
    p.add_argument("--zoom", type=float, default=0.5, help="half-width (m) of the close-up view (default 0.5)")
    p.set_defaults(func=run)


def _pose44(pose: dict) -> np.ndarray:
    mat = np.eye(4)
    mat[:3, :3] = quat_wxyz_to_matrix(pose["q"], normalize=True)
    mat[:3, 3] = pose["p"]
    return mat


def acting_clouds(task: str, sample: dict, meta: dict, cambase2world: np.ndarray):
    """(start cloud [m,3], final cloud [m,3] or None) of the acting object, cambase.

    Start: the stored box-centred cloud moved to p + r_T(O).  Final: the start cloud moved by
    the rigid motion final_pose · start_pose⁻¹ recorded by the environment (world poses).
    """
    from o2o_core.tasks import place_object

    start = place_object(task, sample["object_xyz"], sample["point"])
    if "start_pose" not in meta or "final_pose" not in meta:
        return start, None
    motion = _pose44(meta["final_pose"]) @ np.linalg.inv(_pose44(meta["start_pose"]))
    to_cambase = np.linalg.inv(cambase2world) @ motion @ cambase2world
    return start, (start @ to_cambase[:3, :3].T + to_cambase[:3, 3]).astype(np.float32)


def draw_trial(sample: dict, meta: dict, scan_meta: dict, task: str, out: str, zoom: float = 0.5) -> None:
    """Write a two-panel PNG (whole scan, close-up) of one trial sample (TrialDataset item)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xyz, app, pos = sample["scene_xyz"], sample["applicable"], sample["possible"]
    c2w = np.asarray(scan_meta.get("cambase2world", np.eye(4)))
    start, final = acting_clouds(task, sample, meta, c2w)
    scene_motion = None
    if "scene_start_pose" in meta and "scene_final_pose" in meta:
        ends = np.array([meta["scene_start_pose"]["p"], meta["scene_final_pose"]["p"]], float)
        scene_motion = ends @ np.linalg.inv(c2w)[:3, :3].T + np.linalg.inv(c2w)[:3, 3]
    colours = np.where(pos[:, None], [0.2, 0.7, 0.3], np.where(app[:, None], [0.45, 0.65, 0.95], [0.7, 0.7, 0.7]))
    fig = plt.figure(figsize=(13, 6.5))
    point = sample["point"]
    for k, (title, lim) in enumerate((("whole scan", None), (f"close-up ±{zoom:.2f} m", zoom))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        keep = np.ones(len(xyz), bool) if lim is None else (np.abs(xyz - point) < lim).all(1)
        ax.scatter(*xyz[keep].T, c=colours[keep], s=1.5 if lim is None else 4, depthshade=False)
        ax.scatter(*start.T, c="orange", s=2 if lim is None else 5, alpha=0.35, label="acting object, start")
        if final is not None:
            ax.scatter(*final.T, c="purple", s=2 if lim is None else 5, alpha=0.8, label="acting object, final")
        ax.scatter(*point, c="red", s=80, marker="*", label="interaction point")
        if scene_motion is not None:      # pushing/stacking: where the scene object went
            ax.quiver(*scene_motion[0], *(scene_motion[1] - scene_motion[0]), color="black",
                      arrow_length_ratio=0.2, linewidth=2, label="scene object motion")
        if lim is not None:
            centre = np.concatenate([xyz[keep], start]).mean(0) if keep.any() else point
            for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
                setter(c - lim, c + lim)
        else:
            lo, hi = xyz.min(0), xyz.max(0)
            half = (hi - lo).max() / 2
            for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), (lo + hi) / 2):
                setter(c - half, c + half)
        ax.view_init(elev=25, azim=200)      # looking roughly along cambase +x, like the camera
        ax.set_xlabel("x (cambase, m)"), ax.set_ylabel("y"), ax.set_zlabel("z")
        ax.set_title(title)
        if k == 0:
            ax.legend(loc="upper left", fontsize=8, markerscale=3)
    verdict = "SUCCESS" if sample["label"] else "FAILURE"
    fig.suptitle(f"{task}: {verdict} ({meta.get('reason', '?')}) — scene {sample['scene_category']}, "
                 f"object {sample['object_category']} (yaw {meta.get('yaw', 0):.2f}, scale {meta.get('scale', 1):.2f})\n"
                 "scan: green possible, blue applicable only, grey not applicable", fontsize=11)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


def run(args) -> int:
    from pathlib import Path

    from o2o_core.data import TrialDataset

    shard = Path(args.shard)
    if not shard.is_file():
        raise FileNotFoundError(f"shard {shard} does not exist")
    ds = TrialDataset(shard)
    if not 0 <= args.index < len(ds):
        raise ValueError(f"trial index {args.index} out of range: {shard.name} has {len(ds)} trials")
    if args.zoom <= 0:
        raise ValueError(f"--zoom must be > 0, got {args.zoom}")
    sample = ds[args.index]
    scan = ds.read_scan(*sample["scan_key"])
    draw_trial(sample, ds.trial_meta(args.index), scan["meta"], ds.task, args.out, args.zoom)
    print(f"wrote {args.out}: trial {args.index} of {shard.name}, label {int(sample['label'])}")
    return 0
