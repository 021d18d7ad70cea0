"""Pose suggestions: the best seed points after non-maximum suppression, as start poses.

Frame: cambase (z up), metres.  A suggestion is where the acting object's box centre
starts the interaction, ``p + r_T(O)`` (``o2o_core.tasks``), with O turned by the
suggested yaw (the box, hence r_T, is the turned cloud's), and its orientation: that yaw
about +z as a quaternion (x, y, z, w), relative to the object cloud as given.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from o2o_core.boxes import box_center_and_size
from o2o_core.tasks import get_task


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
                        min_distance: float, min_score: float = 0.0) -> np.ndarray:
    """Greedy NMS: indices (into ``points``) of at most ``top_k`` picks, best first.

    Candidates are visited by descending score (ties: lower index first); one is kept
    when its score is >= ``min_score`` and it lies at least ``min_distance`` (Euclidean,
    metres) from every pick so far.

    Args:
        points: [k, 3] candidate positions.
        scores: [k] their scores.
    """
    points = np.asarray(points, dtype=np.float64)
    scores = np.asarray(scores, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or scores.shape != (points.shape[0],):
        raise ValueError(f"need points [k, 3] and scores [k], got {points.shape} and {scores.shape}")
    if int(top_k) < 0:
        raise ValueError(f"top_k must be >= 0, got {top_k}")
    if not min_distance >= 0:
        raise ValueError(f"min_distance must be >= 0, got {min_distance}")
    order = np.lexsort((np.arange(len(scores)), -scores))
    picked: list[int] = []
    for i in order:
        if len(picked) >= top_k or scores[i] < min_score:
            break
        if picked and np.min(np.linalg.norm(points[picked] - points[i], axis=1)) < min_distance:
            continue
        picked.append(int(i))
    return np.asarray(picked, dtype=np.int64)


def start_position(task: str, contact_point: np.ndarray, object_xyz: np.ndarray, yaw: float) -> np.ndarray:
    """Acting object's box centre p + r_T(O_yaw) [3] for the cloud turned by ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    obj = np.asarray(object_xyz, dtype=np.float64)
    turned = obj @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    _, size = box_center_and_size(turned)
    return get_task(task).start_center(np.asarray(contact_point, dtype=np.float64), size)


def make_suggestions(task: str, scene_xyz: np.ndarray, object_xyz: np.ndarray,
                     candidate_index: np.ndarray, candidate_score: np.ndarray,
                     candidate_yaw: np.ndarray, top_k: int = 5, min_distance: float = 0.05,
                     min_score: float = 0.0) -> list[PoseSuggestion]:
    """Pose suggestions from scored candidate points (the seeds), best first.

    Args:
        scene_xyz: [n, 3] scene cloud (cambase).
        object_xyz: [m, 3] acting object as given (yaw 0).
        candidate_index: [k] indices into the scene of the candidates (applicable ones only).
        candidate_score: [k] probabilities (best yaw).
        candidate_yaw: [k] the yaw (radians) that gave each score.
    """
    from o2o_core.rotations import yaw_to_quat_xyzw

    scene_xyz = np.asarray(scene_xyz)
    candidate_index = np.asarray(candidate_index, dtype=np.int64)
    picks = non_max_suppression(scene_xyz[candidate_index], candidate_score, top_k,
                                min_distance, min_score)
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
