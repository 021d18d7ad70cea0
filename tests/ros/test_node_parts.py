"""Unit tests of the node's pure parts: parameters, geometry, input checks, latest-wins slot,
and the prediction pipeline's frame / index bookkeeping (no ROS graph needed).

The pipeline tests use ``HeightPredictor``, a stand-in with the Predictor API (o2o_core.inference.Predictor)
whose "affordance" is the normalised height of each point: it exists to check that the
pipeline maps heatmaps, down-sampling and poses between frames correctly, not the model
(tests/ros/test_node_ros.py runs the real network).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from o2o_afford_ros import geometry, params
from o2o_afford_ros.inputs import InputError, decode_object, decode_scene
from o2o_afford_ros.latest import LatestSlot
from o2o_afford_ros.pipeline import PredictSettings, predict_scene
from o2o_core.geometry.rotations import matrix_to_quat_xyzw, quat_xyzw_to_matrix, yaw_to_quat_xyzw

ROOT = Path(__file__).resolve().parents[2]


def test_yaml_matches_the_parameter_table():
    data = yaml.safe_load((ROOT / "config" / "affordance_node.yaml").read_text())
    values = data["/**"]["ros__parameters"]  # any node name, any namespace
    assert values == params.defaults()
    assert params.check_all(values) == []


@pytest.mark.parametrize("name, value, fragment", [
    ("task", "juggling", "one of"), ("top_k", 0, "in [1, 100]"), ("top_k", 2.5, "integer"),
    ("min_score", float("nan"), "finite"), ("input_to_gravity", [0, 0, 0], "needs 6 numbers"),
    ("publish_markers", 1, "bool"), ("nope", 1, "unknown parameter"),
])
def test_validate_names_the_problem(name, value, fragment):
    assert fragment in params.validate(name, value)


def test_descriptors_carry_ranges():
    desc = params.descriptor(params.PARAMS_BY_NAME["top_k"])
    assert (desc.integer_range[0].from_value, desc.integer_range[0].to_value) == (1, 100)
    assert params.descriptor(params.PARAMS_BY_NAME["diagnostics_period_s"]).read_only


def test_transform_and_pose_round_trip():
    rng = np.random.default_rng(1)
    t = geometry.transform_from_xyz_rpy([0.3, -0.2, 1.0, 0.4, -0.7, 2.0])
    p = rng.normal(size=(5, 3)).astype(np.float32)
    back = geometry.apply_transform(geometry.invert(t), geometry.apply_transform(t, p))
    np.testing.assert_allclose(back, p, atol=1e-5)
    q = yaw_to_quat_xyzw(0.9)
    pos, quat = geometry.pose_to_frame(t, [1, 2, 3], q)
    pos2, quat2 = geometry.pose_to_frame(geometry.invert(t), pos, quat)
    np.testing.assert_allclose(pos2, [1, 2, 3], atol=1e-9)
    np.testing.assert_allclose(quat_xyzw_to_matrix(quat2),
                               quat_xyzw_to_matrix(q), atol=1e-9)
    for r in (np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])):
        np.testing.assert_allclose(quat_xyzw_to_matrix(matrix_to_quat_xyzw(r)), r,
                                   atol=1e-9)
    with pytest.raises(ValueError, match="6 finite"):
        geometry.transform_from_xyz_rpy([0, 0, 0])


def _cloud(xyz, fields=("x", "y", "z"), height=1, bigendian=False):
    xyz = np.asarray(xyz, dtype=(">f4" if bigendian else "<f4"))
    return SimpleNamespace(
        height=height, width=len(xyz) // height, is_bigendian=bigendian,
        fields=[SimpleNamespace(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate(fields)],
        point_step=4 * len(fields), row_step=4 * len(fields) * (len(xyz) // height),
        data=np.ascontiguousarray(xyz).tobytes(), is_dense=False)


def test_decode_scene_drops_nans_keeps_order_and_reads_normals():
    rng = np.random.default_rng(2)
    xyz = rng.normal(size=(40, 3)).astype(np.float32)
    xyz[[3, 10]] = np.nan
    with_normals = np.c_[xyz, np.tile([0, 0, 2.0], (40, 1))]
    scene = decode_scene(_cloud(with_normals, ("x", "y", "z", "normal_x", "normal_y", "normal_z"),
                                height=4), np.eye(4), 1000)
    assert scene.total_points == 40 and len(scene.valid_index) == 38
    assert 3 not in scene.valid_index and 10 not in scene.valid_index
    np.testing.assert_array_equal(scene.xyz_input, xyz[scene.valid_index])
    np.testing.assert_allclose(scene.normals, np.tile([0, 0, 1.0], (38, 1)))
    assert [k for k, _ in scene.notes] == ["organized_holes"]
    big = decode_scene(_cloud(xyz[np.isfinite(xyz).all(1)], bigendian=True), np.eye(4), 1000)
    assert [k for k, _ in big.notes] == ["big_endian"] and big.normals is None


@pytest.mark.parametrize("make, kind", [
    (lambda x: _cloud(x[:0]), "empty_cloud"),
    (lambda x: _cloud(np.full_like(x, np.nan)), "all_invalid"),
    (lambda x: _cloud(x[:, :2], ("x", "y")), "bad_format"),
    (lambda x: _cloud(x[:5]), "too_few_points"),
    (lambda x: _cloud(np.tile(x, (30, 1))), "too_large"),
])
def test_decode_scene_rejections(make, kind):
    xyz = np.random.default_rng(3).normal(size=(40, 3)).astype(np.float32)
    with pytest.raises(InputError) as info:
        decode_scene(make(xyz), np.eye(4), 1000)
    assert info.value.kind == kind and str(info.value)


def test_decode_object_is_centred_and_rotated():
    xyz = np.random.default_rng(4).uniform(0, 1, size=(50, 3)).astype(np.float32) + 5
    t = geometry.transform_from_xyz_rpy([9, 9, 9, 0, 0, np.pi / 2])
    obj, notes = decode_object(_cloud(xyz), t, 1000)
    np.testing.assert_allclose((obj.max(0) + obj.min(0)) / 2, 0, atol=1e-6)
    np.testing.assert_allclose(geometry.box_size(obj), geometry.box_size(xyz)[[1, 0, 2]], atol=1e-5)
    assert notes == []


def test_latest_slot_replaces_and_counts_drops():
    slot = LatestSlot()
    assert slot.put(1) is False and slot.put(2) is True and slot.put(3) is True
    assert slot.dropped == 2 and slot.take(0) == 3 and slot.take(0.01) is None
    got = []
    worker = threading.Thread(target=lambda: got.append(slot.take(5)))
    worker.start()
    time.sleep(0.05)
    slot.close()
    worker.join(2)
    assert got == [None] and not worker.is_alive()


class HeightPredictor:
    """Predictor stand-in: heat = normalised z; suggestions at the highest points."""

    model_id, device, task = "height", "cpu", "placement"

    def predict(self, scene_xyz, object_xyz, num_seeds=None, scene_normals=None, yaw_samples=1, **options):
        self.max_points = options.get("max_points")
        z = scene_xyz[:, 2]
        return SimpleNamespace(heatmap=(z - z.min()) / max(float(np.ptp(z)), 1e-9), inference_ms=1.0)

    def suggest_poses(self, res, scene_xyz, object_xyz, top_k=5, min_distance=0.05, min_score=0.0,
                      start_clearance=None, stats=None, smoothing=0.0):
        order = np.argsort(-res.heatmap)[:top_k]
        return [SimpleNamespace(position=scene_xyz[i] + [0, 0, 0.1], orientation_xyzw=yaw_to_quat_xyzw(0.5),
                                contact_point=scene_xyz[i], score=float(res.heatmap[i]),
                                point_index=int(i), yaw=0.5, approach=np.array([0.0, 0.0, -1.0]))
                for i in order]


def test_pipeline_maps_frames_and_indices_and_passes_the_point_limit():
    """The Predictor does the down-sampling (tests/core/test_predictor_dense.py); the pipeline
    hands it max_scene_points and maps suggestions back to the input frame."""
    rng = np.random.default_rng(5)
    grav = rng.uniform(-1, 1, size=(3000, 3)).astype(np.float32)
    t = geometry.transform_from_xyz_rpy([0.1, 0.2, 0.3, np.pi / 2, 0, 0])  # input z is not up
    xyz_input = geometry.apply_transform(geometry.invert(t), grav)
    scene = decode_scene(_cloud(xyz_input), t, 10**6)
    obj = rng.uniform(-0.05, 0.05, size=(100, 3)).astype(np.float32)
    stand_in = HeightPredictor()
    full = predict_scene(stand_in, scene, obj, PredictSettings(top_k=3, max_scene_points=5000), t)
    assert stand_in.max_points == 5000
    small = predict_scene(stand_in, scene, obj, PredictSettings(top_k=3, max_scene_points=500), t)
    assert stand_in.max_points == 500
    assert full.heat.shape == small.heat.shape == (3000,)
    for out in (full, small):
        best = out.suggestions[0]
        # contact point is the input-frame point at point_index, and the pose is 0.1 m "up" in gravity
        np.testing.assert_allclose(best.contact_point, xyz_input[best.point_index], atol=1e-5)
        up = geometry.apply_transform(t, best.position[None].astype(np.float32))[0] - grav[best.point_index]
        np.testing.assert_allclose(up, [0, 0, 0.1], atol=1e-5)
        rot = t[:3, :3] @ quat_xyzw_to_matrix(best.orientation_xyzw)
        np.testing.assert_allclose(rot, quat_xyzw_to_matrix(yaw_to_quat_xyzw(0.5)), atol=1e-6)
        # the approach (down in gravity) comes back in the input frame too
        np.testing.assert_allclose(t[:3, :3] @ best.approach, [0, 0, -1], atol=1e-9)
    # an output frame of its own: everything is expressed there (gravity -> output)
    to_out = geometry.transform_from_xyz_rpy([1.0, -2.0, 0.5, 0.0, 0.0, 0.7])
    out = predict_scene(stand_in, scene, obj, PredictSettings(top_k=3, max_scene_points=5000), t,
                        to_output=to_out)
    best = out.suggestions[0]
    np.testing.assert_allclose(best.contact_point, geometry.apply_transform(to_out, grav[best.point_index][None])[0],
                               atol=1e-5)
    np.testing.assert_allclose(best.approach, [0, 0, -1], atol=1e-9)      # a yaw keeps down down
    np.testing.assert_allclose(quat_xyzw_to_matrix(best.orientation_xyzw),
                               to_out[:3, :3] @ quat_xyzw_to_matrix(yaw_to_quat_xyzw(0.5)), atol=1e-6)


def test_help_lists_every_parameter_with_its_resolved_value(capsys):
    pytest.importorskip("rclpy")
    from o2o_afford_ros.node_main import main

    assert main(["affordance_node", "--help", "--ros-args", "-p", "task:=fitting"]) == 0
    out = capsys.readouterr().out
    assert 'task = "fitting"' in out and "--ros-args" in out
    assert all(f"  {spec.name} = " in out for spec in params.PARAMS)


def test_o2o_node_hands_its_arguments_to_the_node(capsys):
    pytest.importorskip("rclpy")
    from o2o_core.cli import main

    assert main(["node", "--print-parameters", "--ros-args", "-p", "top_k:=3"]) == 0
    assert "    top_k: 3\n" in capsys.readouterr().out
    assert main(["node", "--print-parameters", "--ros-args", "-p", "task:=juggling"]) == 2
    assert "task must be one of" in capsys.readouterr().err


def test_node_doc_lists_every_parameter():
    doc = (ROOT / "docs" / "node.md").read_text()
    assert all(f"| `{spec.name}` |" in doc for spec in params.PARAMS)


def test_predictor_cache_caches_and_clear_frees_the_model(tmp_path):
    """What the managed node's cleanup relies on: after clear() nothing keeps the model alive."""
    import gc
    import weakref

    from o2o_afford_ros.predictor_cache import PredictorCache
    from o2o_core.benchmarks.inference import TINY
    from o2o_core.benchmarks.random_model import randomised_model
    from o2o_core.models.checkpoint import save_checkpoint

    path, _ = save_checkpoint(tmp_path / "tiny", randomised_model("ours", TINY, "placement", seed=0), {})
    store = PredictorCache()
    pred = store.get("placement", str(path), "cpu", "fp32")
    assert store.get("placement", str(path), "cpu", "fp32") is pred  # cached
    alive = weakref.ref(pred)
    del pred
    gc.collect()
    assert alive() is not None  # the cache holds it
    store.clear()
    gc.collect()
    assert alive() is None


def test_diagnostics_say_whether_the_scores_are_calibrated():
    from o2o_afford_ros.diagnostics import NodeStats, diagnostic_array, score_calibration
    from o2o_core.inference.calibration import Calibration

    calibrated = SimpleNamespace(calibration=Calibration("temperature", {"a": 0.8, "b": -2.0}, 0.1))
    assert score_calibration(calibrated) == "temperature"
    assert score_calibration(SimpleNamespace(calibration=None)) == "none"
    assert score_calibration(None) == ""
    array = diagnostic_array(None, "/n", NodeStats().snapshot(), {"score_calibration": "temperature"})
    assert {kv.key: kv.value for kv in array.status[0].values}["score_calibration"] == "temperature"


def test_stats_report_answer_rate_and_the_answered_clouds_age(monkeypatch):
    from o2o_afford_ros import diagnostics
    from o2o_afford_ros.diagnostics import NodeStats, diagnostic_array

    clock = [100.0]
    monkeypatch.setattr(diagnostics.time, "monotonic", lambda: clock[0])
    stats = NodeStats()
    empty = stats.snapshot()
    assert empty["answer_rate_hz"] == 0.0 and empty["input_age_ms_last"] == -1.0 and empty["since_answer_s"] == -1.0
    for i in range(5):                                   # 10 clouds/s in, 4 answers/s out
        stats.scene_arrived()
        if i % 2 == 0:
            stats.processed(latency_ms=50.0, inference_ms=40.0, input_age_ms=60.0 + i)
        clock[0] += 0.125
    stats.processed(latency_ms=50.0, inference_ms=40.0, input_age_ms=None)   # an unstamped cloud
    snap = stats.snapshot()
    assert snap["input_rate_hz"] == pytest.approx(4 / 0.5)
    assert snap["answer_rate_hz"] == pytest.approx(3 / 0.625)
    assert snap["input_age_ms_last"] == 64.0 and snap["input_age_ms_median"] == 62.0
    assert snap["since_answer_s"] == 0.0
    clock[0] += 6.0                                       # the stream stopped: rates fall to 0
    later = stats.snapshot()
    assert later["answer_rate_hz"] == 0.0 and later["input_rate_hz"] == 0.0
    assert later["since_answer_s"] == pytest.approx(6.0)
    values = {kv.key: kv.value for kv in diagnostic_array(None, "/n", snap, {}).status[0].values}
    assert values["answer_rate_hz"] == "4.80" and values["input_age_ms_last"] == "64.0"
