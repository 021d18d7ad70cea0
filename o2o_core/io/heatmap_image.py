"""Heatmap pictures of a scene cloud (PNG): a shaded 3D view plus two flat projections.

Left panel: the scene as its scanning camera saw it (``o2o_core.io.splat``: depth-buffered
point splats, Lambert-shaded, outlined depth jumps), points coloured by affordance in the
``inferno`` colour map on a fixed scale (0 = black, 1 = pale yellow: the colour bar's top),
the pose suggestions marked by numbered rings, best first, and optionally the acting
object's box at a start pose as a green wireframe; points where the task does
not apply (when the caller says which) are light grey, so the shapes stay readable.  Right panel: a top view (x-y)
and a side view (x-z) of the same points, z up, with the same marks.  matplotlib with the
non-interactive Agg backend draws the frame, the text and the colour bar.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

COLORMAP = "plasma"
#: Colour of the acting object's box wireframe.
BOX_COLOR = "#00ff66"
#: Colour of points where the task is not applicable.
NOT_APPLICABLE_RGB = (0.78, 0.78, 0.76)
#: Figure height / width.
ASPECT = 0.5


def heat_colors(heat: np.ndarray, colormap: str = COLORMAP) -> np.ndarray:
    """Affordance values [n] in [0, 1] -> RGB uint8 [n, 3] through ``colormap``."""
    from matplotlib import colormaps

    heat = np.clip(np.nan_to_num(np.asarray(heat, dtype=np.float64)), 0.0, 1.0)
    return (colormaps[colormap](heat)[:, :3] * 255.0 + 0.5).astype(np.uint8)


@dataclass
class HeatmapPicture:
    """What :func:`render_heatmap_png` wrote.

    Attributes:
        path: the PNG.
        size: (width, height) in pixels.
        panels: name -> (x0, y0, x1, y1) pixel box in the PNG (origin top left, x1/y1
            exclusive): ``view3d`` (the rendered image, 1:1 with ``splats``), ``colorbar``,
            ``top``, ``side``.
        splats: the 3D view as rendered (its ``index`` maps a pixel of ``view3d`` to the
            row of the drawn point in ``points``).
        points: rows of the caller's ``xyz`` that were drawn (after the ``max_points`` subset).
    """

    path: Path
    size: tuple[int, int]
    panels: dict[str, tuple[int, int, int, int]] = field(default_factory=dict)
    splats: object = None
    points: np.ndarray | None = None


def _layout(width: int, height: int) -> dict[str, tuple[int, int, int, int]]:
    """Pixel boxes (x0, y0, x1, y1), origin top left, of the panels of a width x height picture."""
    top, bottom = int(0.075 * height), int(0.04 * height)
    view_w = int(0.58 * width)
    view = (int(0.01 * width), top, int(0.01 * width) + view_w, height - bottom)
    bar_x = view[2] + int(0.012 * width)
    bar = (bar_x, top + int(0.05 * height), bar_x + max(8, int(0.014 * width)), height - bottom - int(0.05 * height))
    proj_x0, proj_x1 = int(0.715 * width), int(0.985 * width)
    mid = (top + height - bottom) // 2
    gap = int(0.07 * height)
    return {"view3d": view, "colorbar": bar,
            "top": (proj_x0, top + int(0.02 * height), proj_x1, mid - gap // 2),
            "side": (proj_x0, mid + gap // 2 + int(0.02 * height), proj_x1, height - bottom - int(0.03 * height))}


def _axes(fig, box, width, height):
    x0, y0, x1, y1 = box
    return fig.add_axes((x0 / width, 1.0 - y1 / height, (x1 - x0) / width, (y1 - y0) / height))


def _mark(ax, xs, ys, scale: float = 1.0) -> None:
    """Numbered rings at (xs, ys), rank 1 first (drawn last, on top)."""
    for rank in range(len(xs), 0, -1):
        x, y = xs[rank - 1], ys[rank - 1]
        ax.scatter([x], [y], s=260 * scale, facecolors="none", edgecolors="black", linewidths=3.2)
        ax.scatter([x], [y], s=260 * scale, facecolors="none", edgecolors="#00e5ff", linewidths=1.8)
        ax.annotate(str(rank), (x, y), xytext=(7, 5), textcoords="offset points", fontsize=10 * scale,
                    fontweight="bold", color="#00e5ff",
                    path_effects=[_stroke()])


def _box_corners(center, size) -> np.ndarray:
    """[8, 3] corners of the axis-aligned box; corner i has bit k set -> +size/2 on axis k."""
    bits = (np.arange(8)[:, None] >> np.arange(3)) & 1
    return np.asarray(center, np.float64) + (bits - 0.5) * np.asarray(size, np.float64)


#: The 12 edges of a box as corner pairs (corners differing in one bit).
_BOX_EDGES = [(i, i | (1 << k)) for i in range(8) for k in range(3) if not i & (1 << k)]


def _draw_box(ax, corners_uv: np.ndarray) -> None:
    """Wireframe of a box whose 8 corners are drawn at ``corners_uv`` [8, 2]."""
    for i, j in _BOX_EDGES:
        ax.plot(*corners_uv[[i, j]].T, color="black", linewidth=3.0, solid_capstyle="round")
        ax.plot(*corners_uv[[i, j]].T, color=BOX_COLOR, linewidth=1.6, solid_capstyle="round")


def _stroke():
    from matplotlib import patheffects

    return patheffects.withStroke(linewidth=2.5, foreground="black")


def render_heatmap_png(path: str | Path, xyz: np.ndarray, heat: np.ndarray,
                       marks: np.ndarray | None = None, title: str = "", max_points: int = 20000,
                       size_px: int = 1400, normals: np.ndarray | None = None, eye=None,
                       applicable: np.ndarray | None = None, boxes=None) -> Path:
    """Save the picture of ``xyz`` [n, 3] (z up) coloured by ``heat`` [n] -> the PNG's path.

    The arguments are those of :func:`heatmap_picture`.
    """
    return heatmap_picture(path, xyz, heat, marks, title, max_points, size_px, normals, eye,
                           applicable, boxes).path


def heatmap_picture(path: str | Path, xyz: np.ndarray, heat: np.ndarray,
                    marks: np.ndarray | None = None, title: str = "", max_points: int = 20000,
                    size_px: int = 1400, normals: np.ndarray | None = None, eye=None,
                    applicable: np.ndarray | None = None, boxes=None) -> HeatmapPicture:
    """Save the picture of ``xyz`` [n, 3] (z up) coloured by ``heat`` [n] to ``path`` (PNG).

    Args:
        marks: [s, 3] positions to mark (e.g. suggested contact points), best first.
        max_points: draw at most this many points (an evenly strided subset) to stay fast.
        size_px: picture width; the height is half of it.
        normals: [n, 3] scene normals for the shading (default: estimated by local PCA).
        eye: [3] viewpoint of the 3D view (default: the scan's camera, see
            ``o2o_core.io.splat.scan_camera``).
        applicable: [n] bool, where the task applies (``Prediction.applicable``); the other
            points are drawn grey.  None: every point in heat colours.
        boxes: (centre [3], size [3]) axis-aligned boxes to draw as wireframes, e.g. the
            acting object at the best suggestion's start pose.

    Returns a :class:`HeatmapPicture` (panel boxes, the rendered 3D view).
    Raises ValueError for mismatched shapes or an empty cloud.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    from o2o_core.io.splat import render_splats, scan_camera

    xyz = np.asarray(xyz, dtype=np.float32)
    heat = np.asarray(heat, dtype=np.float32)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or heat.shape != (xyz.shape[0],) or not len(xyz):
        raise ValueError(f"need xyz [n > 0, 3] and heat [n], got {xyz.shape} and {heat.shape}")
    if normals is not None and np.shape(normals) != xyz.shape:
        raise ValueError(f"normals must have shape {xyz.shape}, got {np.shape(normals)}")
    if applicable is not None and np.shape(applicable) != heat.shape:
        raise ValueError(f"applicable must have shape {heat.shape}, got {np.shape(applicable)}")
    marks = np.zeros((0, 3), np.float32) if marks is None else np.asarray(marks, np.float32).reshape(-1, 3)
    step = max(1, int(np.ceil(len(xyz) / max_points)))
    rows = np.arange(0, len(xyz), step)
    pts, val = xyz[rows], np.clip(np.nan_to_num(heat[rows]), 0.0, 1.0)
    nrm = None if normals is None else np.asarray(normals, np.float32)[rows]
    usable = np.ones(len(rows), bool) if applicable is None else np.asarray(applicable, bool)[rows]

    width, height = int(size_px), int(round(size_px * ASPECT))
    panels = _layout(width, height)
    fig = Figure(figsize=(width / 100, height / 100), dpi=100)
    FigureCanvasAgg(fig)
    cmap = colormaps[COLORMAP]

    # 3D view from the scan's camera, 1:1 pixels
    x0, y0, x1, y1 = panels["view3d"]
    camera = scan_camera(pts, x1 - x0, y1 - y0, eye=eye)
    colors = np.where(usable[:, None], cmap(val)[:, :3], np.asarray(NOT_APPLICABLE_RGB))
    splats = render_splats(pts, colors, camera, normals=nrm)
    ax = _axes(fig, panels["view3d"], width, height)
    ax.imshow(splats.rgb, interpolation="nearest", extent=(-0.5, camera.width - 0.5, camera.height - 0.5, -0.5))
    if len(marks):
        mu, mv, md = camera.project(marks)
        shown = np.isfinite(mu) & (md > 0)
        _mark(ax, np.where(shown, mu, np.nan), np.where(shown, mv, np.nan))
    for center, size in boxes or ():
        bu, bv, bd = camera.project(_box_corners(center, size))
        if (bd > 0).all():
            _draw_box(ax, np.c_[bu, bv])
    ax.set_xlim(-0.5, camera.width - 0.5)
    ax.set_ylim(camera.height - 0.5, -0.5)
    ax.set_xticks([])
    ax.set_yticks([])
    seen_from = "the scan's camera (the origin)" if not np.any(camera.eye) else \
        "(" + ", ".join(f"{v:.2f}" for v in camera.eye) + ") m"
    ax.set_title(f"seen from {seen_from}" + ("; grey: task not applicable" if not usable.all() else ""),
                 fontsize=10)
    cax = _axes(fig, panels["colorbar"], width, height)
    fig.colorbar(ScalarMappable(Normalize(0.0, 1.0), cmap), cax=cax, label="affordance (success probability)")

    # flat projections, z up
    order = np.argsort(val, kind="stable")            # bright points drawn last, on top
    grey, order = order[~usable[order]], order[usable[order]]
    for name, a, b, label in (("top", 0, 1, "top view (x, y)"), ("side", 0, 2, "side view (x, z)")):
        pax = _axes(fig, panels[name], width, height)
        pax.scatter(pts[grey, a], pts[grey, b], color=NOT_APPLICABLE_RGB, s=1.5, linewidths=0)
        pax.scatter(pts[order, a], pts[order, b], c=val[order], cmap=cmap, vmin=0.0, vmax=1.0, s=2, linewidths=0)
        if len(marks):
            _mark(pax, marks[:, a], marks[:, b], scale=0.6)
        for center, size in boxes or ():
            _draw_box(pax, _box_corners(center, size)[:, [a, b]])
        pax.set_title(label, fontsize=9)
        pax.set_xlabel("xyz"[a] + " [m]", fontsize=8, labelpad=1)
        pax.set_ylabel("xyz"[b] + " [m]", fontsize=8, labelpad=1)
        pax.tick_params(labelsize=7)
        pax.set_aspect("equal", adjustable="datalim")
    if title:
        fig.suptitle(title, fontsize=12, y=0.985)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return HeatmapPicture(path=path, size=(width, height), panels=panels, splats=splats, points=rows)
