"""The FLOP floor of the object-kernel convolution: its MLP FLOPs over measured GEMM throughput.

Conv_object runs an MLP [f_s + f_o, H1, H2, H3] on every one of the Y·k·m kernel points.
``kernel_mlp_flops`` counts 2·(in·out) per layer per point (multiply + add).  The
throughput is measured here and now (same process, same load) by timing GEMMs of
exactly the layer shapes, in blocks of ``rows`` points as the fast path runs them; the
floor is the time those FLOPs take at that throughput.  ``split`` counts only what the
fast path must still do per point (layers 2..L; its first layer is precomputed per
scene / object point, see fast_kernel.py).
"""

from __future__ import annotations

import statistics
import time

import torch


def kernel_mlp_flops(widths: list[int], points: int, split: bool = False) -> int:
    """FLOPs of the MLP ``widths`` = [in, h1, ..., hL] over ``points`` points (first layer skipped if split)."""
    layers = list(zip(widths[:-1], widths[1:]))
    if split:
        layers = layers[1:]
    return int(points) * sum(2 * a * b for a, b in layers)


def gemm_throughput(widths: list[int], rows: int, total_rows: int, dtype=torch.float32,
                    device="cpu", repeats: int = 3) -> float:
    """Measured FLOP/s of the MLP's GEMMs ``[rows, a] x [a, b]`` looped over ``total_rows``.

    Median of ``repeats`` timings after one warm-up pass.
    """
    device = torch.device(device)
    gen = torch.Generator(device="cpu").manual_seed(0)
    mats = [(torch.randn(rows, a, generator=gen).to(device, dtype), torch.randn(a, b, generator=gen).to(device, dtype),
             torch.empty(rows, b, device=device, dtype=dtype)) for a, b in zip(widths[:-1], widths[1:])]
    blocks = max(1, round(total_rows / rows))

    def one_pass():
        for _ in range(blocks):
            for x, w, out in mats:
                torch.mm(x, w, out=out)
        if device.type == "cuda":
            torch.cuda.synchronize()

    one_pass()
    times = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        one_pass()
        times.append(time.perf_counter() - t0)
    flops = blocks * rows * sum(2 * a * b for a, b in zip(widths[:-1], widths[1:]))
    return flops / statistics.median(times)
