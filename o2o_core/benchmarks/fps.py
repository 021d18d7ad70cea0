"""Benchmark of the farthest point sampling backends (not a test).

    python -m o2o_core.benchmarks.fps [--cloud scan|uniform] [--sizes 10000:1000,40000:10000,100000:10000]
                                      [--backends torch,open3d,native] [--repeats 3] [--threads 1]

Times :func:`o2o_core.ops.farthest_point_sample` with each backend on the same cloud in
one run (median of ``--repeats`` calls after one warm-up call per backend), and reports
the ratios of the other backends' times to the native one's.  ``scan`` clouds are partial
scans of a cluttered table (:func:`o2o_core.benchmarks.scene.table_scan`, the shape of a
camera cloud), ``uniform`` ones fill the unit cube.

GIL check (``gil_*`` keys, at the largest size): a Python loop on the main thread counts
while another thread runs the FPS call; ``gil_<backend>_counter_share`` is the loop's
rate during the call over its rate alone (about 1 on an idle machine with a free core
when the call releases the GIL, about 0 when it holds it).

The last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import threading
import time

import torch

DEFAULT_SIZES = ((10000, 1000), (40000, 10000), (100000, 10000))
BACKENDS = ("torch", "open3d", "native")


def cpu_model() -> str:
    """The CPU's model name (``lscpu``'s "Model name"; o2o_core.platform.cpu_features), or ""."""
    from o2o_core.platform.cpu_features import cpu_features

    return cpu_features().model


def make_cloud(kind: str, n: int, seed: int = 0) -> torch.Tensor:
    """[1, n, 3] float32 cloud: ``scan`` (table_scan) or ``uniform`` (unit cube)."""
    if kind == "scan":
        from o2o_core.benchmarks.scene import table_scan

        return torch.from_numpy(table_scan(n, seed=seed, dense=max(400000, 3 * n))[0])[None].contiguous()
    if kind == "uniform":
        return torch.rand(1, n, 3, generator=torch.Generator().manual_seed(seed))
    raise ValueError(f"unknown cloud kind {kind!r} (scan | uniform)")


def available_backends(wanted) -> list[str]:
    """The backends of ``wanted`` that run here (open3d imports, the native kernels load)."""
    from o2o_core import native
    from o2o_core.ops import fps

    ok = {"torch": True, "open3d": fps._open3d() is not None,
          "native": "native" in fps.BACKENDS and native.load() is not None}
    return [b for b in wanted if ok[b]]


def bench_fps(cloud: str = "scan", sizes=DEFAULT_SIZES, backends=BACKENDS, repeats: int = 3) -> dict:
    """``fps_<cloud>_<n>_to_<k>_<backend>_ms`` (median) and ``..._<backend>_over_native`` ratios."""
    from o2o_core.ops import farthest_point_sample

    backends = available_backends(backends)
    clouds = {n: make_cloud(cloud, n) for n, _ in sizes}
    n0, k0 = min(sizes)
    for b in backends:                                       # warm-up: imports, the native build
        farthest_point_sample(clouds[n0], k0, backend=b)
    out: dict = {}
    for n, k in sizes:
        for b in backends:
            times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                farthest_point_sample(clouds[n], k, backend=b)
                times.append(time.perf_counter() - t0)
            out[f"fps_{cloud}_{n}_to_{k}_{b}_ms"] = 1e3 * statistics.median(times)
        native_ms = out.get(f"fps_{cloud}_{n}_to_{k}_native_ms")
        for b in backends:
            if native_ms and b != "native":
                out[f"fps_{cloud}_{n}_to_{k}_{b}_over_native"] = out[f"fps_{cloud}_{n}_to_{k}_{b}_ms"] / native_ms
    return out


def _count_until(state: dict) -> int:
    count = 0
    while not state["finished"]:
        count += 1
    return count


def counter_share(call, alone_s: float = 0.3) -> tuple[float, float]:
    """(rate of a counting loop on this thread while ``call`` runs on another / its rate
    alone, the call's wall seconds)."""
    state = {"finished": False}
    timer = threading.Timer(alone_s, lambda: state.update(finished=True))
    t0 = time.perf_counter()
    timer.start()
    alone = _count_until(state) / (time.perf_counter() - t0)
    state = {"started": False, "finished": False}

    def worker():
        state["started"] = True
        call()
        state["finished"] = True

    thread = threading.Thread(target=worker)
    thread.start()
    while not state["started"]:
        time.sleep(0.0005)
    t0 = time.perf_counter()
    during = _count_until(state)
    elapsed = time.perf_counter() - t0
    thread.join()
    return during / elapsed / alone, elapsed


def bench_gil(cloud: str = "scan", n: int = 100000, k: int = 10000, backends=("open3d", "native")) -> dict:
    """``gil_<backend>_counter_share`` and ``gil_<backend>_call_ms`` for FPS n -> k."""
    from o2o_core.ops import farthest_point_sample

    x = make_cloud(cloud, n)
    out: dict = {"gil_fps": f"{cloud} {n} -> {k}"}
    for b in available_backends(backends):
        share, elapsed = counter_share(lambda b=b: farthest_point_sample(x, k, backend=b))
        out[f"gil_{b}_counter_share"] = share
        out[f"gil_{b}_call_ms"] = 1e3 * elapsed
    return out


def _sizes(text: str):
    return tuple(tuple(int(v) for v in item.split(":")) for item in text.split(","))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cloud", default="scan", choices=("scan", "uniform"))
    ap.add_argument("--sizes", type=_sizes, default=DEFAULT_SIZES, help="n:k pairs, comma-separated")
    ap.add_argument("--backends", default=",".join(BACKENDS))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads (default 1)")
    ap.add_argument("--skip-gil", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    backends = tuple(b for b in args.backends.split(",") if b)
    unknown = set(backends) - set(BACKENDS)
    if unknown:
        ap.error(f"unknown backends {sorted(unknown)}; choose from {BACKENDS}")
    from o2o_core.ops.fps import _open3d

    o3d = _open3d()
    result = {"cpu": cpu_model(), "threads": torch.get_num_threads(), "torch": torch.__version__,
              "open3d": o3d.__version__ if o3d is not None else None, "repeats": args.repeats}
    result.update(bench_fps(args.cloud, args.sizes, backends, args.repeats))
    if not args.skip_gil:
        n, k = max(args.sizes)
        result.update(bench_gil(args.cloud, n, k, tuple(b for b in backends if b != "torch")))
    print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in result.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
