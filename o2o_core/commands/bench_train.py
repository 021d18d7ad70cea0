"""``o2o bench-train``: training throughput of grouped batches vs one query per sample.

Prints progress to stderr and, as its last stdout line, one JSON object (keys in
o2o_core/benchmarks/grouped_training.py).  Uses a randomly initialised network on synthetic scans.
"""

from __future__ import annotations

from o2o_core.methods import METHODS as _METHODS
from o2o_core.training.config import PRESET_NAMES


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "bench-train", help="training speed: grouped batches vs one query per sample (JSON last line)",
        description="Time, in one run and on the same samples, training steps (forward, backward, Adam) of "
                    "grouped batches (G scans x Q queries: each scan and acting object encoded once) and of "
                    "one query per sample, and the largest eval-mode logit difference between the two.")
    p.add_argument("--preset", default="small", choices=PRESET_NAMES, help="network sizes (default small)")
    p.add_argument("--method", default="ours", choices=_METHODS)
    p.add_argument("--groups", type=int, default=4, metavar="G", help="scans per batch, even (default 4)")
    p.add_argument("--queries", type=int, default=8, metavar="Q", help="queries per scan (default 8)")
    p.add_argument("--threads", type=int, default=None, metavar="T",
                   help="torch intra-op threads (default: torch's default, one per core)")
    p.add_argument("--bf16", action="store_true",
                   help="bf16 autocast where the CPU has native bf16 (otherwise fp32, with a warning)")
    p.add_argument("--repeats", type=int, default=5, metavar="R", help="timed steps per path (median; default 5)")
    p.add_argument("--trials-per-scan", type=int, default=32, help="synthetic trials per scan (default 32)")
    p.add_argument("--objects-per-scan", type=int, default=None, metavar="K",
                   help="trials of a scan share K acting objects (default: every trial its own, as o2o datagen)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)


def _run(args) -> int:
    import json

    from o2o_core.training.omp import prefer_passive_wait

    policy = prefer_passive_wait()          # before torch loads (o2o_core/training/omp.py)
    from o2o_core.benchmarks.grouped_training import run_bench_train

    if args.groups < 2 or args.groups % 2:
        raise ValueError(f"--groups must be even and >= 2, got {args.groups}")
    for name in ("queries", "repeats", "trials_per_scan"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.threads is not None and args.threads < 1:
        raise ValueError(f"--threads must be >= 1, got {args.threads}")
    if args.objects_per_scan is not None and args.objects_per_scan < 1:
        raise ValueError(f"--objects-per-scan must be >= 1, got {args.objects_per_scan}")
    result = run_bench_train(preset=args.preset, method=args.method, groups=args.groups, queries=args.queries,
                             threads=args.threads, bf16=args.bf16, repeats=args.repeats,
                             trials_per_scan=args.trials_per_scan, objects_per_scan=args.objects_per_scan,
                             seed=args.seed, progress=not args.no_progress)
    result["omp_wait_policy"] = policy
    print(json.dumps({k: round(v, 6) if isinstance(v, float) else v for k, v in result.items()}), flush=True)
    return 0
