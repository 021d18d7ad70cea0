"""Set-abstraction grouping: kNN (every existing checkpoint) or PointNet++'s ball query.

* the shipped weights (a checkpoint from before the ``grouping`` field) build as kNN and
  predict bit for bit what the code before ball grouping predicted;
* checkpoints record the grouping, and a ball-grouped model comes back as one;
* a ball-grouped model trains (gradients reach every layer), its inference form is the
  same function, its SA levels group by the ball query and do not depend on the FPS
  backend's order;
* the fast exact inference path scores a ball-grouped model as its plain forward does,
  and hands it its clouds in FPS order (a raster-ordered cloud predicts as a shuffled one).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from o2o_core.benchmarks.inference import TINY
from o2o_core.benchmarks.random_model import calibrate_logits, randomised_model
from o2o_core.benchmarks.scene import mug_cloud, table_scan
from o2o_core.models import PRESETS, Preset, build_model
from o2o_core.models.checkpoint import load_checkpoint, save_checkpoint, shipped_weights_path
from o2o_core.models.layers import apply_pointwise_max
from o2o_core.models.pointnet2 import SetAbstraction, use_inference_form
from o2o_core.ops import ball_query, farthest_point_sample, gather_points, group_points, knn

pytestmark = pytest.mark.usefixtures("one_torch_thread")

#: The inference benchmark's tiny sizes with ball grouping (radii of the ball presets).
TINY_BALL = dataclasses.replace(TINY, name="tiny-ball", grouping="ball",
                                scene_radii=PRESETS["small-ball"].scene_radii,
                                object_radii=PRESETS["small-ball"].object_radii)


def _scan(n, m, seed=1):
    xyz, normals = table_scan(n, items=3, seed=seed, dense=40000)
    return xyz, normals, mug_cloud(m, seed=seed)


# ---------------------------------------------------------------- the code before, frozen
def _group_before(self, xyz):
    """Grouping before ball query existed: FPS centres, k nearest, clipped to the radius."""
    new_xyz = gather_points(xyz, farthest_point_sample(xyz, self.npoint))
    dist, idx = knn(new_xyz, xyz, self.nsample)
    outside = dist > float(self.radius)
    outside[..., 0] = False
    return new_xyz, torch.where(outside, idx[..., :1].expand_as(idx), idx)


def _forward_before(self, xyz, feats):
    if self.npoint is None:
        new_xyz = xyz.new_zeros(xyz.shape[0], 1, 3)
        grouped = torch.cat([xyz, feats], dim=-1).unsqueeze(1)
    else:
        new_xyz, idx = _group_before(self, xyz)
        grouped = group_points(torch.cat([xyz, feats], dim=-1), idx)
        grouped[..., :3] -= new_xyz.unsqueeze(2)
    return new_xyz, apply_pointwise_max(self.mlp, grouped, dim=2)


def test_shipped_weights_are_knn_and_predict_as_before(monkeypatch):
    path = shipped_weights_path("placement")
    if not path.exists():
        pytest.skip("no shipped placement weights in this checkout")
    stored = json.loads(path.with_suffix(".json").read_text())["config"]["preset"]
    assert "grouping" not in stored                      # a checkpoint from before the field
    model, _ = load_checkpoint(path)
    assert model.preset.grouping == "knn" and model.config["preset"]["grouping"] == "knn"
    p = model.preset
    xyz, normals, obj = _scan(p.n_scene, p.n_object)
    args = (torch.from_numpy(xyz)[None], torch.from_numpy(normals)[None], torch.from_numpy(obj)[None],
            torch.arange(0, p.n_scene, 37)[None])
    with torch.no_grad():
        now = model(*args)
        use_inference_form(model)
        now_inference = model.encode_scene(args[0])
        use_inference_form(model, False)
        with monkeypatch.context() as patch:
            patch.setattr(SetAbstraction, "forward", _forward_before)
            before = model(*args)
        with monkeypatch.context() as patch:             # the inference form's grouping too
            patch.setattr(SetAbstraction, "group", _group_before)
            use_inference_form(model)
            before_inference = model.encode_scene(args[0])
    assert torch.equal(now, before)
    assert torch.equal(now_inference, before_inference)


def test_presets_record_the_grouping_and_old_dicts_read_as_knn(tmp_path):
    for name in ("paper", "small"):                      # existing presets keep their defaults
        assert PRESETS[name].grouping == "knn"
    old = PRESETS["small"].to_dict()
    del old["grouping"]
    assert Preset.from_dict(old) == PRESETS["small"]
    with pytest.raises(ValueError, match="grouping"):
        dataclasses.replace(TINY, grouping="radius")
    model = build_model("ours", TINY_BALL, "fitting")
    _, meta_path = save_checkpoint(tmp_path / "ball", model)
    assert json.loads(meta_path.read_text())["config"]["preset"]["grouping"] == "ball"
    loaded, _ = load_checkpoint(meta_path)
    assert loaded.preset == TINY_BALL
    assert {m.grouping for m in loaded.modules() if isinstance(m, SetAbstraction)} == {"ball"}


def test_ball_levels_group_by_the_ball_query():
    model = build_model("ours", TINY_BALL, "placement").eval()
    xyz = torch.from_numpy(_scan(TINY.n_scene, TINY.n_object)[0])[None]
    sa = model.scene_encoder.sa[0]
    new_xyz, idx = sa.group(xyz)
    centres = farthest_point_sample(xyz, sa.npoint).sort(dim=-1).values
    assert torch.equal(new_xyz, gather_points(xyz, centres))
    assert torch.equal(idx, ball_query(new_xyz, xyz, sa.radius, sa.nsample))
    knn_sa = build_model("ours", TINY, "placement").scene_encoder.sa[0]
    assert not torch.equal(knn_sa.group(xyz)[1], idx)


def test_ball_model_does_not_depend_on_the_fps_backend(monkeypatch):
    """The backends give the same centres in different orders (open3d: ascending); the ball
    levels sort them, so the next level's first-k pick is the same."""
    from o2o_core.ops import fps

    model = build_model("ours", TINY_BALL, "placement").eval()
    xyz, normals, obj = _scan(TINY.n_scene, TINY.n_object, seed=3)
    args = (torch.from_numpy(xyz)[None], None, torch.from_numpy(obj)[None], torch.arange(0, TINY.n_scene, 9)[None])
    real = fps.farthest_point_sample
    with torch.no_grad():
        fps_order = model(*args)
        with monkeypatch.context() as patch:           # a backend returning a shuffled order of the same set
            def shuffled(x, k, *a, **kw):
                idx = real(x, k, *a, **kw)
                return idx[:, torch.randperm(idx.shape[1], generator=torch.Generator().manual_seed(k))]
            patch.setattr("o2o_core.models.pointnet2.farthest_point_sample", shuffled)
            other_order = model(*args)
    assert torch.equal(fps_order, other_order)


def test_ball_model_trains_and_its_inference_form_is_the_same_function():
    torch.manual_seed(0)
    model = build_model("ours", TINY_BALL, "placement")
    xyz, normals, obj = _scan(TINY.n_scene, TINY.n_object, seed=2)
    scene = torch.from_numpy(xyz)[None].repeat(2, 1, 1)
    objects = torch.from_numpy(np.stack([obj, mug_cloud(TINY.n_object, seed=5)]))
    query = torch.tensor([[3, 50, 400], [7, 90, 200]])
    logits = model(scene, None, objects, query)
    torch.nn.functional.binary_cross_entropy_with_logits(logits, torch.ones_like(logits)).backward()
    dead = [n for n, p in model.named_parameters() if p.grad is None or not bool(p.grad.abs().sum() > 0)]
    assert not dead, dead[:3]
    model.eval()
    with torch.no_grad():
        plain = (model.encode_scene(scene), *model.encode_object(objects))
        use_inference_form(model)
        fast = (model.encode_scene(scene), *model.encode_object(objects))
    for a, b in zip(plain, fast):
        torch.testing.assert_close(b, a, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("method", ["ours", "b-bbox"])
@pytest.mark.parametrize("knn_mode", ["auto", "kdtree", "brute"])
def test_fast_inference_scores_a_ball_model_as_its_forward(method, knn_mode):
    """Predictor (folded BN, inference-form encoders, fast Conv_object) == the plain model."""
    from o2o_core.inference import Predictor

    xyz, normals, obj = _scan(TINY.n_scene, TINY.n_object, seed=1)
    model = randomised_model(method, TINY_BALL, "placement", seed=0)
    pred = Predictor(model, device="cpu", seed_chunk=5, knn=knn_mode)
    calibrate_logits(model, pred.predict(xyz, obj, scene_normals=normals).seed_logits)
    pred = Predictor(model, device="cpu", seed_chunk=5, knn=knn_mode)        # it copies the weights
    fast = pred.predict(xyz, obj, scene_normals=normals)
    ref = pred.predict(xyz, obj, scene_normals=normals, reference=True)
    assert fast.seed_logits.std() > 0.5
    np.testing.assert_allclose(fast.seed_logits, ref.seed_logits, atol=5e-4, rtol=1e-4)
    # the original model (unfolded, plain SA form), fed the clouds in the FPS order the
    # Predictor hands a ball-grouped model (test_predictor_hands_a_ball_model_its_clouds_in_fps_order)
    rows = farthest_point_sample(torch.from_numpy(xyz)[None], len(xyz))[0].numpy()
    obj_rows = farthest_point_sample(torch.from_numpy(obj)[None], len(obj))[0].numpy()
    query = np.argsort(rows)[fast.seed_index]
    with torch.no_grad():
        logits = model.eval()(torch.from_numpy(xyz[rows])[None], torch.from_numpy(normals[rows])[None],
                              torch.from_numpy(obj[obj_rows])[None], torch.from_numpy(query)[None])[0]
    np.testing.assert_allclose(fast.seed_logits[0], logits.numpy(), atol=5e-4, rtol=1e-4)
    knn_model = randomised_model(method, TINY, "placement", seed=0)          # the grouping matters
    with torch.no_grad():
        other = knn_model.eval()(torch.from_numpy(xyz[rows])[None], torch.from_numpy(normals[rows])[None],
                                 torch.from_numpy(obj[obj_rows])[None], torch.from_numpy(query)[None])[0]
    assert np.abs(other.numpy() - logits.numpy()).max() > 0.1


def test_predictor_hands_a_ball_model_its_clouds_in_fps_order():
    """A ball query fills each ball with the first points in index order, so the Predictor
    reorders a cloud of at most the preset's size into FPS order (the order of the training
    scans).  A cloud in raster-like order (sorted by height, as a camera's rows) and the same
    cloud shuffled (point 0 kept first, where FPS starts) must then predict the same; a
    Predictor that passed the clouds through as given would not (checked below on the
    model's own forward)."""
    from o2o_core.inference import Predictor

    xyz, normals, obj = _scan(TINY.n_scene, TINY.n_object, seed=3)
    rows = np.argsort(-xyz[:, 2], kind="stable")                          # top rows first
    xyz, normals = xyz[rows], normals[rows]
    rng = np.random.default_rng(0)
    perm = np.concatenate([[0], 1 + rng.permutation(len(xyz) - 1)])
    obj_perm = np.concatenate([[0], 1 + rng.permutation(len(obj) - 1)])
    model = randomised_model("ours", TINY_BALL, "placement", seed=0)
    pred = Predictor(model, device="cpu", seed_chunk=5)
    calibrate_logits(model, pred.predict(xyz, obj, scene_normals=normals).seed_logits)
    pred = Predictor(model, device="cpu", seed_chunk=5)
    a = pred.predict(xyz, obj, scene_normals=normals)
    b = pred.predict(xyz[perm], obj[obj_perm], scene_normals=normals[perm])
    assert a.seed_logits.std() > 0.5
    np.testing.assert_array_equal(perm[b.seed_index], a.seed_index)      # the same scene points
    np.testing.assert_allclose(b.seed_logits, a.seed_logits, atol=1e-5, rtol=1e-5)
    np.testing.assert_allclose(b.heatmap, a.heatmap[perm], atol=1e-5, rtol=1e-5)
    # the borderline: the plain model on the two orders as given differs, so the equality
    # above is the Predictor's doing
    query = torch.from_numpy(a.seed_index[:32])[None]
    inv = np.argsort(perm)
    with torch.no_grad():
        given = model.eval()(torch.from_numpy(xyz)[None], torch.from_numpy(normals)[None],
                             torch.from_numpy(obj)[None], query)[0]
        shuffled = model(torch.from_numpy(xyz[perm])[None], torch.from_numpy(normals[perm])[None],
                         torch.from_numpy(obj[obj_perm])[None], torch.from_numpy(inv[a.seed_index[:32]])[None])[0]
    assert np.abs(given.numpy() - shuffled.numpy()).max() > 1e-3          # 100 x the tolerance above
