"""Point ops vs brute-force references: FPS, kNN, ball query, eq.-1 interpolation, gather."""

import numpy as np
import pytest
import torch

from o2o_core.ops import (
    ball_query,
    farthest_point_order,
    farthest_point_sample,
    gather_points,
    group_points,
    idw_weights,
    interpolate_features,
    interpolate_idw,
    knn,
    nearest_in_radius,
    neighbors,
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


@pytest.mark.parametrize("native_loads", [True, False])
def test_farthest_point_order_is_fps_order_without_the_native_kernel(monkeypatch, native_loads):
    """Without the native kernel ``auto`` falls back to open3d (ascending order); the
    order-keeping variant must still give the torch path's FPS order."""
    import o2o_core.ops.fps as fps

    x = _cloud(2, 300, seed=5, dup=0)
    ref = farthest_point_sample(x, 300, start=0, backend="torch")
    if not native_loads:
        monkeypatch.setattr(fps, "_native", lambda required: None)
    assert torch.equal(farthest_point_order(x, 300), ref)
    assert ref[0].tolist() != sorted(ref[0].tolist())                     # ascending would be wrong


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
def test_nearest_in_radius_matches_brute_force(backend):
    """The kNN grouping: the nearest points inside the radius, the nearest repeated."""
    pts = _cloud(2, 200, seed=5, dup=30)
    centers = torch.cat([pts[:, :20], torch.full((2, 1, 3), 5.0)], dim=1)  # last: far from every point
    radius, ns = 0.2, 16
    idx = nearest_in_radius(centers, pts, radius, ns, backend=backend)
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


def _ball_reference(centers: np.ndarray, points: np.ndarray, radius: float, k: int) -> np.ndarray:
    """PointNet++'s ball query written out point by point (float32 as its CUDA kernel)."""
    r2 = np.float32(radius) * np.float32(radius)
    out = np.empty((centers.shape[0], k), dtype=np.int64)
    for s, c in enumerate(centers.astype(np.float32)):
        d = c[None, :] - points.astype(np.float32)
        d2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]
        found = [j for j in range(points.shape[0]) if d2[j] < r2][:k]
        if not found:                          # nothing inside: the nearest point
            found = [int(np.argmin(d2))]
        out[s] = found + [found[0]] * (k - len(found))
    return out


def _ball_cases():
    g = torch.Generator().manual_seed(21)
    pts = _cloud(2, 300, seed=21, dup=60)                     # the last 60 repeat the first 60
    yield "random cloud, duplicates, centres from the cloud", pts[:, ::7].contiguous(), pts, 0.2, 16
    yield "fewer than k inside", pts[:, :40], pts, 0.06, 16
    yield "k above N", pts[:, :10, :], pts[:, :12], 0.5, 20
    yield "centres away from every point", torch.rand(2, 5, 3, generator=g) + 3.0, pts, 0.2, 8
    # a dyadic lattice: distances exactly at r (outside), and one grid step inside
    axis = torch.arange(9, dtype=torch.float32) * 0.0625
    grid = torch.stack(torch.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(1, -1, 3)
    grid = grid[:, torch.randperm(grid.shape[1], generator=g)]   # index order is not spatial order
    centres = torch.tensor([[[0.25, 0.25, 0.25], [0.0, 0.0, 0.0], [0.125, 0.25, 0.5]]])
    yield "points exactly at r", centres, grid, 0.125, 64


@pytest.mark.parametrize("chunk", [None, 7])
def test_ball_query_equals_the_pointnet2_rule(chunk, monkeypatch):
    """First k inside (strictly below r) in index order, padded by the first; exact."""
    if chunk is not None:                       # several blocks of centres per call
        monkeypatch.setattr(neighbors, "BALL_CHUNK_PAIRS", chunk)
    for name, centers, points, radius, k in _ball_cases():
        got = ball_query(centers, points, radius, k)
        assert got.shape == (*centers.shape[:2], k) and got.dtype == torch.int64, name
        for b in range(centers.shape[0]):
            want = _ball_reference(centers[b].numpy(), points[b].numpy(), radius, k)
            assert np.array_equal(got[b].numpy(), want), name


def test_ball_query_borderline_cases_by_hand():
    """The lattice case spelled out: at r is outside, duplicates count twice, a centre finds itself."""
    pts = torch.tensor([[[0.0, 0.0, 0.0], [0.25, 0.0, 0.0], [0.0, 0.1875, 0.0], [0.0, 0.1875, 0.0],
                         [0.0, 0.0, -0.25], [1.0, 1.0, 1.0]]])
    idx = ball_query(pts[:, :1], pts, 0.25, 5)
    assert idx[0, 0].tolist() == [0, 2, 3, 0, 0]      # points 1 and 4 lie exactly at r
    idx = ball_query(pts[:, 5:], pts, 0.25, 3)         # a centre taken from the cloud finds itself
    assert idx[0, 0].tolist() == [5, 5, 5]
    far = ball_query(torch.tensor([[[0.0, 0.5, 0.0]]]), pts, 0.25, 2)
    assert far[0, 0].tolist() == [2, 2]                # empty ball: the nearest point, lowest index


def test_ball_query_depends_on_index_order_not_distance():
    """Unlike kNN grouping it keeps the *first* points inside, not the nearest."""
    pts = torch.tensor([[[0.0, 0.0, 0.0], [0.09, 0.0, 0.0], [0.08, 0.0, 0.0], [0.01, 0.0, 0.0]]])
    assert ball_query(pts[:, :1], pts, 0.1, 2)[0, 0].tolist() == [0, 1]
    assert nearest_in_radius(pts[:, :1], pts, 0.1, 2)[0, 0].tolist() == [0, 3]


def test_ball_query_random_samples_inside_the_ball():
    pts = _cloud(1, 400, seed=4)
    centers = pts[:, :6]
    inside_ball = neighbors.squared_distances(centers, pts)[0] < torch.tensor(0.25).square()
    first = ball_query(centers, pts, 0.25, 8)
    a = ball_query(centers, pts, 0.25, 8, sample="random", generator=torch.Generator().manual_seed(1))
    b = ball_query(centers, pts, 0.25, 8, sample="random", generator=torch.Generator().manual_seed(1))
    assert torch.equal(a, b)                             # reproducible with a generator
    seen = [set() for _ in range(6)]
    for seed in range(60):
        idx = ball_query(centers, pts, 0.25, 8, sample="random", generator=torch.Generator().manual_seed(seed))[0]
        for s in range(6):
            inside = set(torch.nonzero(inside_ball[s]).flatten().tolist())
            count, row = min(8, len(inside)), idx[s].tolist()
            assert set(row) <= inside and row[:count] == sorted(row[:count])
            assert len(set(row)) == count and row[count:] == [row[0]] * (8 - count)   # no repeats, then padding
            seen[s] |= set(row)
    assert any(len(torch.nonzero(inside_ball[s])) > 8 for s in range(6))
    for s in range(6):                                   # every point inside gets drawn
        assert seen[s] == set(torch.nonzero(inside_ball[s]).flatten().tolist())
    assert not torch.equal(first, a)
    sparse = ball_query(pts[:, :3], pts, 0.02, 8, sample="random", generator=torch.Generator().manual_seed(0))
    assert torch.equal(sparse, ball_query(pts[:, :3], pts, 0.02, 8))   # fewer than k: all of them, padded


def test_ball_query_bad_inputs():
    with pytest.raises(ValueError):
        ball_query(torch.zeros(1, 4, 3), torch.zeros(1, 5, 3), 0.0, 4)
    with pytest.raises(ValueError):
        ball_query(torch.zeros(1, 4, 3), torch.zeros(1, 5, 3), 0.1, 0)
    with pytest.raises(ValueError):
        ball_query(torch.zeros(1, 4, 3), torch.zeros(1, 5, 3), 0.1, 4, sample="nearest")
    assert ball_query(torch.zeros(2, 0, 3), torch.zeros(2, 5, 3), 0.1, 4).shape == (2, 0, 4)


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
        nearest_in_radius(torch.zeros(1, 4, 3), torch.zeros(1, 5, 3), 0.0, 4)


def test_cuda_ops_match_cpu():
    if not torch.cuda.is_available():
        pytest.skip("no CUDA device on this machine: the CUDA paths (brute-force kNN, FPS on GPU) run only where one exists")
    ref, query = _cloud(2, 500, seed=11, dup=20), _cloud(2, 300, seed=12)
    d_cpu, _ = knn(query, ref, 3, backend="kdtree")
    d_gpu, i_gpu = knn(query.cuda(), ref.cuda(), 3)
    assert i_gpu.is_cuda and torch.allclose(d_gpu.cpu(), d_cpu, atol=1e-5)
    assert torch.equal(farthest_point_sample(ref.cuda(), 64).cpu(), farthest_point_sample(ref, 64, backend="torch"))
    for name, centers, points, radius, k in _ball_cases():        # the same indices, bit for bit
        assert torch.equal(ball_query(centers.cuda(), points.cuda(), radius, k).cpu(),
                           ball_query(centers, points, radius, k)), name
    feats = torch.randn(2, 500, 5)
    assert torch.allclose(interpolate_idw(query.cuda(), ref.cuda(), feats.cuda()).cpu(),
                          interpolate_idw(query, ref, feats), atol=1e-4)
