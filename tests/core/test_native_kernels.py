"""The C kernels of the fast path (o2o_core/native): exact 3-NN, fused first layer, max-pool.

Each is checked against a plain torch computation.  When no C compiler works the
kernels are unavailable and the Predictor uses the k-d tree path: these tests then skip
with that reason (the fallback itself is tested at the end, and always runs).
"""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from o2o_core import native
from o2o_core.inference.kernel_knn import KernelNN, median_cut_groups
from o2o_core.inference.three_nn import idw_from_distances, three_nn_brute

LIB = native.load()
needs_lib = pytest.mark.skipif(LIB is None, reason="the native kernels do not build here (no C compiler)")


def _brute_check(scene, base, seeds, t, group_size=16):
    order, starts = median_cut_groups(base.numpy(), group_size)
    grouped = base[torch.from_numpy(order)]
    search = KernelNN(scene, t, LIB)
    idx, dist = search.query(grouped, starts, seeds)
    queries = (grouped.unsqueeze(0) + seeds.unsqueeze(1)).reshape(-1, 3)
    ib, db = three_nn_brute(queries, scene, t)
    torch.testing.assert_close(dist, db, rtol=0, atol=0)          # bit-identical distances
    # Indices may differ only where equal distances tie (exact duplicates here): the rows
    # then hold the same points, perhaps in another order.
    for r in (idx != ib).any(dim=1).nonzero()[:, 0].tolist():
        assert sorted(map(tuple, scene[idx[r]].tolist())) == sorted(map(tuple, scene[ib[r]].tolist())), r
    # The 16-lane search (AVX-512 builds) and the scalar one give the same rows, bit for bit.
    idx_s, dist_s = search.query(grouped, starts, seeds, vector=False)
    assert torch.equal(idx, idx_s) and torch.equal(dist, dist_s)
    # The eq.-1 weights computed in C are idw_from_distances' (up to the rounding of the sum).
    idx_w, w = search.query(grouped, starts, seeds, weights=True)
    assert torch.equal(idx_w, idx)
    torch.testing.assert_close(w, idw_from_distances(dist), rtol=2e-6, atol=1e-7)
    return idx, ib


@needs_lib
@pytest.mark.parametrize("t", [1, 3, 5])
def test_kernel_knn_equals_brute_force(t):
    gen = torch.Generator().manual_seed(t)
    scene = torch.rand(700, 3, generator=gen) - 0.5
    scene[:, 2] *= 0.05                                             # a table-like slab
    scene = torch.cat([scene, scene[:40]])                          # exact duplicates
    base = (torch.rand(150, 3, generator=gen) - 0.5) * 0.2 + torch.tensor([0, 0, 0.15])
    seeds = scene[torch.randperm(scene.shape[0], generator=gen)[:9]]
    _brute_check(scene, base, seeds, t)


@needs_lib
@pytest.mark.parametrize("group_size", [1, 7, 1000])
def test_kernel_knn_any_grouping_far_queries_and_tiny_scene(group_size):
    gen = torch.Generator().manual_seed(group_size)
    scene = torch.rand(300, 3, generator=gen)
    far = (torch.rand(60, 3, generator=gen) - 0.5) * 0.3 + torch.tensor([0.0, 0.0, 2.0])  # 2 m above
    seeds = torch.cat([scene[:3], torch.tensor([[5.0, -3.0, 1.0]])])   # one seed far outside
    _brute_check(scene, far, seeds, 3, group_size)
    tiny = scene[:3]                                                 # n == t
    _brute_check(tiny, far, seeds, 3, group_size)


def test_group_points_partitions_into_compact_groups():
    pts = np.random.default_rng(0).normal(size=(1000, 3)).astype(np.float32)
    order, starts = median_cut_groups(pts, 16)
    assert sorted(order.tolist()) == list(range(1000))
    sizes = np.diff(starts)
    assert sizes.min() >= 1 and sizes.max() <= 16 and starts[-1] == 1000
    spread = [np.ptp(pts[order[a:b]], axis=0).max() for a, b in zip(starts[:-1], starts[1:])]
    assert np.median(spread) < 0.5 * np.ptp(pts, axis=0).max()     # groups are local
    with pytest.raises(ValueError):
        median_cut_groups(np.zeros((0, 3), np.float32))


def _layer1_inputs(q=600, n=50, m=30, h=128, t=3):
    gen = torch.Generator().manual_seed(0)
    idx = torch.randint(0, n, (q, t), generator=gen)
    w = torch.rand(q, t, generator=gen)
    w = w / w.sum(dim=1, keepdim=True)
    return idx, w, torch.randn(n, h, generator=gen), torch.randn(m, h, generator=gen)


@needs_lib
def test_fused_layer1_equals_torch_and_rounds_bf16_like_torch():
    idx, w, a, b = _layer1_inputs()
    q, h = idx.shape[0], a.shape[1]
    expect = (F.embedding_bag(idx, a, per_sample_weights=w, mode="sum").view(-1, b.shape[0], h) + b).relu()

    def run(a_in, out):
        return LIB.o2o_idw_layer1(idx.data_ptr(), w.data_ptr(), q, 3, a_in.data_ptr(), int(a_in.dtype == torch.bfloat16),
                                  b.data_ptr(), b.shape[0], h, out.data_ptr(), int(out.dtype == torch.bfloat16))

    out = torch.empty(q, h)
    assert run(a, out) == 0
    torch.testing.assert_close(out, expect.reshape(q, h), rtol=1e-6, atol=1e-6)
    out_bf = torch.empty(q, h, dtype=torch.bfloat16)
    run(a, out_bf)
    assert torch.equal(out_bf, out.to(torch.bfloat16))           # round to nearest even, as torch
    a_bf = a.to(torch.bfloat16)                                   # bf16 scene half (the bf16 path)
    expect_bf = (F.embedding_bag(idx, a_bf.float(), per_sample_weights=w, mode="sum").view(-1, b.shape[0], h) + b).relu()
    run(a_bf, out)
    torch.testing.assert_close(out, expect_bf.reshape(q, h), rtol=1e-6, atol=1e-6)
    assert LIB.o2o_idw_layer1(idx.data_ptr(), w.data_ptr(), q, 3, a.data_ptr(), 0, b.data_ptr(), b.shape[0], 2048,
                              out.data_ptr(), 0) == -1           # H above the stack buffer: refused


def _layer1_in_order(idx, w, a, b):
    """The fused layer's arithmetic spelled out in float32 numpy, in the kernel's order:
    acc = w0*a0, then acc + w_l*a_l for l = 1..t-1, then + b, then max(., 0)."""
    idx, w, a, b = idx.numpy(), w.numpy(), a.float().numpy(), b.numpy()
    acc = w[:, :1] * a[idx[:, 0]]
    for col in range(1, idx.shape[1]):
        acc = acc + w[:, col:col + 1] * a[idx[:, col]]
    acc = acc + np.tile(b, (idx.shape[0] // b.shape[0], 1))
    return torch.from_numpy(np.where(acc > 0, acc, np.float32(0)))


@needs_lib
@pytest.mark.parametrize("h", [128, 40])          # 128: the 16-lane kernels (AVX-512); 40: scalar loops
def test_fused_kernels_compute_exactly_the_spelled_out_arithmetic(h):
    idx, w, a, b = _layer1_inputs(h=h)
    q = idx.shape[0]
    for a_in in (a, a.to(torch.bfloat16)):
        expect = _layer1_in_order(idx, w, a_in, b)
        for out_dtype in (torch.float32, torch.bfloat16):
            out = torch.empty(q, h, dtype=out_dtype)
            assert LIB.o2o_idw_layer1(idx.data_ptr(), w.data_ptr(), q, 3, a_in.data_ptr(),
                                      int(a_in.dtype == torch.bfloat16), b.data_ptr(), b.shape[0], h,
                                      out.data_ptr(), int(out_dtype == torch.bfloat16)) == 0
            assert torch.equal(out, expect.to(out_dtype)), (a_in.dtype, out_dtype)
    x = torch.randn(70, h).to(torch.bfloat16)
    bias = torch.randn(h)
    expect = (x.float() + bias).relu().to(torch.bfloat16)
    LIB.o2o_bias_relu_bf16(x.data_ptr(), 70, h, bias.data_ptr())
    assert torch.equal(x, expect)
    for dtype in (torch.float32, torch.bfloat16):
        y = torch.randn(3, 41, h).to(dtype)
        out = torch.empty(3, h)
        fn = LIB.o2o_max_pool_bf16 if dtype == torch.bfloat16 else LIB.o2o_max_pool_f32
        fn(y.data_ptr(), 3, 41, h, out.data_ptr())
        assert torch.equal(out, y.amax(dim=1).float())


@needs_lib
def test_bias_relu_bf16_equals_torch():
    x = torch.randn(300, 128).to(torch.bfloat16)
    bias = torch.randn(128)
    expect = (x.float() + bias).relu().to(torch.bfloat16)
    LIB.o2o_bias_relu_bf16(x.data_ptr(), 300, 128, bias.data_ptr())
    assert torch.equal(x, expect)


@needs_lib
@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_max_pool_equals_amax(dtype):
    x = torch.randn(5, 37, 128).to(dtype)
    out = torch.empty(5, 128)
    fn = LIB.o2o_max_pool_bf16 if dtype == torch.bfloat16 else LIB.o2o_max_pool_f32
    fn(x.data_ptr(), 5, 37, 128, out.data_ptr())
    assert torch.equal(out, x.amax(dim=1).float())


def test_disabled_or_unbuildable_kernels_fall_back_with_a_clear_reason(monkeypatch, tmp_path):
    monkeypatch.setattr(native, "_loaded", {})
    monkeypatch.setenv("O2O_NATIVE", "0")
    with pytest.warns(RuntimeWarning, match="O2O_NATIVE=0"):
        assert native.load() is None
    with pytest.raises(native.NativeBuildError, match="O2O_NATIVE=0"):
        native.load(required=True)
    monkeypatch.setattr(native, "_loaded", {})
    monkeypatch.delenv("O2O_NATIVE")
    monkeypatch.setenv("O2O_NATIVE_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    with pytest.warns(RuntimeWarning, match="falls back to the k-d tree"):
        assert native.load() is None
    monkeypatch.setattr(native, "_loaded", {})
    with pytest.raises(native.NativeBuildError, match="no working C compiler"):
        native.load(required=True)


def test_predictor_without_native_kernels_uses_the_kdtree(monkeypatch):
    from o2o_core.benchmarks.inference import TINY, _knn_used
    from o2o_core.benchmarks.random_model import randomised_model
    from o2o_core.benchmarks.scene import mug_cloud, table_scan
    from o2o_core.inference import Predictor

    monkeypatch.setattr(native, "_loaded", {"lib": None, "why": "disabled for this test"})
    xyz, normals = table_scan(TINY.n_scene, items=2, seed=2, dense=30000)
    pred = Predictor(randomised_model("ours", TINY, "placement", seed=0), device="cpu")
    assert pred.scorer.native is None and _knn_used(pred) == "kdtree"
    ref = pred.predict(xyz, mug_cloud(TINY.n_object, seed=2), scene_normals=normals, num_seeds=16, reference=True)
    fast = pred.predict(xyz, mug_cloud(TINY.n_object, seed=2), scene_normals=normals, num_seeds=16)
    np.testing.assert_allclose(fast.seed_logits, ref.seed_logits, atol=1e-4, rtol=1e-4)
    with pytest.raises(native.NativeBuildError):
        Predictor(pred.model, device="cpu", knn="native")
