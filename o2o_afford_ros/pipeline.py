"""One prediction for the node: decoded inputs -> heatmap + pose suggestions in the input frame.

Pure (no rclpy): calls only the Predictor API of ``o2o_core.inference``
(``Predictor.predict`` / ``Predictor.suggest_poses``), so it is testable without ROS.
Above ``max_scene_points`` valid points the scene is farthest-point down-sampled for the
network and every valid point then takes the value of its nearest sampled point, so the
output still has one value per valid input point, in input order.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from o2o_afford_ros import geometry
from o2o_afford_ros.inputs import SceneInput


@dataclass(frozen=True)
class PredictSettings:
    """Per-prediction knobs (the node's parameters of the same names)."""

    num_seeds: int | None = None
    top_k: int = 5
    min_score: float = 0.0
    min_distance: float = 0.05
    yaw_samples: int = 1
    max_scene_points: int = 10000
    sensor_position: tuple[float, float, float] | None = (0.0, 0.0, 0.0)  # input frame; None: normals up


@dataclass
class Suggestion:
    """A pose suggestion in the *input* frame.

    position [3]: the acting object's box centre at the start of the interaction (m);
    orientation_xyzw [4]; contact_point [3] (m); score in [0, 1]; point_index: index into
    the affordance cloud (= among the valid input points, input order); yaw (rad, gravity z).
    """

    position: np.ndarray
    orientation_xyzw: np.ndarray
    contact_point: np.ndarray
    score: float
    point_index: int
    yaw: float


@dataclass
class Outcome:
    """Result of :func:`predict_scene`.

    heat: [N] f32 in [0, 1], one per valid input point (SceneInput order).
    suggestions: best first.  inference_ms: the predictor's own forward-pass time plus pose
    selection (what AffordanceResult.inference_ms means).
    timings: named stage times in ms (downsample, predict, suggest, total).
    downsampled_to: points given to the network when down-sampled, else None.
    object_size: [3] the acting object's box size (m, gravity frame).
    """

    heat: np.ndarray
    suggestions: list[Suggestion]
    inference_ms: float
    timings: dict[str, float]
    downsampled_to: int | None = None
    object_size: np.ndarray | None = None


def predict_scene(predictor, scene: SceneInput, object_xyz: np.ndarray,
                  settings: PredictSettings, to_gravity: np.ndarray,
                  top_k: int | None = None) -> Outcome:
    """Run the network on ``scene`` with acting object ``object_xyz`` [m, 3] (gravity frame).

    ``to_gravity`` [4, 4] maps input -> gravity; suggestions are mapped back with its inverse.
    ``top_k`` overrides ``settings.top_k`` (a service request's value).
    """
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    sample = geometry.downsample_indices(scene.xyz, settings.max_scene_points)
    net_xyz = scene.xyz if sample is None else scene.xyz[sample]
    net_normals = None if scene.normals is None else (
        scene.normals if sample is None else scene.normals[sample])
    timings["downsample"] = (time.perf_counter() - t0) * 1e3

    t1 = time.perf_counter()
    extra = {}
    if net_normals is None:  # the predictor estimates normals, oriented towards the sensor
        extra["sensor_origin"] = None if settings.sensor_position is None else tuple(
            geometry.apply_transform(to_gravity, np.asarray([settings.sensor_position], np.float32))[0])
    prediction = predictor.predict(net_xyz, object_xyz, num_seeds=settings.num_seeds,
                                   scene_normals=net_normals, yaw_samples=settings.yaw_samples, **extra)
    timings["predict"] = (time.perf_counter() - t1) * 1e3

    t2 = time.perf_counter()
    raw = predictor.suggest_poses(prediction, net_xyz, object_xyz,
                                  top_k=int(top_k or settings.top_k),
                                  min_distance=settings.min_distance, min_score=settings.min_score)
    heat = np.asarray(prediction.heatmap, dtype=np.float32).reshape(-1)
    if heat.shape[0] != net_xyz.shape[0]:
        raise RuntimeError(f"predictor returned {heat.shape[0]} values for {net_xyz.shape[0]} points")
    if sample is not None:
        heat = geometry.spread_to_all(heat, net_xyz, scene.xyz)
    back = geometry.invert(to_gravity)
    suggestions = []
    for s in raw:
        position, quat = geometry.pose_to_frame(back, s.position, s.orientation_xyzw)
        contact = geometry.apply_transform(back, np.asarray(s.contact_point, np.float64)[None])[0]
        index = int(s.point_index) if sample is None else int(sample[int(s.point_index)])
        suggestions.append(Suggestion(position=position, orientation_xyzw=quat,
                                      contact_point=contact.astype(np.float64),
                                      score=float(s.score), point_index=index, yaw=float(s.yaw)))
    timings["suggest"] = (time.perf_counter() - t2) * 1e3
    timings["total"] = (time.perf_counter() - t0) * 1e3
    return Outcome(heat=np.clip(heat, 0.0, 1.0).astype(np.float32), suggestions=suggestions,
                   inference_ms=float(getattr(prediction, "inference_ms", timings["predict"]))
                   + timings["suggest"],
                   timings=timings, downsampled_to=None if sample is None else len(sample),
                   object_size=geometry.box_size(object_xyz))
