"""Figures like the paper's Fig. 5 (heatmaps) and Fig. 6 (sensitivity to object size and yaw).

Heatmap panels are shaded 3D views from the scanning camera (``o2o_core.io.splat``: cambase
has the camera at the origin looking along +x with z up; depth-buffered splats, Lambert
light from the camera and from above, outlined depth jumps), coloured in the ``plasma``
map on a fixed 0-1 scale (one colour bar per figure), grey where the task is not
applicable, with the best 3 points (NMS, 5 cm apart) numbered; a flat top view of the
same heatmap is the second panel.  Heatmaps are the model's whole-scene prediction
(``model.heatmap``: FPS seeds, eq.-1 interpolation), 0 where the task is not applicable.
:func:`camera_view` (the plain camera projection) stays for callers that want it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from o2o_core.geometry.boxes import box_center_and_size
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


#: Pixel size of one rendered 3D panel.
PANEL_PX = (480, 360)
#: Suggestions marked per heatmap (NMS over the scored points, 5 cm apart).
TOP_MARKS, MARK_DISTANCE = 3, 0.05
SCENE_GREY, OBJECT_RED = (0.72, 0.72, 0.70), (0.85, 0.12, 0.10)


def _render(ax, xyz, colors, normals, camera, marks=None):
    """Draw the shaded 3D view of ``xyz`` [n, 3] (colours [n, 3]) from ``camera`` into ``ax``."""
    from o2o_core.io.heatmap_image import _mark
    from o2o_core.io.splat import render_splats

    img = render_splats(xyz, colors, camera, normals=normals)
    ax.imshow(img.rgb, interpolation="nearest")
    if marks is not None and len(marks):
        u, v, depth = camera.project(marks)
        shown = np.isfinite(u) & (depth > 0)
        _mark(ax, np.where(shown, u, np.nan), np.where(shown, v, np.nan), scale=0.6)
    ax.set_xlim(-0.5, camera.width - 0.5)
    ax.set_ylim(camera.height - 0.5, -0.5)
    ax.set_xticks([])
    ax.set_yticks([])


def _scene_with_object(ax, task, scene_xyz, scene_normals, object_xyz, point, title):
    """Scene (grey) + the acting object (red) at its start pose for ``point`` -> the camera used."""
    from o2o_core.io.splat import scan_camera

    placed = place_object(task, np.asarray(object_xyz, np.float32), np.asarray(point, np.float32))
    both = np.concatenate([scene_xyz, placed])
    colors = np.concatenate([np.tile(SCENE_GREY, (len(scene_xyz), 1)), np.tile(OBJECT_RED, (len(placed), 1))])
    normals = np.concatenate([scene_normals, _object_normals(placed)])
    camera = scan_camera(both, *PANEL_PX)
    _render(ax, both, colors, normals, camera)
    ax.set_title(title, fontsize=8)
    return camera


def spread_heat(scene_xyz: np.ndarray, rows: np.ndarray, heat: np.ndarray) -> np.ndarray:
    """[n] the heat of the scored ``rows`` given to every scan point (its nearest scored point)."""
    from scipy.spatial import cKDTree

    _, nearest = cKDTree(np.asarray(scene_xyz)[rows]).query(np.asarray(scene_xyz), k=1)
    return np.asarray(heat)[nearest]


def _object_normals(xyz):
    """Outward normals of a complete object cloud: PCA normals turned away from its box centre."""
    from o2o_core.inference.normals import estimate_normals

    normals = estimate_normals(xyz, sensor_origin=None)
    centre, _ = box_center_and_size(xyz)
    inward = (normals * (xyz - centre)).sum(axis=1) < 0
    normals[inward] *= -1.0
    return normals


def top_marks(xyz: np.ndarray, heat: np.ndarray, count: int = TOP_MARKS,
              min_distance: float = MARK_DISTANCE) -> np.ndarray:
    """[<= count, 3] best-scoring points of a heatmap, at least ``min_distance`` m apart (NMS)."""
    from o2o_core.inference.poses import non_max_suppression

    picks = non_max_suppression(np.asarray(xyz), np.asarray(heat), count, min_distance, min_score=1e-6)
    return np.asarray(xyz, np.float32)[picks].reshape(-1, 3)


def _heat(ax, xyz, normals, heat, title, applicable=None, camera=None):
    """Shaded heatmap panel (plasma, 0-1; grey where not applicable) with the top points marked.

    ``camera``: default the scan's camera fitted to ``xyz``.
    """
    from matplotlib import colormaps

    from o2o_core.io.heatmap_image import COLORMAP, NOT_APPLICABLE_RGB
    from o2o_core.io.splat import scan_camera

    colors = colormaps[COLORMAP](np.clip(heat, 0, 1))[:, :3]
    if applicable is not None:
        colors = np.where(np.asarray(applicable, bool)[:, None], colors, np.asarray(NOT_APPLICABLE_RGB))
    camera = camera if camera is not None else scan_camera(xyz, *PANEL_PX)
    _render(ax, xyz, colors, normals, camera, marks=top_marks(xyz, heat))
    ax.set_title(title, fontsize=8)


def _top_view(ax, xyz, heat, applicable=None):
    """Flat top view (x, y) of the heatmap, z up: the second view of the same prediction."""
    from o2o_core.io.heatmap_image import COLORMAP, NOT_APPLICABLE_RGB, _mark

    usable = np.ones(len(xyz), bool) if applicable is None else np.asarray(applicable, bool)
    order = np.argsort(heat, kind="stable")
    grey, order = order[~usable[order]], order[usable[order]]
    ax.scatter(xyz[grey, 0], xyz[grey, 1], color=NOT_APPLICABLE_RGB, s=1, linewidths=0)
    ax.scatter(xyz[order, 0], xyz[order, 1], c=heat[order], cmap=COLORMAP, vmin=0, vmax=1, s=1.5, linewidths=0)
    marks = top_marks(xyz, heat)
    _mark(ax, marks[:, 0], marks[:, 1], scale=0.5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("top view (x, y)", fontsize=8)
    ax.tick_params(labelsize=6)


def _colorbar(fig, axes):
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    from o2o_core.io.heatmap_image import COLORMAP

    fig.colorbar(ScalarMappable(Normalize(0.0, 1.0), colormaps[COLORMAP]), ax=axes, shrink=0.6,
                 label="predicted affordance", pad=0.02)


def heatmap_figure(path: str | Path, model, task: str, examples: list[dict], device="cpu",
                   title: str = "") -> Path:
    """Fig. 5-style picture; per example: scene + acting object (red, at the trial's point) |
    shaded heatmap from the scan's camera, best 3 points numbered | top view; one colour bar.

    Args:
        examples: reader sample dicts (scene_xyz, scene_normals, applicable, object_xyz,
            point, scene_category, object_category, label).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not examples:
        raise ValueError("heatmap_figure needs at least one example")
    fig, axes = plt.subplots(len(examples), 3, figsize=(11.0, 2.9 * len(examples)), squeeze=False,
                             gridspec_kw={"width_ratios": [1.0, 1.0, 0.75]}, layout="constrained")
    for row, sample in enumerate(examples):
        xyz, normals = sample["scene_xyz"], sample["scene_normals"]
        rows, heat = predict_heatmap(model, xyz, normals, sample["object_xyz"], sample["applicable"], device, seed=row)
        applicable = np.asarray(sample["applicable"], bool)
        name = f"{sample['object_category']} -> {sample['scene_category']}"
        camera = _scene_with_object(axes[row, 0], task, xyz, normals, sample["object_xyz"], sample["point"],
                                    f"{name} (trial: {'success' if sample['label'] > 0.5 else 'failure'})")
        dense = np.where(applicable, spread_heat(xyz, rows, heat), 0.0)   # every scan point: a dense picture
        _heat(axes[row, 1], xyz, normals, dense, f"predicted {task} affordance (max {heat.max():.2f})",
              applicable, camera=camera)
        _top_view(axes[row, 2], xyz, dense, applicable)
    _colorbar(fig, axes[:, 1:].ravel().tolist())
    if title:
        fig.suptitle(title, fontsize=10)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def transformed_object(object_xyz: np.ndarray, scale: float = 1.0, yaw_deg: float = 0.0) -> np.ndarray:
    """The acting cloud [m, 3] scaled about and rotated (about z) around its box centre."""
    obj = np.asarray(object_xyz, np.float32)
    center, _ = box_center_and_size(obj)
    c, s = np.cos(np.deg2rad(yaw_deg)), np.sin(np.deg2rad(yaw_deg))
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], np.float32)
    return ((obj - center) @ rot.T * scale).astype(np.float32)


def sensitivity_figure(path: str | Path, model, task: str, sample: dict, device="cpu",
                       scales=(0.6, 1.0, 1.5), yaws_deg=(0.0, 45.0, 90.0)) -> Path:
    """Fig. 6-style picture: one scene, the acting object scaled (top row) and rotated (bottom row),
    each a shaded heatmap from the scan's camera with its best 3 points numbered."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    variants = [("scale", s, transformed_object(sample["object_xyz"], scale=s)) for s in scales]
    variants += [("yaw", y, transformed_object(sample["object_xyz"], yaw_deg=y)) for y in yaws_deg]
    cols = max(len(scales), len(yaws_deg))
    fig, axes = plt.subplots(2, cols, figsize=(3.4 * cols, 5.6), squeeze=False, layout="constrained")
    for ax in axes.ravel():
        ax.axis("off")
    for k, (kind, value, obj) in enumerate(variants):
        ax = axes[0 if kind == "scale" else 1, k if kind == "scale" else k - len(scales)]
        ax.axis("on")
        rows, heat = predict_heatmap(model, sample["scene_xyz"], sample["scene_normals"], obj,
                                     sample["applicable"], device, seed=0)
        label = f"object x{value:g}" if kind == "scale" else f"object yaw {value:g} deg"
        applicable = np.asarray(sample["applicable"], bool)
        dense = np.where(applicable, spread_heat(sample["scene_xyz"], rows, heat), 0.0)
        _heat(ax, sample["scene_xyz"], sample["scene_normals"], dense, f"{label} (mean {heat.mean():.3f})",
              applicable)
    fig.suptitle(f"{task}: {sample['object_category']} on {sample['scene_category']}", fontsize=10)
    _colorbar(fig, [ax for ax in axes.ravel() if ax.axison])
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
