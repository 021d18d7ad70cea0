"""Point ops vs brute-force references: FPS, kNN, ball query, eq.-1 interpolation, gather."""

import numpy as np
import pytest
import torch

from o2o_core.ops import (
    ball_query,
    farthest_point_sample,
    gather_points,
    group_points,
    idw_weights,
    interpolate_features,
    interpolate_idw,
    knn,
)

#: Point-op tests run on one torch thread (tests/conftest.py).
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _cloud(b, n, seed=0, dup=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(b, n, 3, generator=g)
    if dup:
        x[:, -dup:] = x[:, :dup]            # exact duplicates of the first points
    return x


def _fps_reference(x: np.ndarray, k: int, start: int) -> list[int]:
    """Textbook FPS with the documented tie rules (lowest index, no repeats while possible)."""
    n = len(x)
    chosen, dist = [start], np.full(n, np.inf)
    while len(chosen) < min(k, n):
        dist = np.minimum(dist, ((x - x[chosen[-1]]) ** 2).sum(1))
        masked = dist.copy()
        masked[chosen] = -1
        chosen.append(int(np.argmax(masked)))
    return [chosen[i % len(chosen)] for i in range(k)]


@pytest.mark.parametrize("n,k,dup", [(50, 10, 0), (40, 40, 10), (7, 12, 3), (1, 4, 0)])
def test_fps_matches_reference(n, k, dup):
    x = _cloud(2, n, seed=n, dup=dup)
    got = farthest_point_sample(x, k, backend="torch")
    assert got.shape == (2, k) and got.dtype == torch.long
    for b in range(2):
        assert got[b].tolist() == _fps_reference(x[b].double().numpy(), k, 0)
    if k <= n:   # no repeats while unchosen points remain, even duplicates
        assert all(len(set(r.tolist())) == k for r in got)


def test_fps_seeded_start_is_reproducible_and_spread():
    x = _cloud(3, 200, seed=1)
    a = farthest_point_sample(x, 20, start=None, generator=torch.Generator().manual_seed(5))
    b = farthest_point_sample(x, 20, start=None, generator=torch.Generator().manual_seed(5))
    assert torch.equal(a, b)
    starts = torch.tensor([3, 7, 11])
    c = farthest_point_sample(x, 20, start=starts, backend="torch")
    assert torch.equal(c[:, 0], starts)
    # farthest-point property: the 2nd pick is the farthest point from the start
    for i in range(3):
        d = (x[i] - x[i, starts[i]]).norm(dim=-1)
        assert c[i, 1] == torch.argmax(d)


@pytest.mark.parametrize("n,k,dup", [(500, 100, 0), (300, 280, 150), (9, 20, 4)])
def test_fps_open3d_backend_gives_the_same_set(n, k, dup):
    x = _cloud(3, n, seed=k, dup=dup)
    starts = torch.tensor([0, 4, 8])
    ref = farthest_point_sample(x, k, start=starts, backend="torch")
    fast = farthest_point_sample(x, k, start=starts, backend="open3d")
    assert fast.shape == (3, k)
    for b in range(3):
        assert set(fast[b].tolist()) == set(ref[b].tolist())
        assert int(starts[b]) in fast[b].tolist()
        if k <= n:
            assert len(set(fast[b].tolist())) == k                      # never repeats, duplicates or not
            assert fast[b].tolist() == sorted(fast[b].tolist())          # ascending index order
    # auto picks the native kernel on CPU (FPS order, test_fps_native.py), open3d without it
    from o2o_core import native
    picked = "native" if native.load() is not None else "open3d"
    assert torch.equal(farthest_point_sample(x, k, start=starts), farthest_point_sample(x, k, start=starts, backend=picked))


def test_fps_bad_inputs():
    with pytest.raises(ValueError):
        farthest_point_sample(torch.zeros(1, 0, 3), 4)
    with pytest.raises(ValueError):
        farthest_point_sample(torch.zeros(1, 5, 2), 4)
    with pytest.raises(ValueError):
        farthest_point_sample(torch.zeros(1, 5, 3), 0)
    with pytest.raises(ValueError):
        farthest_point_sample(torch.zeros(1, 5, 3), 2, start=9)
    with pytest.raises(ValueError):
        farthest_point_sample(torch.zeros(1, 5, 3), 2, backend="magic")


def _knn_reference(q, r, k):
    d = torch.cdist(q.double(), r.double())
    return torch.sort(d, dim=-1).values[..., :k]


@pytest.mark.parametrize("backend", ["brute", "kdtree", "auto"])
@pytest.mark.parametrize("n,k,dup", [(300, 5, 0), (64, 8, 20), (2, 3, 0)])
def test_knn_matches_brute_force(backend, n, k, dup):
    ref = _cloud(2, n, seed=3, dup=dup)
    query = torch.cat([_cloud(2, 100, seed=4), ref[:, :10]], dim=1)   # includes exact hits
    dist, idx = knn(query, ref, k, backend=backend)
    assert dist.shape == idx.shape == (2, query.shape[1], k)
    expected = _knn_reference(query, ref, min(k, n))
    assert torch.allclose(dist[..., :min(k, n)].double(), expected, atol=1e-5)
    # returned indices really are at the returned distances
    rows = torch.arange(2).view(-1, 1, 1)
    assert torch.allclose((query.unsqueeze(2) - ref[rows, idx]).norm(dim=-1), dist, atol=1e-6)
    assert bool((dist[..., 1:] >= dist[..., :-1] - 1e-7).all())
    if k > n:   # padded by repeating the farthest found neighbour
        assert bool((idx[..., n:] == idx[..., n - 1:n]).all())


def test_knn_backends_agree_at_scale():
    ref, query = _cloud(1, 3000, seed=8), _cloud(1, 2000, seed=9)
    d1, i1 = knn(query, ref, 3, backend="brute")
    d2, i2 = knn(query, ref, 3, backend="kdtree")
    assert torch.allclose(d1, d2, atol=1e-6)
    assert (i1 == i2).float().mean() > 0.999          # only exact ties may differ


@pytest.mark.parametrize("backend", ["brute", "kdtree"])
def test_ball_query_matches_brute_force(backend):
    pts = _cloud(2, 200, seed=5, dup=30)
    centers = torch.cat([pts[:, :20], torch.full((2, 1, 3), 5.0)], dim=1)  # last: far from every point
    radius, ns = 0.2, 16
    idx = ball_query(centers, pts, radius, ns, backend=backend)
    assert idx.shape == (2, 21, ns)
    d = torch.cdist(centers.double(), pts.double())
    for b in range(2):
        for s in range(21):
            inside = torch.nonzero(d[b, s] <= radius).flatten()
            got = idx[b, s]
            if len(inside) == 0:          # nothing inside: the nearest point fills every slot
                assert bool((got == torch.argmin(d[b, s])).all())
                continue
            assert set(got.tolist()) <= set(inside.tolist())
            want = min(ns, len(inside))
            assert len(set(got.tolist())) == want
            # the nearest ones are taken
            kth = torch.sort(d[b, s, inside]).values[want - 1]
            assert bool((d[b, s, got] <= kth + 1e-6).all())


def test_idw_interpolation_matches_equation_1():
    ref = _cloud(2, 50, seed=6)
    feats = torch.randn(2, 50, 4, generator=torch.Generator().manual_seed(0))
    query = torch.cat([_cloud(2, 30, seed=7), ref[:, :5]], dim=1)
    out = interpolate_idw(query, ref, feats, t=3)
    d = torch.cdist(query.double(), ref.double())
    nd, ni = torch.sort(d, dim=-1)
    w = 1.0 / (nd[..., :3] + 1e-8)
    w = w / w.sum(-1, keepdim=True)
    expected = (feats.double()[torch.arange(2).view(-1, 1, 1), ni[..., :3]] * w.unsqueeze(-1)).sum(2)
    assert torch.allclose(out.double(), expected, atol=1e-5)
    assert torch.allclose(out[:, 30:], feats[:, :5], atol=1e-5)   # coincident points keep their feature


def test_interpolation_is_linear_and_differentiable():
    ref, query = _cloud(1, 40, seed=1), _cloud(1, 25, seed=2)
    f = torch.randn(1, 40, 6, requires_grad=True)
    w_lin = torch.randn(6, 3)
    idx, w = idw_weights(query, ref)
    a = interpolate_features(f, idx, w) @ w_lin
    b = interpolate_features(f @ w_lin, idx, w)
    assert torch.allclose(a, b, atol=1e-5)
    a.sum().backward()
    assert f.grad is not None and torch.isfinite(f.grad).all()


def test_gather_and_group():
    x = torch.arange(2 * 5 * 3, dtype=torch.float32).view(2, 5, 3)
    idx = torch.tensor([[[0, 4], [1, 1]], [[3, 2], [0, 0]]])
    g = group_points(x, idx)
    assert g.shape == (2, 2, 2, 3)
    assert torch.equal(g[1, 0, 0], x[1, 3]) and torch.equal(g[0, 0, 1], x[0, 4])
    assert torch.equal(gather_points(x, idx[:, 0]), g[:, 0])
    with pytest.raises(ValueError):
        gather_points(x, idx.float())
    with pytest.raises(ValueError):
        gather_points(x[0], idx)
    for bad in (5, -1):            # would be another batch's row in the flattened lookup
        with pytest.raises(IndexError):
            gather_points(x, torch.tensor([[0, 1], [2, bad]]))
    x.requires_grad_(True)
    group_points(x, idx).sum().backward()          # every picked row gets its count
    assert torch.equal(x.grad[0, :, 0], torch.tensor([1.0, 2.0, 0.0, 0.0, 1.0]))


def test_neighbour_bad_inputs():
    with pytest.raises(ValueError):
        knn(torch.zeros(1, 4, 3), torch.zeros(1, 0, 3), 3)
    with pytest.raises(ValueError):
        knn(torch.zeros(2, 4, 3), torch.zeros(1, 5, 3), 3)
    with pytest.raises(ValueError):
        knn(torch.zeros(1, 4, 3), torch.zeros(1, 5, 3), 3, backend="gpu")
    with pytest.raises(ValueError):
        ball_query(torch.zeros(1, 4, 3), torch.zeros(1, 5, 3), 0.0, 4)


def test_cuda_ops_match_cpu():
    if not torch.cuda.is_available():
        pytest.skip("no CUDA device on this machine: the CUDA paths (brute-force kNN, FPS on GPU) run only where one exists")
    ref, query = _cloud(2, 500, seed=11, dup=20), _cloud(2, 300, seed=12)
    d_cpu, _ = knn(query, ref, 3, backend="kdtree")
    d_gpu, i_gpu = knn(query.cuda(), ref.cuda(), 3)
    assert i_gpu.is_cuda and torch.allclose(d_gpu.cpu(), d_cpu, atol=1e-5)
    assert torch.equal(farthest_point_sample(ref.cuda(), 64).cpu(), farthest_point_sample(ref, 64, backend="torch"))
    feats = torch.randn(2, 500, 5)
    assert torch.allclose(interpolate_idw(query.cuda(), ref.cuda(), feats.cuda()).cpu(),
                          interpolate_idw(query, ref, feats), atol=1e-4)
