"""Predictor: fast path == reference, yaw search == loop over yaws, input validation, masks."""

import numpy as np
import pytest
import torch

from o2o_core.benchmarks.inference import TINY
from o2o_core.benchmarks.random_model import calibrate_logits, randomised_model
from o2o_core.benchmarks.scene import mug_cloud, table_scan
from o2o_core.inference import Predictor
from o2o_core.inference.yaw import rotate_about_z, yaw_grid


@pytest.fixture(scope="module")
def scene():
    xyz, normals = table_scan(TINY.n_scene, items=3, seed=1, dense=60000)
    return xyz, normals, mug_cloud(TINY.n_object, seed=1)


def _predictor(method="ours", dtype="fp32", task="placement", scene=None, seed=0):
    model = randomised_model(method, TINY, task, seed=seed)
    pred = Predictor(model, device="cpu", dtype=dtype, seed_chunk=5)
    if scene is not None:  # spread the logits so probability differences are meaningful
        calibrate_logits(model, pred.predict(scene[0], scene[2], scene_normals=scene[1]).seed_logits)
        pred = Predictor(model, device="cpu", dtype=dtype, seed_chunk=5)   # it copies the weights
    return pred


@pytest.mark.parametrize("method", ["ours", "b-posnor", "b-bbox", "ablated", "b-3branch"])
def test_fast_path_equals_reference_and_model(scene, method):
    xyz, normals, obj = scene
    pred = _predictor(method, scene=scene)
    fast = pred.predict(xyz, obj, scene_normals=normals)
    ref = pred.predict(xyz, obj, scene_normals=normals, reference=True)
    assert fast.heatmap.std() > 0.05, "calibrated random model should give a spread heatmap"
    np.testing.assert_allclose(fast.seed_logits, ref.seed_logits, atol=2e-4, rtol=1e-4)
    np.testing.assert_allclose(fast.heatmap, ref.heatmap, atol=1e-4, rtol=0)
    np.testing.assert_array_equal(fast.seed_index, ref.seed_index)
    # ... and the network's own forward (different 3-NN code, unfolded BN) agrees too.
    with torch.no_grad():
        logits = pred.model(torch.from_numpy(xyz)[None], torch.from_numpy(normals)[None],
                            torch.from_numpy(obj)[None], torch.from_numpy(fast.seed_index)[None])[0]
    np.testing.assert_allclose(fast.seed_logits[0], logits.numpy(), atol=2e-4, rtol=1e-4)


def test_brute_force_block_path_equals_kdtree_path(scene):
    """The CUDA path's per-block brute-force 3-NN, run on CPU, gives the same result."""
    xyz, normals, obj = scene
    pred = _predictor(scene=scene)
    kdtree = Predictor(pred.model, device="cpu", seed_chunk=5, knn="kdtree")
    brute = Predictor(pred.model, device="cpu", seed_chunk=7, knn="brute")
    a = kdtree.predict(xyz, obj, scene_normals=normals, yaw_samples=2)
    b = brute.predict(xyz, obj, scene_normals=normals, yaw_samples=2)
    np.testing.assert_allclose(a.seed_logits, b.seed_logits, atol=1e-5, rtol=1e-5)


def test_native_path_equals_kdtree_path(scene):
    """The native kernels (C 3-NN + fused first layer / max-pool) agree with the torch path.

    The 3-NN is bit-identical (test_native_kernels.py); the fused first layer sums in
    another order, so logits agree to float rounding, as the fast path does with the reference.
    """
    from o2o_core import native

    if native.load() is None:
        pytest.skip("the native kernels do not build here (no C compiler); the k-d tree path is the default")
    xyz, normals, obj = scene
    pred = _predictor(scene=scene)
    out = {}
    for dtype in ("fp32", "bf16"):
        for knn in ("native", "kdtree"):
            p = Predictor(pred.model, device="cpu", dtype=dtype, seed_chunk=5, knn=knn)
            out[dtype, knn] = p.predict(xyz, obj, scene_normals=normals, yaw_samples=3)
    a, b = out["fp32", "native"], out["fp32", "kdtree"]
    np.testing.assert_array_equal(a.seed_index, b.seed_index)
    np.testing.assert_allclose(a.seed_logits, b.seed_logits, atol=1e-4, rtol=1e-4)
    # bf16 rounds differently in each path (native: bf16 scene half, separate bias pass), so
    # both are held to the bf16 path's own standard against fp32 (test_bf16_path_close_to_fp32).
    for knn in ("native", "kdtree"):
        bf = out["bf16", knn]
        assert np.abs(bf.heatmap - a.heatmap).max() < 0.1, knn
        assert np.corrcoef(bf.heatmap, a.heatmap)[0, 1] > 0.99, knn


def test_fast_path_on_random_clouds():
    gen = np.random.default_rng(3)
    xyz = gen.uniform(-0.5, 0.5, (TINY.n_scene, 3)).astype(np.float32)
    obj = gen.normal(0, 0.05, (TINY.n_object, 3)).astype(np.float32)
    pred = _predictor(seed=4)
    fast = pred.predict(xyz, obj)
    ref = pred.predict(xyz, obj, reference=True)
    np.testing.assert_allclose(fast.seed_logits, ref.seed_logits, atol=2e-4, rtol=1e-4)
    np.testing.assert_allclose(fast.heatmap, ref.heatmap, atol=1e-4, rtol=0)


def test_yaw_search_equals_loop_over_yaws(scene):
    xyz, normals, obj = scene
    pred = _predictor(scene=scene)
    yaws = yaw_grid(4)
    res = pred.predict(xyz, obj, scene_normals=normals, yaw_samples=4)
    assert res.seed_scores.shape == (len(res.seed_index), 4)
    turned = rotate_about_z(torch.from_numpy(obj), torch.from_numpy(yaws)).numpy()
    singles = [pred.predict(xyz, turned[y], scene_normals=normals) for y in range(4)]
    per_yaw = np.stack([s.seed_scores for s in singles], axis=1)           # [k, Y]
    np.testing.assert_allclose(res.seed_scores, per_yaw, atol=1e-4, rtol=0)
    np.testing.assert_allclose(res.heatmap, np.max([s.heatmap for s in singles], axis=0), atol=1e-4, rtol=0)
    np.testing.assert_array_equal(res.best_scores, res.seed_scores.max(axis=1))
    clear = np.sort(per_yaw, axis=1)[:, -1] - np.sort(per_yaw, axis=1)[:, -2] > 1e-3
    np.testing.assert_array_equal(res.best_yaw[clear], yaws[per_yaw.argmax(axis=1)][clear])
    assert singles[0].seed_scores.shape == (len(res.seed_index),)


def test_rotate_about_z_keeps_centre_and_yaw0():
    obj = torch.from_numpy(mug_cloud(50))
    out = rotate_about_z(obj + 1.0, torch.tensor([0.0, np.pi / 2, np.pi]))
    assert torch.equal(out[0], obj + 1.0)
    np.testing.assert_allclose(out[2, :, :2] - 1.0, -(obj[:, :2]).numpy(), atol=1e-6)
    np.testing.assert_allclose(out[1, :, 0] - 1.0, -obj[:, 1].numpy(), atol=1e-6)


def test_bf16_path_close_to_fp32(scene):
    xyz, normals, obj = scene
    pred = _predictor(scene=scene)
    bf = Predictor(pred.model, device="cpu", dtype="bf16")
    a = pred.predict(xyz, obj, scene_normals=normals)
    b = bf.predict(xyz, obj, scene_normals=normals)
    assert np.abs(a.heatmap - b.heatmap).max() < 0.1
    assert np.corrcoef(a.heatmap, b.heatmap)[0, 1] > 0.99


def test_masks_zero_non_applicable_and_estimated_normals(scene):
    xyz, normals, obj = scene
    pred = _predictor("ours", task="stacking", seed=2)
    res = pred.predict(xyz, obj)                                  # normals estimated
    from o2o_core.inference.normals import estimate_normals
    from o2o_core.tasks import estimate_ground

    ground = estimate_ground(xyz, estimate_normals(xyz, sensor_origin=(0.0, 0.0, 0.0)))
    assert 0 < ground.sum() < len(ground)
    np.testing.assert_array_equal(res.applicable, ground)
    assert (res.heatmap[~ground] == 0).all() and (res.heatmap[ground] > 0).all()
    assert ((res.heatmap >= 0) & (res.heatmap <= 1)).all()


@pytest.mark.parametrize("scene_xyz, object_xyz, match", [
    (np.zeros((0, 3)), np.zeros((5, 3)), "scene_xyz is empty"),
    (np.zeros((10, 3)), np.zeros((0, 3)), "object_xyz is empty"),
    (np.zeros((10, 2)), np.zeros((5, 3)), "shape"),
    (np.array([[0, 0, 0], [1, 0, 0], [np.nan, 0, 0], [0, 1, 0]]), np.zeros((5, 3)), "NaN"),
    (np.zeros((10, 3)), np.full((5, 3), np.inf), "NaN or infinite"),
    (np.zeros((2, 3)), np.zeros((5, 3)), "at least 3"),
    (np.array([["a", "b", "c"]] * 4), np.zeros((5, 3)), "numbers"),
])
def test_bad_inputs_raise_value_error(scene_xyz, object_xyz, match):
    pred = _predictor()
    with pytest.raises(ValueError, match=match):
        pred.predict(scene_xyz, object_xyz)


def test_bad_arguments_raise_value_error(scene):
    xyz, normals, obj = scene
    pred = _predictor()
    for kwargs, match in [({"yaw_samples": 0}, "yaw_samples"), ({"num_seeds": 0}, "num_seeds"),
                          ({"scene_normals": normals[:-1]}, "rows"),
                          ({"scene_normals": np.zeros_like(normals)}, "zero-length")]:
        with pytest.raises(ValueError, match=match):
            pred.predict(xyz, obj, **kwargs)
    with pytest.raises(ValueError, match="dtype"):
        Predictor(pred.model, device="cpu", dtype="fp16")


def test_from_checkpoint_and_default(tmp_path):
    from o2o_core.models.checkpoint import save_checkpoint

    model = randomised_model("ours", TINY, "pushing", seed=5)
    save_checkpoint(tmp_path / "ckpt", model, extra={})
    pred = Predictor.from_checkpoint(tmp_path / "ckpt.safetensors", device="cpu")
    assert pred.task == "pushing" and len(pred.model_id) == 16 and pred.device.type == "cpu"
    xyz, _ = table_scan(TINY.n_scene, items=2, seed=2, dense=40000)
    obj = mug_cloud(TINY.n_object)
    a = pred.predict(xyz, obj)
    b = Predictor(model, device="cpu").predict(xyz, obj)
    np.testing.assert_array_equal(a.heatmap, b.heatmap)
    with pytest.raises(ValueError, match="unknown task"):
        Predictor.default("juggling")


def test_dense_scene_is_encoded_at_the_trained_density():
    """A scene denser than the preset's n_scene is encoded on its FPS subset of n_scene points;
    every input point still gets a score, and the subset points score exactly as if the
    subset had been given (the model sees the density it was trained at)."""
    from o2o_core.ops import farthest_point_sample

    xyz, normals = table_scan(4 * TINY.n_scene, items=3, seed=2, dense=60000)
    obj = mug_cloud(3 * TINY.n_object, seed=2)
    pred = _predictor()
    dense = pred.predict(xyz, obj, scene_normals=normals)
    rows = farthest_point_sample(torch.from_numpy(xyz)[None], TINY.n_scene)[0].numpy()
    obj_rows = farthest_point_sample(torch.from_numpy(obj)[None], TINY.n_object)[0].numpy()
    sub = pred.predict(xyz[rows], obj[obj_rows], scene_normals=normals[rows])
    assert dense.heatmap.shape == (len(xyz),)
    np.testing.assert_array_equal(dense.seed_index, rows[sub.seed_index])
    np.testing.assert_allclose(dense.seed_logits, sub.seed_logits, atol=1e-5, rtol=1e-5)
    np.testing.assert_allclose(dense.heatmap[rows], sub.heatmap, atol=1e-5, rtol=0)
