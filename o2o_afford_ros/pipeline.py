"""One prediction for the node: decoded inputs -> heatmap + pose suggestions in the input frame.

Pure (no rclpy): calls only the Predictor API of ``o2o_core.inference``
(``Predictor.predict`` / ``Predictor.suggest_poses``), so it is testable without ROS.
Above ``max_scene_points`` valid points the Predictor down-samples the scene for the
network and every valid point then takes the value of its nearest sampled point
(:mod:`o2o_core.inference.dense`), so the output still has one value per valid input
point, in input order.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from o2o_afford_ros import geometry
from o2o_afford_ros.inputs import SceneInput
from o2o_core.inference.poses import PoseSuggestion
from o2o_core.tasks import START_CLEARANCE


@dataclass(frozen=True)
class PredictSettings:
    """Per-prediction knobs (the node's parameters of the same names)."""

    num_seeds: int | None = None
    top_k: int = 5
    min_score: float = 0.0
    min_distance: float = 0.05
    smoothing: float = 0.0      # metres; > 0 ranks seeds by the mean heatmap within that radius
    yaw_samples: int = 1
    start_clearance: float | None = START_CLEARANCE  # None: suggestions are not checked for start collisions
    max_scene_points: int = 10000
    sensor_position: tuple[float, float, float] | None = (0.0, 0.0, 0.0)  # input frame; None: normals up


def settings_from_values(values: dict) -> PredictSettings:
    """The PredictSettings of the node's parameter ``values`` (name -> value; params.PARAMS):
    what the node, ``o2o replay --offline`` and ``o2o eval-suggestions`` predict with."""
    return PredictSettings(num_seeds=values["num_seeds"] or None, top_k=values["top_k"],
                           min_score=values["min_score"], min_distance=values["suggestion_min_distance"],
                           smoothing=values["suggestion_smoothing"], yaw_samples=values["yaw_samples"], max_scene_points=values["max_scene_points"],
                           start_clearance=(values["start_clearance"] if values["start_collision_check"]
                                            else None),
                           sensor_position=(tuple(values["sensor_position"])
                                            if values["normals_facing"] == "sensor" else None))


#: A pose suggestion, here in the *output* frame (position, orientation_xyzw, contact_point,
#: approach mapped from gravity; point_index into the valid input points, input order).
Suggestion = PoseSuggestion


@dataclass
class Outcome:
    """Result of :func:`predict_scene`.

    heat: [N] f32 in [0, 1], one per valid input point (SceneInput order).
    suggestions: best first.  inference_ms: the predictor's own forward-pass time plus pose
    selection (what AffordanceResult.inference_ms means).
    timings: named stage times in ms (downsample, predict, suggest, total).
    downsampled_to: points given to the network when down-sampled, else None.
    object_size: [3] the acting object's box size (m, gravity frame).
    start_collisions: candidates skipped because their start pose intersects the scan.
    """

    heat: np.ndarray
    suggestions: list[Suggestion]
    inference_ms: float
    timings: dict[str, float]
    downsampled_to: int | None = None
    object_size: np.ndarray | None = None
    start_collisions: int = 0


def predict_scene(predictor, scene: SceneInput, object_xyz: np.ndarray,
                  settings: PredictSettings, to_gravity: np.ndarray,
                  top_k: int | None = None, to_output: np.ndarray | None = None) -> Outcome:
    """Run the network on ``scene`` with acting object ``object_xyz`` [m, 3] (gravity frame).

    ``to_gravity`` [4, 4] maps input -> gravity; ``to_output`` [4, 4] maps gravity -> the
    output frame the suggestions are expressed in (default: back to the input frame, the
    inverse of ``to_gravity``).  ``top_k`` overrides ``settings.top_k`` (a service request's value).
    """
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    extra = {}
    if scene.normals is None:  # the predictor estimates normals, oriented towards the sensor
        extra["sensor_origin"] = None if settings.sensor_position is None else tuple(
            geometry.apply_transform(to_gravity, np.asarray([settings.sensor_position], np.float32))[0])
    # above max_scene_points the Predictor down-samples and spreads the heat back to every point
    prediction = predictor.predict(scene.xyz, object_xyz, num_seeds=settings.num_seeds,
                                   scene_normals=scene.normals, yaw_samples=settings.yaw_samples,
                                   max_points=settings.max_scene_points, **extra)
    timings["predict"] = (time.perf_counter() - t0) * 1e3
    timings["downsample"] = float(getattr(prediction, "timings", {}).get("downsample_ms", 0.0))

    t2 = time.perf_counter()
    checks: dict = {}
    raw = predictor.suggest_poses(prediction, scene.xyz, object_xyz,
                                  top_k=int(top_k or settings.top_k),
                                  min_distance=settings.min_distance, min_score=settings.min_score,
                                  start_clearance=settings.start_clearance, stats=checks,
                                  smoothing=settings.smoothing)
    heat = np.asarray(prediction.heatmap, dtype=np.float32).reshape(-1)
    if heat.shape[0] != scene.xyz.shape[0]:
        raise RuntimeError(f"predictor returned {heat.shape[0]} values for {scene.xyz.shape[0]} points")
    back = geometry.invert(to_gravity) if to_output is None else np.asarray(to_output, np.float64)
    suggestions = []
    for s in raw:
        position, quat = geometry.pose_to_frame(back, s.position, s.orientation_xyzw)
        contact = back[:3, :3] @ np.asarray(s.contact_point, np.float64) + back[:3, 3]
        suggestions.append(Suggestion(position=position, orientation_xyzw=quat,
                                      contact_point=contact, score=float(s.score),
                                      point_index=int(s.point_index), yaw=float(s.yaw),
                                      approach=back[:3, :3] @ np.asarray(s.approach, np.float64)))
    timings["suggest"] = (time.perf_counter() - t2) * 1e3
    timings["total"] = (time.perf_counter() - t0) * 1e3
    return Outcome(heat=np.clip(heat, 0.0, 1.0).astype(np.float32), suggestions=suggestions,
                   inference_ms=float(getattr(prediction, "inference_ms", timings["predict"]))
                   + timings["suggest"],
                   timings=timings, downsampled_to=getattr(prediction, "downsampled_to", None),
                   object_size=geometry.box_size(object_xyz),
                   start_collisions=int(checks.get("start_collisions", 0)))
