"""``o2o bench-eval``: scoring speed of trials grouped by scan vs one trial per sample.

Prints progress to stderr and, as its last stdout line, one JSON object (keys in
o2o_core/benchmarks/grouped_scoring.py).  Uses a randomly initialised network on synthetic scans.
"""

from __future__ import annotations

from o2o_core.methods import METHODS as _METHODS


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "bench-eval", help="scoring speed (o2o eval, validation): grouped by scan vs one trial per sample (JSON)",
        description="Time, in one run and on the same trials, score_trials with each scan's trials in one "
                    "forward (scene encoded once) and with one trial per sample, and the largest logit "
                    "difference between the two.")
    p.add_argument("--preset", default="small", choices=("small", "paper"), help="network sizes (default small)")
    p.add_argument("--method", default="ours", choices=_METHODS)
    p.add_argument("--scans", type=int, default=8, help="synthetic scans (default 8)")
    p.add_argument("--trials-per-scan", type=int, default=10,
                   help="trials per scan, each its own acting object (default 10, as evaluation splits)")
    p.add_argument("--batch-size", type=int, default=32, help="trials per forward (default 32, as o2o eval)")
    p.add_argument("--threads", type=int, default=None, metavar="T",
                   help="torch intra-op threads (default: torch's default, one per core)")
    p.add_argument("--repeats", type=int, default=5, metavar="R", help="timed repeats per path (median; default 5)")
    p.add_argument("--data", metavar="SPLIT_DIR", help="score a real split's trials (its first --scans scans) ...")
    p.add_argument("--weights", metavar="CHECKPOINT", help="... with this trained network (with --data)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)


def _run(args) -> int:
    import json

    from o2o_core.training.omp import prefer_passive_wait

    policy = prefer_passive_wait()          # before torch loads (o2o_core/training/omp.py)
    from o2o_core.benchmarks.grouped_scoring import run_bench_eval

    result = run_bench_eval(preset=args.preset, method=args.method, scans=args.scans,
                            trials_per_scan=args.trials_per_scan, batch_size=args.batch_size, threads=args.threads,
                            repeats=args.repeats, seed=args.seed, progress=not args.no_progress,
                            data=args.data, weights=args.weights)
    result["omp_wait_policy"] = policy
    print(json.dumps({k: round(v, 6) if isinstance(v, float) else v for k, v in result.items()}), flush=True)
    return 0
