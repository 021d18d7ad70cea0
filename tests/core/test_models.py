"""The network: module shapes, layer sizes, methods, kernel placement, invariance, overfit, bad inputs."""

import pytest
import torch

from o2o_core.models import METHODS, PRESETS, Preset, build_model
from o2o_core.models.baselines import BoxObjectEncoder, PosNorSceneEncoder, SeedPositionBranch
from o2o_core.models.heads import Critic, ObjectKernelConv
from o2o_core.models.pointnet2 import (
    FeaturePropagation,
    ObjectEncoder,
    SceneEncoder,
    SetAbstraction,
)

#: Model tests use the few-point ``tiny_preset`` (tests/conftest.py) and one torch thread.
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _inputs(preset, b=2, n=None, m=None, q=3, seed=0):
    """Random scene [b, n, 3], normals [b, n, 3], object [b, m, 3] (around x = 3) and query
    rows [b, q]; n and m default to the preset's sizes."""
    n = preset.n_scene if n is None else n
    m = preset.n_object if m is None else m
    g = torch.Generator().manual_seed(seed)
    scene = torch.rand(b, n, 3, generator=g) * torch.tensor([1.0, 0.8, 0.3])
    normals = torch.nn.functional.normalize(torch.randn(b, n, 3, generator=g), dim=-1)
    obj = (torch.rand(b, m, 3, generator=g) - 0.5) * torch.tensor([0.2, 0.1, 0.15]) + 3.0
    query = torch.randint(0, n, (b, q), generator=g)
    return scene, normals, obj, query


def _first_linear_in(seq):
    return next(mod for mod in seq if isinstance(mod, torch.nn.Linear)).in_features


def test_layer_sizes_follow_the_appendix():
    model = build_model("ours", "paper")
    sc, ob = model.scene_encoder, model.object_encoder
    assert [_first_linear_in(sa.mlp) for sa in sc.sa] == [6, 67, 131, 259]        # [3|64|128|256] + xyz
    assert [sa.mlp[-3].out_features for sa in sc.sa] == [64, 128, 256, 512]
    assert [_first_linear_in(fp.mlp) for fp in sc.fp] == [131, 320, 384, 768]
    assert [_first_linear_in(sa.mlp) for sa in ob.sa] == [6, 131, 259]
    assert [_first_linear_in(fp.mlp) for fp in ob.fp] == [131, 384, 512]
    assert [sa.npoint for sa in sc.sa] == [1024, 256, 64, 16] and [sa.radius for sa in sc.sa] == [0.1, 0.2, 0.4, 0.8]
    assert [sa.nsample for sa in sc.sa] == [32] * 4 and [sa.npoint for sa in ob.sa] == [512, 128, None]
    kc = [mod.out_features for mod in model.kernel_conv.mlp if isinstance(mod, torch.nn.Linear)]
    assert _first_linear_in(model.kernel_conv.mlp) == 256 and kc == [128, 128, 128]
    crit = [mod for mod in model.critic.mlp if isinstance(mod, torch.nn.Linear)]
    assert (crit[0].in_features, crit[0].out_features, crit[1].out_features) == (384, 128, 1)
    assert not any(isinstance(mod, torch.nn.BatchNorm1d) for mod in model.critic.modules())
    assert isinstance(model.critic.mlp[1], torch.nn.LeakyReLU)
    assert PRESETS["paper"].n_scene == 10000 and PRESETS["paper"].n_object == 1000 and PRESETS["paper"].n_seeds == 1000


def test_module_shapes(tiny_preset):
    scene, normals, obj, _ = _inputs(tiny_preset)
    sa = SetAbstraction(16, 0.2, 8, [3, 8, 16])
    new_xyz, new_f = sa(scene, scene)
    assert new_xyz.shape == (2, 16, 3) and new_f.shape == (2, 16, 16)
    glob_xyz, glob_f = SetAbstraction(None, None, None, [16, 32])(new_xyz, new_f)
    assert glob_xyz.shape == (2, 1, 3) and glob_f.shape == (2, 1, 32)
    fp = FeaturePropagation([16 + 3, 8])
    assert fp(scene, new_xyz, scene, new_f).shape == (2, tiny_preset.n_scene, 8)
    assert FeaturePropagation([32 + 16, 4])(new_xyz, glob_xyz, new_f, glob_f).shape == (2, 16, 4)
    enc = SceneEncoder(tiny_preset.scene_npoints, tiny_preset.scene_radii, 8, feat_dim=128)
    assert enc(scene).shape == (2, tiny_preset.n_scene, 128)
    f_o, f_g = ObjectEncoder(tiny_preset.object_npoints, tiny_preset.object_radii, 8, feat_dim=64)(obj - 3.0)
    assert f_o.shape == (2, tiny_preset.n_object, 64) and f_g.shape == (2, 64)
    box_o, box_g = BoxObjectEncoder(32)(obj - 3.0)
    assert box_o.shape == (2, 26, 32) and box_g.shape == (2, 32)
    assert PosNorSceneEncoder()(scene, normals).shape == (2, tiny_preset.n_scene, 6)
    assert SeedPositionBranch(16)(scene[:, :5]).shape == (2, 5, 16)
    conv = ObjectKernelConv(10, 20)
    assert conv(torch.randn(2, 5, 7, 10), torch.randn(2, 7, 20)).shape == (2, 5, 128)
    assert Critic(12)(torch.randn(2, 5, 12)).shape == (2, 5)


@pytest.mark.parametrize("method", METHODS)
def test_every_method_runs_forward_and_backward(method, tiny_preset):
    torch.manual_seed(0)
    model = build_model(method, tiny_preset, "placement")
    scene, normals, obj, query = _inputs(tiny_preset)
    logits = model(scene, normals, obj, query)
    assert logits.shape == (2, 3) and torch.isfinite(logits).all()
    torch.nn.functional.binary_cross_entropy_with_logits(logits, torch.ones_like(logits)).backward()
    grads = [p.grad for p in model.parameters() if p.requires_grad]
    assert grads and all(g is not None for g in grads), "every parameter gets a gradient"
    f_s = model.encode_scene(scene, normals)
    f_o, f_g = model.encode_object(obj)
    assert f_s.shape[:2] == (2, tiny_preset.n_scene) and f_o.shape[0] == 2 and f_g.shape == (2, 128)
    model.eval()
    probs, seed_idx, seed_logits = model.heatmap(scene, normals, obj, num_seeds=10, seed_chunk=4)
    assert probs.shape == (2, tiny_preset.n_scene) and seed_idx.shape == seed_logits.shape == (2, 10)
    assert bool(((probs >= 0) & (probs <= 1)).all())
    at_seeds = probs.gather(1, seed_idx)
    assert torch.allclose(at_seeds, torch.sigmoid(seed_logits), atol=1e-5)
    assert torch.allclose(model.heatmap(scene, normals, obj, num_seeds=10, seed_chunk=10)[0], probs, atol=1e-6)
    assert model.config["method"] == method and model.config["preset"]["name"] == "tiny"


def test_small_preset_runs():
    model = build_model("ours", "small", "fitting").eval()
    p = PRESETS["small"]
    scene, normals, obj, query = _inputs(p, b=1)
    assert model(scene, normals, obj, query).shape == (1, 3)


@pytest.mark.parametrize("task", ["placement", "fitting", "pushing", "stacking"])
def test_kernel_sits_at_the_query_point_by_the_task_offset(task, tiny_preset):
    model = build_model("ours", tiny_preset, task)
    _, _, obj, _ = _inputs(tiny_preset)
    seeds = torch.tensor([[[0.3, -0.2, 0.5]], [[1.0, 1.0, 0.0]]])
    kern = model.kernel_at(obj, seeds)                              # [B, 1, m, 3]
    size = obj.max(dim=1).values - obj.min(dim=1).values
    lo, hi = kern.amin(dim=2)[:, 0], kern.amax(dim=2)[:, 0]
    gap = {"placement": 0.01, "fitting": 0.01, "pushing": 0.02, "stacking": 0.0}[task]
    assert torch.allclose(lo[:, 2], seeds[:, 0, 2] + gap, atol=1e-5)       # bottom just above p
    assert torch.allclose(hi - lo, size, atol=1e-5)
    if task == "pushing":   # front (+x) face 10 cm behind p
        assert torch.allclose(hi[:, 0], seeds[:, 0, 0] - 0.1, atol=1e-5)
    else:                   # centred over p in x and y
        assert torch.allclose((lo + hi)[:, :2] / 2, seeds[:, 0, :2], atol=1e-5)


@pytest.mark.parametrize("method", ["ours", "b-posnor", "b-3branch"])
def test_predictions_are_translation_invariant(method, tiny_preset):
    torch.manual_seed(1)
    model = build_model(method, tiny_preset, "pushing").eval()
    scene, normals, obj, query = _inputs(tiny_preset, seed=3)
    with torch.no_grad():
        base = model(scene, normals, obj, query)
        moved = model(scene + torch.tensor([0.7, -1.3, 0.4]), normals, obj + torch.tensor([-2.0, 5.0, 1.0]), query)
    assert torch.allclose(base, moved, atol=1e-4), (base - moved).abs().max()


def test_fifty_step_overfit_drives_the_loss_down(tiny_preset):
    torch.manual_seed(0)
    scene, normals, obj, query = _inputs(tiny_preset, b=8, q=1, seed=5)
    labels = (scene.gather(1, query.unsqueeze(-1).expand(-1, -1, 3))[..., 0] > 0.5).float()   # left/right of the table
    model = build_model("ours", tiny_preset, "placement")
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    losses = []
    for _ in range(50):
        loss = torch.nn.functional.binary_cross_entropy_with_logits(model(scene, normals, obj, query), labels)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    first, last = sum(losses[:5]) / 5, sum(losses[-5:]) / 5
    assert last < 0.3 * first, losses


@pytest.mark.parametrize("bad", ["empty_scene", "nan_scene", "wrong_shape", "inf_object", "empty_object",
                                 "query_range", "query_float", "batch_mismatch", "int_scene"])
def test_bad_inputs_raise_value_error(bad, tiny_preset):
    model = build_model("ours", tiny_preset).eval()
    scene, normals, obj, query = _inputs(tiny_preset)
    if bad == "empty_scene":
        scene = scene[:, :0]
    elif bad == "nan_scene":
        scene[0, 5, 1] = float("nan")
    elif bad == "wrong_shape":
        scene = scene[..., :2]
    elif bad == "inf_object":
        obj[1, 0, 0] = float("inf")
    elif bad == "empty_object":
        obj = obj[:, :0]
    elif bad == "query_range":
        query[0, 0] = tiny_preset.n_scene
    elif bad == "query_float":
        query = query.float()
    elif bad == "batch_mismatch":
        obj = obj[:1]
    elif bad == "int_scene":
        scene = (scene * 100).long()
    with pytest.raises(ValueError):
        model(scene, normals, obj, query)


def test_bad_construction_and_missing_normals(tiny_preset):
    with pytest.raises(ValueError):
        build_model("nope")
    with pytest.raises(ValueError):
        build_model("ours", "huge")
    with pytest.raises(ValueError):
        build_model("ours", tiny_preset, "juggling")
    scene, normals, obj, query = _inputs(tiny_preset)
    with pytest.raises(ValueError, match="normals"):
        build_model("b-posnor", tiny_preset)(scene, None, obj, query)
    assert Preset.from_dict(tiny_preset.to_dict()) == tiny_preset


def test_cuda_forward_matches_cpu(tiny_preset):
    if not torch.cuda.is_available():
        pytest.skip("no CUDA device on this machine: the model's CUDA path runs only where one exists")
    torch.manual_seed(2)
    model = build_model("ours", tiny_preset, "placement").eval()
    inputs = _inputs(tiny_preset, seed=4)
    with torch.no_grad():
        cpu = model(*inputs)
        gpu = model.cuda()(*[t.cuda() for t in inputs])
    assert torch.allclose(gpu.cpu(), cpu, atol=1e-3)


@pytest.mark.parametrize("folded", [False, True])
def test_set_abstraction_inference_form_is_the_same_function(folded, tiny_preset):
    """The split-first-layer / pool-before-ReLU form equals the plain one (float rounding
    aside), with BN folded (pool moves before bias+ReLU) or not (only the split); with
    gradients recorded the plain form runs, bit for bit."""
    from o2o_core.inference.folding import fold_model_batchnorm
    from o2o_core.models.pointnet2 import use_inference_form

    torch.manual_seed(0)
    model = build_model("ours", tiny_preset, "placement").eval()
    for mod in model.modules():                                   # BN statistics away from identity
        if isinstance(mod, torch.nn.BatchNorm1d):
            mod.running_mean.uniform_(-0.2, 0.2)
            mod.running_var.uniform_(0.5, 2.0)
            mod.weight.data.uniform_(-1.5, 1.5)                   # negative scales: no pool reordering
    if folded:
        model = fold_model_batchnorm(model)
    scene, _, obj, _ = _inputs(tiny_preset)
    with torch.no_grad():
        plain = (model.encode_scene(scene, None), *model.encode_object(obj))
        use_inference_form(model)
        fast = (model.encode_scene(scene, None), *model.encode_object(obj))
    for a, b in zip(plain, fast):
        torch.testing.assert_close(b, a, rtol=1e-5, atol=1e-5)
        assert not torch.equal(a, torch.zeros_like(a))
    grad_run = model.encode_object(obj)[0]                        # grad mode: plain form
    use_inference_form(model, False)
    assert torch.equal(grad_run, model.encode_object(obj)[0])
    grad_run.sum().backward()
