"""Farthest point sampling (FPS), deterministic, CPU and CUDA.

Frame-free: works on any ``[B, N, 3]`` positions (metres).  The rule (torch backend):
squared distances ``dx*dx + dy*dy + dz*dz`` in float32 as separate multiplies and adds,
a running minimum per point, the next sample is the point of largest minimum with ties
to the lowest index, and a chosen point is never chosen again while unchosen points
remain (even exact duplicates of chosen ones).  Backends:

- ``"torch"``: k iterations of vectorised [B, N] work in plain PyTorch (the reference
  path, and the only one on CUDA).  Returns samples in FPS order.
- ``"native"``: the C kernel ``o2o_core/native/kernel_fps.c`` (CPU; compiled on first use,
  :mod:`o2o_core.native`).  Returns exactly the torch backend's indices, in FPS order (bit
  for bit: the same float32 operations, no FMA; tested on clouds with duplicates and
  ties).  It prunes, exactly, the blocks of points whose running minimum a new sample
  cannot lower, so its cost grows far slower than N * k; and it runs with the GIL
  released, so other Python threads (the ROS executor) keep running.  A cloud with a NaN
  or infinite coordinate is passed to the torch backend.
- ``"open3d"``: open3d's C++ ``farthest_point_down_sample`` per cloud (CPU only).  It
  returns the same *set* as the torch path up to float near-ties (it computes in
  float64), in ascending index order, not FPS order; every consumer in this project (SA
  centres, seeds, downsampling) is order-independent.  When the cloud runs out of
  distinct points (exact duplicates) open3d may repeat a chosen index; that cloud is then
  recomputed by the torch path so the no-repeat rule always holds.  It holds the GIL.
- ``"auto"`` (default): on CPU native when the kernels load, else open3d when it imports
  (``O2O_NATIVE=0`` or no C compiler), else torch; on CUDA torch.

Measured with ``python -m o2o_core.benchmarks.fps --repeats 3`` (table-scan clouds, one
torch thread, medians, all backends in one run; AMD EPYC (lscpu's model name), 2 cores
with AVX-512, shared machine at load average 7-9, 2026-12-24):

    n -> k              torch     open3d    native    open3d / native   torch / native
    10 000 -> 1 000     115 ms    27 ms     1.4 ms    19x               82x
    40 000 -> 10 000    2.70 s    1.26 s    41 ms     31x               66x
    100 000 -> 10 000   5.29 s    2.33 s    41 ms     57x               130x

A Python loop counting on one thread while FPS 100 000 -> 10 000 ran on another kept 58 %
of its rate alone with native (the GIL is released; the rest is the loaded machine) and
1.7 % with open3d (it holds the GIL for the whole call).  docs/PERFORMANCE.md has the
dense-scan prediction times.
"""

from __future__ import annotations

import numpy as np
import torch

BACKENDS = ("auto", "native", "open3d", "torch")


def _starts(xyz: torch.Tensor, start, generator) -> torch.Tensor:
    batch, n, _ = xyz.shape
    if start is None:
        first = torch.randint(0, n, (batch,), generator=generator, device="cpu")
    elif isinstance(start, torch.Tensor):
        first = start.detach().to(device="cpu", dtype=torch.long).reshape(batch)
    else:
        first = torch.full((batch,), int(start), dtype=torch.long)
    if bool(((first < 0) | (first >= n)).any()):
        raise ValueError(f"FPS start index out of range [0, {n})")
    return first.to(xyz.device)


def _fps_torch(xyz: torch.Tensor, take: int, first: torch.Tensor) -> torch.Tensor:
    batch, n, _ = xyz.shape
    device = xyz.device
    coords = xyz.detach().float().permute(2, 0, 1).contiguous()   # [3, B, N]: contiguous rows
    out = torch.empty(batch, take, dtype=torch.long, device=device)
    rows = torch.arange(batch, device=device)
    min_d = torch.full((batch, n), float("inf"), device=device)
    sq = torch.empty_like(coords)
    d = torch.empty(batch, n, device=device)
    current = first
    for i in range(take):
        out[:, i] = current
        center = coords[:, rows, current].unsqueeze(-1)           # [3, B, 1]
        # dx*dx + dy*dy + dz*dz as separate float32 multiplies and adds: one kernel per
        # operation, so no FMA can fuse them (addcmul_ does fuse on AVX2/AVX-512 CPUs,
        # which made the rounding depend on the CPU and differ from the C kernel's).
        torch.sub(coords, center, out=sq)
        sq.mul_(sq)
        torch.add(sq[0], sq[1], out=d).add_(sq[2])
        torch.minimum(min_d, d, out=min_d)
        min_d[rows, current] = -1.0          # chosen points lose every later tie
        current = torch.argmax(min_d, dim=1)
    return out


def _open3d():
    try:
        import open3d
    except (ImportError, OSError):
        return None
    return open3d


def _native(required: bool):
    """The compiled kernels (o2o_core.native), or None; ``required`` turns None into ValueError."""
    from o2o_core import native

    if not required:
        return native.load()
    try:
        return native.load(required=True)
    except native.NativeBuildError as err:
        raise ValueError(f"FPS backend 'native' requested but the native kernels are unavailable ({err})") from err


def _fps_native(lib, xyz: torch.Tensor, take: int, first: torch.Tensor, prune: bool = True) -> torch.Tensor:
    """[B, N, 3] -> [B, take] indices in FPS order, bit-identical to :func:`_fps_torch` (kernel_fps.c).

    ``prune=False`` runs the plain sweep over every point at every step (same result;
    for tests and measurements).  The call releases the GIL.  A cloud with a non-finite
    coordinate goes to the torch path.
    """
    batch, n, _ = xyz.shape
    pts = xyz.detach().to(device="cpu", dtype=torch.float32).contiguous()
    starts = first.to(device="cpu", dtype=torch.long).contiguous()
    out = torch.empty(batch, take, dtype=torch.long)
    status = lib.o2o_fps(pts.data_ptr(), batch, n, take, starts.data_ptr(), out.data_ptr(), int(prune))
    if status == -3:                                        # NaN / inf: the reference's own rule
        return _fps_torch(xyz, take, first)
    if status != 0:
        raise (MemoryError if status == -2 else RuntimeError)(f"o2o_fps failed with status {status}")
    return out.to(xyz.device)


def _fps_open3d_or_torch(xyz: torch.Tensor, take: int, first: torch.Tensor, required: bool) -> torch.Tensor:
    o3d = _open3d()
    if o3d is None:
        if required:
            raise ValueError("FPS backend 'open3d' requested but open3d cannot be imported")
        return _fps_torch(xyz, take, first)
    if take == xyz.shape[1]:
        return torch.arange(take, device=xyz.device).expand(xyz.shape[0], take).clone()  # all, ascending
    return _fps_open3d(o3d, xyz, take, first)


def _fps_open3d(o3d, xyz: torch.Tensor, take: int, first: torch.Tensor) -> torch.Tensor:
    pts = xyz.detach().cpu().double().numpy()
    n = pts.shape[1]
    tag = np.zeros((n, 3))
    tag[:, 0] = np.arange(n)             # carries each point's index through the sampler
    out = np.empty((pts.shape[0], take), dtype=np.int64)
    for b in range(pts.shape[0]):
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts[b]))
        cloud.colors = o3d.utility.Vector3dVector(tag)
        picked = np.asarray(cloud.farthest_point_down_sample(take, int(first[b])).colors)[:, 0]
        picked = np.rint(picked).astype(np.int64)
        if len(np.unique(picked)) < take:                    # duplicates exhausted: exact rule
            picked = np.sort(_fps_torch(xyz[b:b + 1].cpu(), take, first[b:b + 1].cpu())[0].numpy())
        out[b] = picked
    return torch.from_numpy(out).to(xyz.device)


def farthest_point_sample(xyz: torch.Tensor, k: int, start: int | torch.Tensor | None = 0,
                          generator: torch.Generator | None = None, backend: str = "auto") -> torch.Tensor:
    """Indices of k farthest-point samples of each cloud.

    Args:
        xyz: [B, N, 3] float positions.
        k: number of samples (>= 1).  When k > N all N points are taken and then repeated
            cyclically, so the result still has k columns.
        start: index of the first sample for every cloud (default 0: fully
            deterministic), a long tensor [B] of per-cloud starts, or ``None`` to draw
            the start uniformly with ``generator`` (seeded => reproducible).
        generator: torch.Generator used only when ``start`` is None.
        backend: ``"auto"`` | ``"native"`` | ``"open3d"`` | ``"torch"`` (module docstring).

    Returns:
        [B, k] long indices into N; FPS order for the torch and native backends (the
        same indices), ascending for open3d.  Ties go to the lowest index; an already
        chosen point is never chosen again while unchosen points remain, even when they
        duplicate chosen ones.
    """
    if xyz.dim() != 3 or xyz.shape[-1] != 3:
        raise ValueError(f"xyz must have shape [B, N, 3], got {tuple(xyz.shape)}")
    batch, n, _ = xyz.shape
    if n == 0:
        raise ValueError("farthest_point_sample needs a non-empty cloud (N = 0)")
    if int(k) < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    if backend not in BACKENDS:
        raise ValueError(f"unknown FPS backend {backend!r}; expected one of {BACKENDS}")
    k = int(k)
    first = _starts(xyz, start, generator)
    take = min(k, n)
    if xyz.device.type != "cpu" or backend == "torch":
        if backend in ("open3d", "native"):
            raise ValueError(f"FPS backend {backend!r} runs on CPU tensors only")
        out = _fps_torch(xyz, take, first)
    elif backend != "open3d" and (lib := _native(required=backend == "native")) is not None:
        out = _fps_native(lib, xyz, take, first)
    else:
        out = _fps_open3d_or_torch(xyz, take, first, required=backend == "open3d")
    if take < k:
        out = out[:, torch.arange(k, device=xyz.device) % take]
    return out


def farthest_point_order(xyz: torch.Tensor, k: int, start: int | torch.Tensor | None = 0,
                         generator: torch.Generator | None = None) -> torch.Tensor:
    """:func:`farthest_point_sample` [B, k] always in FPS order, whatever the backend.

    For consumers that depend on the order (a ball query's "first K inside"): the native
    kernel where it loads, else the torch path, never open3d (ascending order).  Same
    indices as the torch backend.
    """
    backend = "native" if xyz.device.type == "cpu" and _native(required=False) is not None else "torch"
    return farthest_point_sample(xyz, k, start=start, generator=generator, backend=backend)
