"""Pose suggestions: the best seed points after non-maximum suppression, as start poses.

Frame: cambase (z up), metres.  A suggestion is where the acting object's box centre
starts the interaction, ``p + r_T(O)`` (``o2o_core.tasks``), with O turned by the
suggested yaw (the box, hence r_T, is the turned cloud's), and its orientation: that yaw
about +z as a quaternion (x, y, z, w), relative to the object cloud as given.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from o2o_core.geometry.boxes import box_center_and_size
from o2o_core.tasks import START_CLEARANCE, get_task


@dataclass(frozen=True)
class PoseSuggestion:
    """One suggested start pose of the acting object (cambase).

    Attributes:
        position: [3] box centre at the start, p + r_T(O).
        orientation_xyzw: [4] unit quaternion, rotation by ``yaw`` about +z.
        contact_point: [3] the scene point p.
        score: predicted success probability at p (for the best yaw).
        point_index: index of p in the scene cloud.
        yaw: radians.
        approach: [3] unit direction the object moves in from the start pose (the task's
            :attr:`~o2o_core.tasks.TaskSpec.approach`: down, or the push direction).
    """

    position: np.ndarray
    orientation_xyzw: np.ndarray
    contact_point: np.ndarray
    score: float
    point_index: int
    yaw: float
    approach: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))


def non_max_suppression(points: np.ndarray, scores: np.ndarray, top_k: int,
                        min_distance: float, min_score: float = 0.0, accept=None,
                        rank_scores: np.ndarray | None = None) -> np.ndarray:
    """Greedy NMS: indices (into ``points``) of at most ``top_k`` picks, best first.

    Candidates are visited by descending ranking score (``rank_scores``, default
    ``scores``; ties: lower index first); one is kept when its own score is >=
    ``min_score``, it lies at least ``min_distance`` (Euclidean, metres) from every pick so
    far, and ``accept(i)`` (when given) is true.  A candidate that ``accept`` refuses, or
    that scores below ``min_score``, suppresses nothing.

    Args:
        points: [k, 3] candidate positions.
        scores: [k] their scores.
        accept: optional ``callable(i) -> bool``, asked only for candidates that would be picked.
        rank_scores: [k] the order to visit them in (e.g. :func:`smoothed_scores`), or None.
    """
    points = np.asarray(points, dtype=np.float64)
    scores = np.asarray(scores, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or scores.shape != (points.shape[0],):
        raise ValueError(f"need points [k, 3] and scores [k], got {points.shape} and {scores.shape}")
    if int(top_k) < 0:
        raise ValueError(f"top_k must be >= 0, got {top_k}")
    if not min_distance >= 0:
        raise ValueError(f"min_distance must be >= 0, got {min_distance}")
    rank = scores if rank_scores is None else np.asarray(rank_scores, dtype=np.float64)
    if rank.shape != scores.shape:
        raise ValueError(f"need rank_scores [{len(scores)}], got {rank.shape}")
    order = np.lexsort((np.arange(len(scores)), -rank))
    picked: list[int] = []
    for i in order:
        if len(picked) >= top_k:
            break
        if scores[i] < min_score:
            continue
        if picked and np.min(np.linalg.norm(points[picked] - points[i], axis=1)) < min_distance:
            continue
        if accept is not None and not accept(int(i)):
            continue
        picked.append(int(i))
    return np.asarray(picked, dtype=np.int64)


def smoothed_scores(scene_xyz: np.ndarray, heat: np.ndarray, query_xyz: np.ndarray,
                    radius: float) -> np.ndarray:
    """Mean heat of the scene points within ``radius`` (metres, Euclidean) of each query [k].

    The ranking score of heatmap smoothing: a lone high point among low ones (a noise
    spike) ranks below a broad plateau.  Every scene point in the ball counts, a point the
    task cannot use with heat 0 (so a candidate hemmed in by walls or edges ranks lower);
    a query that is itself a scene point always has at least itself.

    Args:
        scene_xyz: [n, 3] scene cloud (cambase).
        heat: [n] per-point scores (the prediction's heatmap).
        query_xyz: [k, 3] the candidates' positions.
        radius: > 0.
    """
    from scipy.spatial import cKDTree

    scene_xyz = np.asarray(scene_xyz, dtype=np.float64)
    heat = np.asarray(heat, dtype=np.float64).reshape(-1)
    if heat.shape[0] != scene_xyz.shape[0]:
        raise ValueError(f"need heat [{scene_xyz.shape[0]}], got {heat.shape}")
    if not radius > 0:
        raise ValueError(f"radius must be > 0, got {radius}")
    balls = cKDTree(scene_xyz).query_ball_point(np.asarray(query_xyz, dtype=np.float64), float(radius))
    return np.array([heat[b].mean() if len(b) else 0.0 for b in balls], dtype=np.float64)


def _turned(object_xyz: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.asarray(object_xyz, dtype=np.float64) @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def start_position(task: str, contact_point: np.ndarray, object_xyz: np.ndarray, yaw: float) -> np.ndarray:
    """Acting object's box centre p + r_T(O_yaw) [3] for the cloud turned by ``yaw``."""
    _, size = box_center_and_size(_turned(object_xyz, yaw))
    return get_task(task).start_center(np.asarray(contact_point, dtype=np.float64), size)


def start_box(task: str, contact_point: np.ndarray, object_xyz: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """(lo [3], hi [3]): the axis-aligned box of the acting object turned by ``yaw`` at its
    start pose (cambase; the turn is about z, so this is the turned cloud's own box)."""
    _, size = box_center_and_size(_turned(object_xyz, yaw))
    centre = start_position(task, contact_point, object_xyz, yaw)
    return centre - size / 2, centre + size / 2


def points_in_start_box(scene_xyz: np.ndarray, lo: np.ndarray, hi: np.ndarray, clearance: float) -> int:
    """How many of ``scene_xyz`` [n, 3] lie inside the box [lo, hi] shrunk by ``clearance``
    (metres) on every side: scan points the acting object would already intersect."""
    inner_lo, inner_hi = np.asarray(lo) + clearance, np.asarray(hi) - clearance
    if np.any(inner_lo >= inner_hi):
        return 0
    inside = np.all((scene_xyz > inner_lo) & (scene_xyz < inner_hi), axis=1)
    return int(np.count_nonzero(inside))


def make_suggestions(task: str, scene_xyz: np.ndarray, object_xyz: np.ndarray,
                     candidate_index: np.ndarray, candidate_score: np.ndarray,
                     candidate_yaw: np.ndarray, top_k: int = 5, min_distance: float = 0.05,
                     min_score: float = 0.0, start_clearance: float | None = START_CLEARANCE,
                     stats: dict | None = None, rank_score: np.ndarray | None = None) -> list[PoseSuggestion]:
    """Pose suggestions from scored candidate points (the seeds), best first.

    Candidates are ranked by ``rank_score`` when given (the smoothed heatmap,
    :func:`smoothed_scores`), else by their own score; each suggestion's ``score`` and the
    ``min_score`` test are always the candidate's own score.

    A candidate whose start pose already intersects the scan is never suggested: with
    ``start_clearance`` (metres; None turns the check off) a candidate is skipped when any
    scan point lies inside the acting object's box at its start pose (:func:`start_box`)
    shrunk by that clearance on every side (the shrink keeps the support the object starts
    on, e.g. the ground under a stacking start, and scan noise out).  It is checked only for
    candidates that would otherwise be picked, so it costs a few box tests per suggestion.

    Args:
        scene_xyz: [n, 3] scene cloud (cambase).
        object_xyz: [m, 3] acting object as given (yaw 0).
        candidate_index: [k] indices into the scene of the candidates (applicable ones only).
        candidate_score: [k] probabilities (best yaw).
        candidate_yaw: [k] the yaw (radians) that gave each score.
        rank_score: [k] the order to rank them in, or None (``candidate_score``).
        stats: when given, ``stats["start_collisions"]`` is set to the number of candidates
            skipped by the check.
    """
    from o2o_core.geometry.rotations import yaw_to_quat_xyzw

    scene_xyz = np.asarray(scene_xyz)
    candidate_index = np.asarray(candidate_index, dtype=np.int64)
    skipped = 0

    def free(j: int) -> bool:
        nonlocal skipped
        lo, hi = start_box(task, scene_xyz[candidate_index[j]].astype(np.float64), object_xyz,
                           float(candidate_yaw[j]))
        if points_in_start_box(scene_xyz, lo, hi, float(start_clearance)):
            skipped += 1
            return False
        return True

    picks = non_max_suppression(scene_xyz[candidate_index], candidate_score, top_k,
                                min_distance, min_score, accept=None if start_clearance is None else free,
                                rank_scores=rank_score)
    if stats is not None:
        stats["start_collisions"] = skipped
    approach = np.asarray(get_task(task).approach, dtype=np.float64)
    out = []
    for j in picks:
        index = int(candidate_index[j])
        yaw = float(candidate_yaw[j])
        point = scene_xyz[index].astype(np.float64)
        out.append(PoseSuggestion(position=start_position(task, point, object_xyz, yaw),
                                  orientation_xyzw=yaw_to_quat_xyzw(yaw),
                                  contact_point=point, score=float(candidate_score[j]),
                                  point_index=index, yaw=yaw, approach=approach.copy()))
    return out
