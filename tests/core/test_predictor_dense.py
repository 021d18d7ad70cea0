"""The Predictor's dense-scene policy: above max_points, down-sample, then nearest-spread back."""

import numpy as np
import pytest

from o2o_core.benchmarks.inference import TINY
from o2o_core.benchmarks.random_model import calibrate_logits, randomised_model
from o2o_core.benchmarks.scene import mug_cloud, table_scan
from o2o_core.inference import Predictor
from o2o_core.inference.dense import downsample_indices, nearest_sampled


@pytest.fixture(scope="module")
def setup():
    xyz, normals = table_scan(3 * TINY.n_scene, items=3, seed=2, dense=60000)
    obj = mug_cloud(TINY.n_object, seed=2)
    model = randomised_model("ours", TINY, "placement", seed=0)
    calibrate_logits(model, Predictor(model, device="cpu").predict(xyz, obj, scene_normals=normals).seed_logits)
    return Predictor(model, device="cpu"), xyz, normals, obj


def test_dense_scene_is_downsampled_and_spread_to_every_point(setup):
    pred, xyz, normals, obj = setup
    limit = TINY.n_scene
    dense = pred.predict(xyz, obj, scene_normals=normals, max_points=limit)
    rows = downsample_indices(xyz, limit)
    sub = pred.predict(xyz[rows], obj, scene_normals=normals[rows])
    assert dense.downsampled_to == limit and dense.heatmap.shape == (len(xyz),)
    nearest = nearest_sampled(xyz[rows], xyz)
    np.testing.assert_allclose(dense.heatmap, sub.heatmap[nearest], atol=1e-6)
    np.testing.assert_array_equal(dense.applicable, sub.applicable[nearest])
    np.testing.assert_array_equal(dense.seed_index, rows[sub.seed_index])   # into the caller's cloud
    assert "downsample_ms" in dense.timings
    # suggestions index and sit on the caller's points
    for s in pred.suggest_poses(dense, xyz, obj, top_k=3):
        np.testing.assert_allclose(s.contact_point, xyz[s.point_index], atol=1e-6)


def test_a_scene_within_max_points_is_not_touched(setup):
    pred, xyz, normals, obj = setup
    plain = pred.predict(xyz, obj, scene_normals=normals)
    within = pred.predict(xyz, obj, scene_normals=normals, max_points=len(xyz))
    assert within.downsampled_to is None and plain.downsampled_to is None
    np.testing.assert_array_equal(plain.heatmap, within.heatmap)


def test_downsample_indices_are_sorted_and_unique():
    xyz = np.random.default_rng(0).uniform(-1, 1, (500, 3)).astype(np.float32)
    rows = downsample_indices(xyz, 100)
    assert len(rows) == 100 and np.all(np.diff(rows) > 0)
    assert downsample_indices(xyz, 500) is None
    with pytest.raises(ValueError, match="max_points"):
        downsample_indices(xyz, 0)


def test_node_pipeline_reports_the_predictors_downsampling(setup):
    """Through the node's pipeline with the real Predictor: one value per valid input point,
    downsampled_to from the Predictor, suggestions on input points."""
    from o2o_afford_ros.inputs import SceneInput
    from o2o_afford_ros.pipeline import PredictSettings, predict_scene

    pred, xyz, normals, obj = setup
    scene = SceneInput(xyz_input=xyz, xyz=xyz, normals=normals, valid_index=np.arange(len(xyz)),
                       total_points=len(xyz))
    out = predict_scene(pred, scene, obj, PredictSettings(top_k=3, max_scene_points=TINY.n_scene), np.eye(4))
    assert out.heat.shape == (len(xyz),) and out.downsampled_to == TINY.n_scene
    for s in out.suggestions:
        np.testing.assert_allclose(s.contact_point, xyz[s.point_index], atol=1e-5)
