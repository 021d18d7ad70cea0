"""The native FPS backend (o2o_core/native/kernel_fps.c) against the torch reference.

The native result must equal ``_fps_torch``'s index for index (same FPS order), with and
without the kernel's box pruning, on clouds built to stress the tie rules: exact
duplicates, integer grids (many equal distances), all points equal, and clustered scans.
Skips where the native kernels do not build (no C compiler); the fallback of "auto" is
tested with ``O2O_NATIVE=0``, which always runs.
"""

import ctypes
import threading

import numpy as np
import pytest
import torch

from o2o_core import native
from o2o_core.ops import farthest_point_sample
from o2o_core.ops import fps as fps_mod

LIB = native.load()
needs_lib = pytest.mark.skipif(LIB is None, reason="the native kernels do not build here (no C compiler)")

#: Point-op tests run on one torch thread (tests/conftest.py).
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _uniform(b, n, seed):
    return torch.rand(b, n, 3, generator=torch.Generator().manual_seed(seed))


def _duplicates(b, n, seed):
    x = _uniform(b, n, seed)
    x[:, n // 2:] = x[:, : n - n // 2]                    # every point twice (n even)
    return x[:, torch.randperm(n, generator=torch.Generator().manual_seed(seed + 1))]


def _grid(b, n, seed):
    """Integer grid points in random order: equal distances everywhere, exact in float."""
    g = torch.Generator().manual_seed(seed)
    return torch.randint(0, 6, (b, n, 3), generator=g).float()


def _same_point(b, n, seed):
    return torch.full((b, n, 3), 0.25) + 0 * _uniform(b, n, seed)


def _scan(b, n, seed):
    from o2o_core.benchmarks.scene import table_scan

    return torch.stack([torch.from_numpy(table_scan(n, seed=seed + i, dense=max(20000, 3 * n))[0])
                        for i in range(b)])


def _far_and_tiny(b, n, seed):
    """Clusters 1e-6 apart at coordinates around 1e4 (rounding-heavy differences)."""
    x = _uniform(b, n, seed) * 1e-6 + 1e4
    x[:, ::7] += 3.0
    return x


CLOUDS = {"uniform": _uniform, "duplicates": _duplicates, "grid": _grid, "same_point": _same_point,
          "scan": _scan, "far_and_tiny": _far_and_tiny}


@needs_lib
@pytest.mark.parametrize("kind", sorted(CLOUDS))
@pytest.mark.parametrize("n,k", [(1200, 300), (700, 700), (333, 1)])
@pytest.mark.parametrize("prune", [True, False])
def test_native_equals_torch_reference_exactly(kind, n, k, prune):
    x = CLOUDS[kind](3, n, seed=n + k)
    first = torch.tensor([0, n // 3, n - 1])
    ref = fps_mod._fps_torch(x, k, first)
    got = fps_mod._fps_native(LIB, x, k, first, prune=prune)
    assert got.dtype == torch.long and got.shape == (3, k)
    assert torch.equal(got, ref)
    assert torch.equal(got[:, 0], first)                                  # start index respected
    assert all(len(set(row.tolist())) == k for row in got)                # no repeats, duplicates or not
    if k == n:
        assert all(sorted(row.tolist()) == list(range(n)) for row in got)  # a permutation, in FPS order


def _fps_float32_reference(x: np.ndarray, k: int) -> list[int]:
    """FPS from index 0 with the documented rule, in numpy float32 (numpy never fuses to FMA)."""
    x = x.astype(np.float32)
    d = np.full(len(x), np.inf, np.float32)
    out, cur = [], 0
    for _ in range(k):
        out.append(cur)
        dx, dy, dz = (x - x[cur]).T
        d = np.minimum(d, dx * dx + dy * dy + dz * dz)
        d[cur] = -1
        cur = int(np.argmax(d))
    return out


def _fma_order(x: np.ndarray, k: int) -> list[int]:
    """The same with fma(dz, dz, fma(dy, dy, dx * dx)) (emulated in float64), the rounding of
    torch's addcmul_ on AVX2/AVX-512 CPUs."""
    x = x.astype(np.float32)
    d = np.full(len(x), np.inf, np.float32)
    out, cur = [], 0
    for _ in range(k):
        out.append(cur)
        dx, dy, dz = (x - x[cur]).T.astype(np.float64)
        e = ((dx * dx).astype(np.float32) + dy * dy).astype(np.float32)
        e = (e + dz * dz).astype(np.float32)
        d = np.minimum(d, e)
        d[cur] = -1
        cur = int(np.argmax(d))
    return out


@needs_lib
@pytest.mark.parametrize("seed", range(4))
def test_near_ties_follow_the_unfused_float32_rounding(seed):
    """Unit vectors around the start: their float32 distances differ by an ulp or two, so
    the picks depend on the exact rounding of dx*dx + dy*dy + dz*dz."""
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(40, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    x = np.concatenate([np.zeros((1, 3)), v]).astype(np.float32)
    ref = _fps_float32_reference(x, 12)
    assert ref != _fma_order(x, 12)                   # the case is borderline: FMA rounding picks otherwise
    t = torch.from_numpy(x)[None]
    assert farthest_point_sample(t, 12, backend="native")[0].tolist() == ref
    assert farthest_point_sample(t, 12, backend="torch")[0].tolist() == ref


@needs_lib
@pytest.mark.parametrize("kind", ["grid30", "scan"])
def test_pruning_is_exact_on_large_clouds(kind):
    """20 000 points -> 4 000: many skip decisions at lb close to a node's max (a bound
    loosened by 10 % changes the picks within the first 100 on both clouds)."""
    if kind == "grid30":
        x = torch.randint(0, 30, (1, 20000, 3), generator=torch.Generator().manual_seed(0)).float()
    else:
        x = _scan(1, 20000, seed=1)
    first = torch.zeros(1, dtype=torch.long)
    pruned = fps_mod._fps_native(LIB, x, 4000, first, prune=True)
    assert torch.equal(pruned, fps_mod._fps_native(LIB, x, 4000, first, prune=False))
    assert torch.equal(pruned, fps_mod._fps_torch(x, 4000, first))


@needs_lib
def test_native_backend_through_the_public_api():
    x = _grid(2, 500, seed=3)
    starts = torch.tensor([7, 400])
    got = farthest_point_sample(x, 64, start=starts, backend="native")
    assert torch.equal(got, farthest_point_sample(x, 64, start=starts, backend="torch"))
    # k > n repeats the full FPS order cyclically, as the torch backend does
    small = x[:, :9]
    assert torch.equal(farthest_point_sample(small, 20, start=2, backend="native"),
                       farthest_point_sample(small, 20, start=2, backend="torch"))
    # float64 input is sampled in float32, like the torch path
    assert torch.equal(farthest_point_sample(x.double(), 50, backend="native"),
                       farthest_point_sample(x.double(), 50, backend="torch"))


@needs_lib
def test_native_tie_breaks_by_original_index_not_by_storage_order():
    """The kernel stores points in Morton order; ties must still go to the lowest input index.

    Eight corners of a cube around a centre point: after the centre, all corners tie.
    """
    corners = torch.tensor([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=torch.float32)
    for perm_seed in range(5):
        pts = torch.cat([torch.full((1, 3), 0.5), corners[torch.randperm(8, generator=torch.Generator()
                                                                         .manual_seed(perm_seed))]])
        got = farthest_point_sample(pts[None], 3, backend="native")[0].tolist()
        assert got == farthest_point_sample(pts[None], 3, backend="torch")[0].tolist()
        assert got[1] == 1                                   # the lowest-index corner wins the 8-way tie


@needs_lib
def test_non_finite_cloud_goes_to_the_torch_path():
    x = _uniform(1, 200, seed=4)
    x[0, 17, 1] = float("nan")
    assert torch.equal(farthest_point_sample(x, 30, backend="native"), fps_mod._fps_torch(x, 30, torch.zeros(1, dtype=torch.long)))
    assert LIB.o2o_fps(x.data_ptr(), 1, 200, 30, torch.zeros(1, dtype=torch.long).data_ptr(),
                       torch.empty(30, dtype=torch.long).data_ptr(), 1) == -3


@needs_lib
def test_auto_picks_native_on_cpu(monkeypatch):
    calls = []
    real = fps_mod._fps_native
    monkeypatch.setattr(fps_mod, "_fps_native", lambda *a, **kw: calls.append(1) or real(*a, **kw))
    x = _uniform(2, 300, seed=5)
    got = farthest_point_sample(x, 40)
    assert calls and torch.equal(got, farthest_point_sample(x, 40, backend="torch"))   # FPS order, not sorted


def test_auto_without_native_kernels_uses_open3d_or_torch(monkeypatch):
    monkeypatch.setattr(native, "_loaded", {})
    monkeypatch.setenv("O2O_NATIVE", "0")
    x = _uniform(2, 300, seed=6)
    with pytest.warns(RuntimeWarning, match="O2O_NATIVE=0"):
        got = farthest_point_sample(x, 40)
    expected = (farthest_point_sample(x, 40, backend="open3d") if fps_mod._open3d() is not None
                else farthest_point_sample(x, 40, backend="torch"))
    assert torch.equal(got, expected)
    with pytest.raises(ValueError, match="native kernels are unavailable"):
        farthest_point_sample(x, 40, backend="native")
    monkeypatch.setattr(native, "_loaded", {})          # the next test loads them again


def _counts_during_call(call) -> int:
    """Iterations of a Python loop on this thread while ``call`` runs on another.

    The switch interval is raised above the call's duration so a thread that holds the GIL
    keeps it for the whole call: then the loop cannot run between ``started`` and
    ``finished`` (0 counts); a call that releases the GIL lets it run throughout.
    """
    import sys
    import time

    state = {"started": False, "finished": False}

    def worker():
        state["started"] = True
        call()
        state["finished"] = True

    interval = sys.getswitchinterval()
    sys.setswitchinterval(2.0)
    try:
        t = threading.Thread(target=worker)
        t.start()
        while not state["started"]:
            time.sleep(0.001)                  # lets the worker take the GIL at once
        count = 0
        while not state["finished"]:
            count += 1
        t.join()
    finally:
        sys.setswitchinterval(interval)
    return count


@needs_lib
def test_native_fps_releases_the_gil():
    x = torch.from_numpy(np.random.default_rng(7).random((1, 100000, 3), dtype=np.float32))
    starts = torch.zeros(1, dtype=torch.long)
    out = torch.empty(1, 10000, dtype=torch.long)

    def call_with(lib):
        return lambda: lib.o2o_fps(x.data_ptr(), 1, 100000, 10000, starts.data_ptr(), out.data_ptr(), 1)

    assert _counts_during_call(call_with(LIB)) > 1000
    # Control: the same library loaded with ctypes.PyDLL holds the GIL during the call, and
    # the measurement sees it.
    held = ctypes.PyDLL(LIB._name)
    held.o2o_fps.argtypes = LIB.o2o_fps.argtypes
    held.o2o_fps.restype = LIB.o2o_fps.restype
    assert _counts_during_call(call_with(held)) == 0
