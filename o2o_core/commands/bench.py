"""``o2o bench``: inference speed of the fast path vs the reference and the FLOP floor.

Prints progress to stderr and, as its last stdout line, one JSON object (see
o2o_core/benchmarks/inference.py for every key; ``cpu_features`` names the CPU's detected
instruction sets).  Uses a randomly initialised network.
"""

from __future__ import annotations


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "bench", help="inference speed: fast path vs reference vs FLOP floor (JSON last line)",
        description="Measure, in one run, the median latency of the fast exact inference path, of the "
                    "straightforward reference, and the FLOP floor of the object-kernel MLP, on a synthetic "
                    "table scan with a mug as the acting object, with a randomly initialised network.")
    p.add_argument("--preset", default="paper", choices=("paper", "small", "tiny"),
                   help="network / input sizes (default: paper = n 10000, m 1000, k 1000)")
    p.add_argument("--device", default="cpu", choices=("cpu", "cuda"), help="device (default: cpu)")
    p.add_argument("--yaw-samples", type=int, default=1, metavar="Y",
                   help="also time a Y-yaw search and report its cost ratio vs one yaw")
    p.add_argument("--repeats", type=int, default=5, metavar="R", help="timed repeats per path (median)")
    p.add_argument("--bf16", action="store_true",
                   help="also time the bf16 path and its heatmap change (skipped, with bf16_fallback in "
                        "the JSON, on a CPU without native bf16: there bf16 runs as fp32)")
    p.add_argument("--reference-budget", type=float, default=60.0, metavar="S",
                   help="time the reference on a subset of seeds (scaled linearly) when it would take "
                        "longer than S seconds (default 60)")
    p.add_argument("--seed", type=int, default=0, help="seed of the scene, object and random weights")
    p.add_argument("--dense-points", type=int, default=0, metavar="N",
                   help="also time the fast path on a scan of N points down-sampled to the preset's n "
                        "(FPS first, as the node does with a camera cloud)")
    p.add_argument("--threads", type=int, default=None, metavar="T",
                   help="torch CPU threads (default: torch's default, one per core)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    import json

    from o2o_core.benchmarks.inference import run_benchmark

    if args.repeats < 1:
        raise ValueError(f"--repeats must be >= 1, got {args.repeats}")
    if args.yaw_samples < 1:
        raise ValueError(f"--yaw-samples must be >= 1, got {args.yaw_samples}")
    if args.dense_points < 0:
        raise ValueError(f"--dense-points must be >= 0, got {args.dense_points}")
    if not args.reference_budget > 0:
        raise ValueError(f"--reference-budget must be > 0, got {args.reference_budget}")
    if args.threads is not None:
        if args.threads < 1:
            raise ValueError(f"--threads must be >= 1, got {args.threads}")
        import torch

        torch.set_num_threads(args.threads)
    result = run_benchmark(preset=args.preset, device=args.device, yaw_samples=args.yaw_samples,
                           repeats=args.repeats, bf16=args.bf16, reference_budget_s=args.reference_budget,
                           seed=args.seed, dense_points=args.dense_points)
    print(json.dumps(result), flush=True)
    return 0
