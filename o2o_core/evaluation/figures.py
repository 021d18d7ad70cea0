"""Figures like the paper's Fig. 5 (heatmaps) and Fig. 6 (sensitivity to object size and yaw).

Every panel shows points as the scanning camera saw them: cambase has the camera at the
origin looking along +x with z up, so a point projects to ``(u, v) = (-y / x, z / x)``;
points are drawn far to near.  Heatmaps are the model's whole-scene prediction
(``model.heatmap``: FPS seeds, eq.-1 interpolation), set to 0 where the task is not
applicable, in the ``inferno`` colour map (dark 0, bright 1).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from o2o_core.tasks import place_object


def camera_view(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Image coordinates of cambase points [n, 3] -> (u [n'], v [n'], order) far to near.

    ``order`` indexes the rows of ``xyz`` that are in front of the camera (x > 0),
    sorted by decreasing depth; u and v follow that order.
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    front = np.flatnonzero(xyz[:, 0] > 1e-6)
    order = front[np.argsort(-xyz[front, 0], kind="stable")]
    depth = xyz[order, 0]
    return -xyz[order, 1] / depth, xyz[order, 2] / depth, order


@torch.no_grad()
def predict_heatmap(model: torch.nn.Module, scene_xyz: np.ndarray, scene_normals: np.ndarray,
                    object_xyz: np.ndarray, applicable: np.ndarray | None = None,
                    device: str | torch.device = "cpu", seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Whole-scene affordance of one scan.

    The scan [n, 3] is subsampled (seeded) to the model's scene size when larger, the
    object [m, 3] to its object size.

    Returns:
        (rows [n'] of the scan that were scored, heat [n'] in [0, 1]; 0 where not applicable).
    """
    config = getattr(model, "config", {}) or {}
    preset = config.get("preset", {}) if isinstance(config.get("preset"), dict) else {}
    rng = np.random.default_rng(seed)
    n_scene, n_object = preset.get("n_scene"), preset.get("n_object")
    rows = np.arange(len(scene_xyz))
    if n_scene and len(rows) > n_scene:
        rows = np.sort(rng.choice(len(rows), size=n_scene, replace=False))
    obj_rows = np.arange(len(object_xyz))
    if n_object and len(obj_rows) > n_object:
        obj_rows = rng.choice(len(obj_rows), size=n_object, replace=False)
    device = torch.device(device)
    tensor = lambda a: torch.as_tensor(np.asarray(a, np.float32)).unsqueeze(0).to(device)
    was_training = model.training
    model.eval()
    try:
        probs, _, _ = model.heatmap(tensor(scene_xyz[rows]), tensor(scene_normals[rows]), tensor(object_xyz[obj_rows]))
    finally:
        model.train(was_training)
    heat = probs[0].float().cpu().numpy()
    if applicable is not None:
        heat = np.where(np.asarray(applicable, bool)[rows], heat, 0.0)
    return rows, heat


def _scatter(ax, xyz, colors, size=2.0):
    u, v, order = camera_view(xyz)
    colors = np.asarray(colors)
    ax.scatter(u, v, c=colors[order] if colors.ndim > 1 else colors, s=size, linewidths=0)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def _scene_with_object(ax, task, scene_xyz, object_xyz, point, title):
    placed = place_object(task, np.asarray(object_xyz, np.float32), np.asarray(point, np.float32))
    both = np.concatenate([scene_xyz, placed])
    colors = np.concatenate([np.tile([0.6, 0.6, 0.6], (len(scene_xyz), 1)), np.tile([0.85, 0.1, 0.1], (len(placed), 1))])
    _scatter(ax, both, colors)
    ax.set_title(title, fontsize=8)


def _heat(ax, xyz, heat, title):
    from matplotlib import colormaps

    _scatter(ax, xyz, colormaps["inferno"](np.clip(heat, 0, 1))[:, :3])
    ax.set_title(title, fontsize=8)


def heatmap_figure(path: str | Path, model, task: str, examples: list[dict], device="cpu",
                   title: str = "") -> Path:
    """Fig. 5-style picture: per example, scene + acting object (red, at the trial's point) | heatmap.

    Args:
        examples: reader sample dicts (scene_xyz, scene_normals, applicable, object_xyz,
            point, scene_category, object_category, label).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not examples:
        raise ValueError("heatmap_figure needs at least one example")
    fig, axes = plt.subplots(len(examples), 2, figsize=(6.4, 3.0 * len(examples)), squeeze=False)
    for row, sample in enumerate(examples):
        rows, heat = predict_heatmap(model, sample["scene_xyz"], sample["scene_normals"], sample["object_xyz"],
                                     sample["applicable"], device, seed=row)
        name = f"{sample['object_category']} -> {sample['scene_category']}"
        _scene_with_object(axes[row, 0], task, sample["scene_xyz"], sample["object_xyz"], sample["point"],
                           f"{name} (trial: {'success' if sample['label'] > 0.5 else 'failure'})")
        _heat(axes[row, 1], sample["scene_xyz"][rows], heat, f"predicted {task} affordance (max {heat.max():.2f})")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def transformed_object(object_xyz: np.ndarray, scale: float = 1.0, yaw_deg: float = 0.0) -> np.ndarray:
    """The acting cloud [m, 3] scaled about and rotated (about z) around its box centre."""
    obj = np.asarray(object_xyz, np.float32)
    center = (obj.max(0) + obj.min(0)) / 2
    c, s = np.cos(np.deg2rad(yaw_deg)), np.sin(np.deg2rad(yaw_deg))
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], np.float32)
    return ((obj - center) @ rot.T * scale).astype(np.float32)


def sensitivity_figure(path: str | Path, model, task: str, sample: dict, device="cpu",
                       scales=(0.6, 1.0, 1.5), yaws_deg=(0.0, 45.0, 90.0)) -> Path:
    """Fig. 6-style picture: one scene, the acting object scaled (top row) and rotated (bottom row)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    variants = [("scale", s, transformed_object(sample["object_xyz"], scale=s)) for s in scales]
    variants += [("yaw", y, transformed_object(sample["object_xyz"], yaw_deg=y)) for y in yaws_deg]
    cols = max(len(scales), len(yaws_deg))
    fig, axes = plt.subplots(2, cols, figsize=(3.2 * cols, 6.0), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for k, (kind, value, obj) in enumerate(variants):
        ax = axes[0 if kind == "scale" else 1, k if kind == "scale" else k - len(scales)]
        ax.axis("on")
        rows, heat = predict_heatmap(model, sample["scene_xyz"], sample["scene_normals"], obj,
                                     sample["applicable"], device, seed=0)
        label = f"object x{value:g}" if kind == "scale" else f"object yaw {value:g} deg"
        _heat(ax, sample["scene_xyz"][rows], heat, f"{label} (mean {heat.mean():.3f})")
    fig.suptitle(f"{task}: {sample['object_category']} on {sample['scene_category']}", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def pick_examples(dataset, count: int, seed: int = 0, positives_first: bool = True) -> list[int]:
    """Trial indices on ``count`` distinct scans, preferring successful trials (seeded)."""
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(dataset))
    labels = np.asarray(dataset.labels)
    if positives_first:
        order = np.concatenate([order[labels[order] == 1], order[labels[order] == 0]])
    keys = list(zip(np.asarray(dataset.shard_index), np.asarray(dataset.scan_index))) \
        if hasattr(dataset, "scan_index") else [(0, int(i)) for i in range(len(dataset))]
    chosen, seen = [], set()
    for i in order:
        key = (int(keys[i][0]), int(keys[i][1]))
        if key not in seen:
            seen.add(key)
            chosen.append(int(i))
        if len(chosen) == count:
            break
    return chosen
