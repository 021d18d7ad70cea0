"""The faster training step computes exactly what the step before it computed.

Frozen copies of the code before the change are the references, and every comparison is
bit for bit (``torch.equal``), gradients included:

* the k-d tree kNN queried with ``workers=-1`` and distances gathered by advanced indexing
  (now: one thread below ``KDTREE_THREADED_MIN_QUERIES`` queries, ``gather_points``); the
  tree and its query are the same, so neighbours are identical, ties included;
* a set abstraction that gathers positions and features separately and concatenates
  ``[x_k - c; f_k]`` (now: one gather of ``[x; f]``, the centre subtracted in place);
* the MLP + max-pool of the set abstractions and of Conv_object with the last ReLU on every
  point (now: after the pool, :func:`~o2o_core.models.layers.apply_pointwise_max`);
* Adam's per-tensor loop (now: ``foreach=True``, as ``o2o train`` builds it).
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
import torch

from o2o_core.methods import METHODS
from o2o_core.models import build_model, heads
from o2o_core.models.heads import ObjectKernelConv
from o2o_core.models.layers import apply_pointwise, apply_pointwise_max, shared_mlp
from o2o_core.models.pointnet2 import SetAbstraction
from o2o_core.ops import (
    farthest_point_sample,
    gather_points,
    group_points,
    knn,
    nearest_in_radius,
    neighbors,
)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


# ---------------------------------------------------------------- frozen references
def _knn_kdtree_before(query, ref, k):
    from scipy.spatial import cKDTree

    q_np, r_np = query.detach().cpu().double().numpy(), ref.detach().cpu().double().numpy()
    out = np.empty((query.shape[0], query.shape[1], k), dtype=np.int64)
    for b in range(query.shape[0]):
        _, ii = cKDTree(r_np[b]).query(q_np[b], k=k, workers=-1)
        out[b] = ii.reshape(query.shape[1], k)
    return torch.from_numpy(out)


def _knn_before(query, ref, k, backend="auto"):
    k_eff = min(k, ref.shape[1])
    with torch.no_grad():
        if neighbors._choose(query, ref, backend) == "kdtree":
            idx = _knn_kdtree_before(query, ref, k_eff)
        else:
            idx = neighbors._knn_brute(query.float(), ref.float(), k_eff)
        if k_eff < k:
            idx = torch.cat([idx, idx[..., -1:].expand(*idx.shape[:-1], k - k_eff)], dim=-1)
        rows = torch.arange(ref.shape[0]).view(-1, 1, 1)
        dist = (query.detach().unsqueeze(2) - ref.detach()[rows, idx]).norm(dim=-1)
    return dist, idx


def _pointwise_max_before(mlp, x, dim):
    return apply_pointwise(mlp, x).max(dim=dim).values


def _set_abstraction_before(self, xyz, feats):
    if self.npoint is None:
        new_xyz = xyz.new_zeros(xyz.shape[0], 1, 3)
        grouped = torch.cat([xyz, feats], dim=-1).unsqueeze(1)
    else:
        new_xyz = gather_points(xyz, farthest_point_sample(xyz, self.npoint))
        idx = nearest_in_radius(new_xyz, xyz, self.radius, self.nsample)
        rel = group_points(xyz, idx) - new_xyz.unsqueeze(2)
        grouped = torch.cat([rel, group_points(feats, idx)], dim=-1)
    return new_xyz, _pointwise_max_before(self.mlp, grouped, 2)


@contextlib.contextmanager
def _code_before(monkeypatch):
    with monkeypatch.context() as patch:
        patch.setattr(SetAbstraction, "forward", _set_abstraction_before)
        patch.setattr(heads, "apply_pointwise_max", _pointwise_max_before)
        patch.setattr(neighbors, "_knn_kdtree", _knn_kdtree_before)
        yield


# ---------------------------------------------------------------- kNN
def _ties_lattice(b):
    """Lattice points and queries at cell centres and on lattice points: exact distance ties."""
    axis = torch.arange(6, dtype=torch.float32) * 0.125
    grid = torch.stack(torch.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    queries = torch.cat([grid[:40] + 0.0625, grid[::7]])
    return queries.expand(b, -1, -1).contiguous(), grid.expand(b, -1, -1).contiguous()


def _cases():
    g = torch.Generator().manual_seed(3)
    dup_ref = torch.rand(2, 300, 3, generator=g)
    dup_ref[:, 150:] = dup_ref[:, :150]                          # every point twice
    dup_query = torch.cat([dup_ref[:, :100], torch.rand(2, 100, 3, generator=g)], dim=1)
    yield "duplicates", dup_query, dup_ref, 16
    yield "ties", *_ties_lattice(2), 8
    yield "fewer points than k", torch.rand(3, 40, 3, generator=g), torch.rand(3, 2, 3, generator=g), 3
    yield "batch of 1", torch.rand(1, 500, 3, generator=g), torch.rand(1, 400, 3, generator=g), 3


@pytest.mark.parametrize("threaded", [False, True])
@pytest.mark.parametrize("backend", ["kdtree", "auto"])
def test_knn_equals_the_code_before_on_borderline_inputs(backend, threaded, monkeypatch):
    if threaded:                        # the workers=-1 branch must give the same neighbours too
        monkeypatch.setattr(neighbors, "KDTREE_THREADED_MIN_QUERIES", 1)
    for name, query, ref, k in _cases():
        dist, idx = knn(query, ref, k, backend=backend)
        dist0, idx0 = _knn_before(query, ref, k, backend=backend)
        assert torch.equal(idx, idx0), name
        assert torch.equal(dist, dist0), name
        radius = float(dist0[..., k // 2].median())
        got = nearest_in_radius(query, ref, radius, k, backend=backend)
        outside = dist0 > radius
        outside[..., 0] = False
        assert torch.equal(got, torch.where(outside, idx0[..., :1].expand_as(idx0), idx0)), name


def test_knn_one_thread_is_used_below_the_threshold(monkeypatch):
    """The small problems of a training step query on the calling thread."""
    import scipy.spatial

    seen, real = [], scipy.spatial.cKDTree

    class Tree:
        def __init__(self, points):
            self.tree = real(points)

        def query(self, x, k, workers):
            seen.append(workers)
            return self.tree.query(x, k=k, workers=workers)

    monkeypatch.setattr(scipy.spatial, "cKDTree", Tree)
    knn(torch.rand(2, 1024, 3), torch.rand(2, 256, 3), 3, backend="kdtree")
    monkeypatch.setattr(neighbors, "KDTREE_THREADED_MIN_QUERIES", 1024)
    knn(torch.rand(1, 1024, 3), torch.rand(1, 256, 3), 3, backend="kdtree")
    assert seen == [1, 1, -1]


# ---------------------------------------------------------------- ReLU after the max-pool
def _run_with_grads(module, inputs, run):
    module.zero_grad(set_to_none=True)
    inputs = [x.detach().clone().requires_grad_(x.is_floating_point()) for x in inputs]
    out = run(module, *inputs)
    (out * torch.linspace(-1, 1, out.numel()).reshape(out.shape)).sum().backward()
    grads = {n: p.grad.detach().clone() for n, p in module.named_parameters()}
    grads.update({f"input{i}": x.grad.detach().clone() for i, x in enumerate(inputs) if x.grad is not None})
    return out.detach(), grads


def _assert_same_function(module, inputs, run, monkeypatch):
    """Train and eval mode: output and every gradient bit for bit as the frozen code."""
    state = {k: v.clone() for k, v in module.state_dict().items()}
    for train in (True, False):
        module.load_state_dict(state)
        new = _run_with_grads(module.train(train), inputs, run)
        module.load_state_dict(state)
        with _code_before(monkeypatch):
            old = _run_with_grads(module.train(train), inputs, run)
        assert torch.equal(new[0], old[0]), f"output, train={train}"
        assert new[1].keys() == old[1].keys()
        for name in old[1]:
            assert torch.equal(new[1][name], old[1][name]), f"grad {name}, train={train}"


def _bn_away_from_identity(module, seed=0):
    g = torch.Generator().manual_seed(seed)
    for mod in module.modules():
        if isinstance(mod, torch.nn.BatchNorm1d):
            mod.running_mean.copy_(torch.rand(mod.num_features, generator=g) * 0.4 - 0.2)
            mod.running_var.copy_(torch.rand(mod.num_features, generator=g) + 0.5)


def test_relu_after_the_pool_on_ties_and_non_positive_maxima():
    """Tied maxima (duplicate rows) go to the same entry; all-negative columns get no gradient."""
    torch.manual_seed(0)
    mlp = shared_mlp([5, 8, 6])
    x = torch.randn(2, 3, 7, 5)
    x[:, :, 4:] = x[:, :, :3]                        # rows 4-6 duplicate rows 0-2: tied maxima
    x[1, 2] = x[1, 2, :1]                            # a whole neighbourhood of one repeated row
    for bias in (0.0, -50.0):                        # -50: every pre-activation negative somewhere
        mlp.bn1.bias.data.fill_(bias)
        for train in (True, False):
            mlp.train(train)
            outs = []
            for pool in (apply_pointwise_max, _pointwise_max_before):
                mlp.zero_grad(set_to_none=True)
                xi = x.clone().requires_grad_()
                out = pool(mlp, xi, 2)
                (out * torch.linspace(-1, 1, out.numel()).reshape(out.shape)).sum().backward()
                outs.append((out.detach(), xi.grad, [p.grad.clone() for p in mlp.parameters()]))
            (a, ga, pa), (b, gb, pb) = outs
            assert torch.equal(a, b) and torch.equal(ga, gb)
            assert all(torch.equal(u, v) for u, v in zip(pa, pb))
    assert bool((a == 0).any())                      # the negative case was reached


def test_apply_pointwise_max_without_a_trailing_relu_is_the_plain_pool():
    mlp = torch.nn.Sequential(torch.nn.Linear(4, 3))
    x = torch.randn(2, 5, 4)
    assert torch.equal(apply_pointwise_max(mlp, x, 1), apply_pointwise(mlp, x).max(dim=1).values)


@pytest.mark.parametrize("b,n,nsample,dup", [(2, 200, 16, 0), (2, 60, 16, 20), (1, 12, 16, 0), (3, 40, 8, 39)])
@pytest.mark.parametrize("npoint,width", [(8, 64), (None, 64), (8, 3)])
def test_set_abstraction_equals_the_code_before(b, n, nsample, dup, npoint, width, monkeypatch):
    """Duplicate points (ties in the ball and in the max-pool), fewer points than nsample
    (repeated nearest points), a batch of 1, one point repeated; a global level."""
    torch.manual_seed(n)
    sa = SetAbstraction(npoint=npoint, radius=0.3, nsample=nsample, mlp=[width, 64, 64, 128])
    _bn_away_from_identity(sa)
    xyz = torch.rand(b, n, 3) - 0.5
    feats = torch.randn(b, n, width)
    if dup:
        src = slice(0, 1) if dup == n - 1 else slice(0, dup)
        xyz[:, -dup:], feats[:, -dup:] = xyz[:, src], feats[:, src]
    _assert_same_function(sa, [xyz, feats], lambda m, x, f: m(x, f)[1], monkeypatch)


@pytest.mark.parametrize("form", ["shared", "per-seed"])
def test_kernel_conv_equals_the_code_before(form, monkeypatch):
    torch.manual_seed(1)
    conv = ObjectKernelConv(scene_dim=24, object_dim=16, widths=(32, 32, 32))
    _bn_away_from_identity(conv)
    b, q, m = 3, 4, 10
    objects = torch.randn(*((b, m, 16) if form == "shared" else (b, q, m, 16)))
    objects[0, :3] = objects[0, 3:6]                 # repeated kernel points: tied maxima
    _assert_same_function(conv, [torch.randn(b, q, m, 24), objects], lambda mod, s, o: mod(s, o), monkeypatch)


# ---------------------------------------------------------------- Adam
def test_foreach_adam_is_bit_identical_to_the_per_tensor_loop():
    """Weight decay and StepLR as ``o2o train``; gradients spanning 8 orders of magnitude."""
    results = []
    for foreach in (False, True):
        torch.manual_seed(0)
        params = [torch.nn.Parameter(torch.randn(s)) for s in ((64, 32), (32,), (7, 3, 5))]
        opt = torch.optim.Adam(params, lr=1e-3, weight_decay=1e-5, foreach=foreach)
        sched = torch.optim.lr_scheduler.StepLR(opt, step_size=2, gamma=0.5)
        g = torch.Generator().manual_seed(1)
        for _ in range(6):
            for p in params:
                p.grad = torch.randn(p.shape, generator=g) * 10.0 ** -torch.randint(0, 8, p.shape, generator=g)
            opt.step()
            sched.step()
        results.append([p.detach().clone() for p in params])
    assert all(torch.equal(a, b) for a, b in zip(*results))


# ---------------------------------------------------------------- two training steps, every method
def _grouped_inputs(preset, groups=2, queries=4, objects=5, seed=0):
    g = torch.Generator().manual_seed(seed)
    scene = torch.rand(groups, preset.n_scene, 3, generator=g) * torch.tensor([1.0, 0.8, 0.3])
    scene[:, -40:] = scene[:, :40]                                 # duplicate scan points
    normals = torch.nn.functional.normalize(torch.randn(groups, preset.n_scene, 3, generator=g), dim=-1)
    obj = (torch.rand(objects, preset.n_object, 3, generator=g) - 0.5) * 0.2
    query = torch.randint(0, preset.n_scene, (groups, queries), generator=g)
    object_index = torch.randint(0, objects, (groups, queries), generator=g)
    label = torch.randint(0, 2, (groups * queries,), generator=g).float()
    return scene, normals, obj, query, object_index, label


@pytest.mark.parametrize("method", METHODS)
def test_training_steps_equal_the_steps_before(method, monkeypatch):
    """Two grouped training steps at `small` (forward, BCE, backward, Adam as ``o2o train``):
    logits, loss, every gradient and the updated weights bit for bit as the code before
    (per-tensor Adam), and the eval-mode logits after them."""
    inputs = _grouped_inputs(build_model(method, "small").preset)

    def run(foreach):
        torch.manual_seed(0)
        model = build_model(method, "small").train()
        opt = torch.optim.Adam(model.parameters(), lr=1e-3, weight_decay=1e-5, foreach=foreach)
        record = []
        for _ in range(2):
            opt.zero_grad(set_to_none=True)
            logits = model(*inputs[:5]).reshape(-1)
            loss = torch.nn.functional.binary_cross_entropy_with_logits(logits, inputs[5])
            loss.backward()
            record += [logits.detach(), loss.detach()]
            record += [p.grad.clone() for p in model.parameters() if p.grad is not None]
            opt.step()
        record += [p.detach().clone() for p in model.parameters()]
        with torch.no_grad():
            record.append(model.eval()(*inputs[:5]))
        return record

    new = run(True)
    with _code_before(monkeypatch):
        old = run(None)
    assert len(new) == len(old)
    for i, (a, b) in enumerate(zip(new, old)):
        assert torch.equal(a, b), f"entry {i} differs"
