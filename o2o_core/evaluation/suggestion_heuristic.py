"""The geometric baseline a user would write for placement and fitting, from the scan only.

A candidate start pose (scene point p, yaw y of the acting cloud as given) is scored by
looking at the scan around the footprint the object would have there, nothing else (no
network, no simulator):

- **footprint**: the axis-aligned box (cambase) of the acting cloud turned by y about +z
  (``o2o_core.inference.yaw``), size (sx, sy, sz), centred on p in x, y;
- **flat support**: the footprint is cut into cells of about ``cell`` metres; the support
  is the fraction of cells that hold a scan point within ``support_tol`` of p's height
  (a table top under the whole footprint gives 1, an edge or a hole less);
- **free swept volume**: no scan point may lie inside the footprint (grown by
  ``clearance``) between ``support_tol`` above p and the top of the object at its start
  pose, p_z + r_z + sz / 2 (the object's path down to p and its place there); a
  candidate with such a point scores 0.

Candidates are the applicable points whose normal is within ``max_tilt_deg`` of +z; the
score is the support (0 where the volume is blocked), and the picks are the best
``top_k`` after the node's non-maximum suppression (``o2o_core.inference.poses``).
Frames: cambase (z up), metres.
"""

from __future__ import annotations

import math

import numpy as np

from o2o_core.geometry.boxes import box_center_and_size
from o2o_core.inference.poses import non_max_suppression
from o2o_core.tasks import get_task

#: Tasks the heuristic is meant for (a drop onto a support).
HEURISTIC_TASKS = ("placement", "fitting")


def turned_sizes(object_xyz: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    """[Y, 3] box sizes of the acting cloud [m, 3] turned by each yaw (radians about +z)."""
    obj = np.asarray(object_xyz, dtype=np.float64)
    centre, _ = box_center_and_size(obj)
    local = obj - centre
    out = []
    for yaw in np.asarray(yaws, dtype=np.float64).reshape(-1):
        c, s = math.cos(yaw), math.sin(yaw)
        x = c * local[:, 0] - s * local[:, 1]
        y = s * local[:, 0] + c * local[:, 1]
        out.append([np.ptp(x), np.ptp(y), np.ptp(local[:, 2])])
    return np.asarray(out, dtype=np.float64)


def heuristic_scores(task: str, scene_xyz: np.ndarray, scene_normals: np.ndarray, applicable: np.ndarray,
                     object_xyz: np.ndarray, yaws=(0.0,), cell: float = 0.02, support_tol: float = 0.01,
                     clearance: float = 0.005, max_tilt_deg: float = 18.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Score every candidate (point, yaw) -> (candidate index [c], best score [c], its yaw [c]).

    Args:
        scene_xyz: [n, 3] scan, cambase.  scene_normals: [n, 3] unit normals.
        applicable: [n] bool, the task's applicable mask.
        object_xyz: [m, 3] the acting cloud as given (yaw 0).
        yaws: the yaws tried (radians); each candidate keeps its best (first on ties).
    """
    from scipy.spatial import cKDTree

    xyz = np.asarray(scene_xyz, dtype=np.float64)
    normals = np.asarray(scene_normals, dtype=np.float64)
    yaws = np.asarray(yaws, dtype=np.float64).reshape(-1)
    up = normals[:, 2] >= math.cos(math.radians(max_tilt_deg))
    candidates = np.flatnonzero(np.asarray(applicable, dtype=bool) & up)
    sizes = turned_sizes(object_xyz, yaws)                                   # [Y, 3]
    lift = float(get_task(task).start_offset(np.zeros(3))[2])              # r_z of a flat object
    tree = cKDTree(xyz[:, :2])
    reach = float(np.max(np.hypot(sizes[:, 0], sizes[:, 1]))) / 2 + clearance
    best = np.zeros(len(candidates))
    best_yaw = np.zeros(len(candidates))
    for row, i in enumerate(candidates):
        p = xyz[i]
        near = np.asarray(tree.query_ball_point(p[:2], reach), dtype=np.int64)
        local = xyz[near] - p
        for y, (sx, sy, sz) in enumerate(sizes):
            score = _footprint_score(local, sx, sy, sz, lift, cell, support_tol, clearance)
            if score > best[row]:
                best[row], best_yaw[row] = score, yaws[y]
    return candidates, best, best_yaw


def _footprint_score(local, sx, sy, sz, lift, cell, support_tol, clearance) -> float:
    """Support fraction of one footprint, 0 when the swept volume holds a scan point.
    ``local``: [k, 3] scan points relative to p (those within reach in x, y)."""
    grown = (np.abs(local[:, 0]) <= sx / 2 + clearance) & (np.abs(local[:, 1]) <= sy / 2 + clearance)
    top = lift + sz + support_tol               # start box: bottom at p_z + r_z (- sz/2 + sz/2), height sz
    if np.any(grown & (local[:, 2] > support_tol) & (local[:, 2] <= top)):
        return 0.0
    inside = (np.abs(local[:, 0]) <= sx / 2) & (np.abs(local[:, 1]) <= sy / 2) & (np.abs(local[:, 2]) <= support_tol)
    nx, ny = max(1, int(math.ceil(sx / cell))), max(1, int(math.ceil(sy / cell)))
    pts = local[inside]
    if len(pts) == 0:
        return 0.0
    ix = np.clip(((pts[:, 0] + sx / 2) / max(sx, 1e-9) * nx).astype(int), 0, nx - 1)
    iy = np.clip(((pts[:, 1] + sy / 2) / max(sy, 1e-9) * ny).astype(int), 0, ny - 1)
    return len(set(zip(ix.tolist(), iy.tolist()))) / float(nx * ny)


def heuristic_suggestions(task: str, scene_xyz, scene_normals, applicable, object_xyz, yaws=(0.0,),
                          top_k: int = 5, min_distance: float = 0.05, **options) -> list[tuple[int, float, float]]:
    """The heuristic's best ``top_k`` start poses, best first: [(point index, yaw, score)]
    after non-maximum suppression at ``min_distance`` metres; only scores > 0 are kept.
    ``options`` go to :func:`heuristic_scores`.  ValueError for a task it is not meant for."""
    if task not in HEURISTIC_TASKS:
        raise ValueError(f"the geometric heuristic is for {' and '.join(HEURISTIC_TASKS)}, not {task!r}")
    candidates, scores, best_yaw = heuristic_scores(task, scene_xyz, scene_normals, applicable, object_xyz,
                                                    yaws, **options)
    if len(candidates) == 0:
        return []
    keep = scores > 0
    candidates, scores, best_yaw = candidates[keep], scores[keep], best_yaw[keep]
    if len(candidates) == 0:
        return []
    picks = non_max_suppression(np.asarray(scene_xyz, dtype=np.float64)[candidates], scores, top_k, min_distance)
    return [(int(candidates[j]), float(best_yaw[j]), float(scores[j])) for j in picks]
