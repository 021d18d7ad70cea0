"""Heatmap pictures of a scene cloud: matplotlib with the non-interactive Agg backend.

The picture shows the scene from two directions (cambase: top view x-y and a side view
x-z, z up), points coloured by affordance (0 = dark, 1 = bright), with the pose
suggestions marked as numbered stars.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def heat_colors(heat: np.ndarray, colormap: str = "inferno") -> np.ndarray:
    """Affordance values [n] in [0, 1] -> RGB uint8 [n, 3] through ``colormap``."""
    from matplotlib import colormaps

    heat = np.clip(np.nan_to_num(np.asarray(heat, dtype=np.float64)), 0.0, 1.0)
    return (colormaps[colormap](heat)[:, :3] * 255.0 + 0.5).astype(np.uint8)


def render_heatmap_png(path: str | Path, xyz: np.ndarray, heat: np.ndarray,
                       marks: np.ndarray | None = None, title: str = "",
                       max_points: int = 20000, size_px: int = 1200) -> Path:
    """Save a two-view picture of ``xyz`` [n, 3] coloured by ``heat`` [n] to ``path`` (PNG).

    Args:
        marks: [s, 3] positions to mark (e.g. suggested contact points), best first.
        max_points: draw at most this many points (an evenly strided subset) to stay fast.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    xyz = np.asarray(xyz, dtype=np.float32)
    heat = np.asarray(heat, dtype=np.float32)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or heat.shape != (xyz.shape[0],):
        raise ValueError(f"need xyz [n, 3] and heat [n], got {xyz.shape} and {heat.shape}")
    step = max(1, int(np.ceil(len(xyz) / max_points)))
    pts, val = xyz[::step], heat[::step]
    order = np.argsort(val, kind="stable")          # bright points drawn last, on top
    pts, val = pts[order], val[order]
    fig = Figure(figsize=(size_px / 100, size_px / 200), dpi=100)
    FigureCanvasAgg(fig)
    views = (("top view (x, y)", 0, 1), ("side view (x, z)", 0, 2))
    for col, (name, a, b) in enumerate(views):
        ax = fig.add_subplot(1, 2, col + 1)
        sc = ax.scatter(pts[:, a], pts[:, b], c=val, cmap="inferno", vmin=0.0, vmax=1.0,
                        s=2, linewidths=0)
        if marks is not None and len(marks):
            marks = np.asarray(marks, dtype=np.float32).reshape(-1, 3)
            ax.scatter(marks[:, a], marks[:, b], marker="*", s=120, c="cyan",
                       edgecolors="black", linewidths=0.5)
            for rank, m in enumerate(marks):
                ax.annotate(str(rank + 1), (m[a], m[b]), color="cyan", fontsize=8,
                            xytext=(4, 4), textcoords="offset points")
        ax.set_title(name)
        ax.set_xlabel("xyz"[a] + " [m]")
        ax.set_ylabel("xyz"[b] + " [m]")
        ax.set_aspect("equal", adjustable="datalim")
    fig.colorbar(sc, ax=fig.axes, label="affordance", shrink=0.8)
    if title:
        fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return path
