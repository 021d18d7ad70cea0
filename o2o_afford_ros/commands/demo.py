"""``o2o demo``: the end-to-end demo through ROS 2 topics (what ``make demo`` runs).

See o2o_afford_ros/demo/run.py for the steps.  Bad input (missing weights or demo data, an
unknown task) -> one clear line and exit 2 (the o2o CLI's convention).
"""

from __future__ import annotations


def register(subparsers) -> None:
    """Add the ``demo`` sub-parser."""
    parser = subparsers.add_parser(
        "demo", help="end-to-end demo: node process + publisher process, heatmap PNGs in demo_out/",
        description="Start the affordance node, publish a scene scan and acting object for "
                    "placement and fitting, receive the results, draw them and print the top poses.")
    parser.add_argument("--weights", action="append", default=[], metavar="[TASK=]PATH",
                        help="checkpoint to use (repeatable; TASK=PATH for one task, a bare PATH "
                             "for every demo task); default: the shipped weights")
    parser.add_argument("--source", choices=("auto", "shipped", "generate"), default="auto",
                        help="scene data: the shipped scans in o2o_afford_ros/demo/data, or generate "
                             "them now with sim_datagen (auto: shipped when present)")
    parser.add_argument("--save", action="store_true",
                        help="save the scenes used as the shipped demo data")
    parser.add_argument("--tasks", default="placement,fitting", help="comma-separated demo tasks")
    parser.add_argument("--out", default="demo_out", help="output folder for the PNGs and node log")
    parser.add_argument("--repeats", type=int, default=3, help="timed publishes per task (after a warm-up)")
    parser.add_argument("--seed", type=int, default=0, help="seed for --source generate")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds to wait for each result")
    parser.set_defaults(func=_run)


def parse_weights(items: list[str], tasks: tuple[str, ...]) -> dict[str, str]:
    """['fitting=a.safetensors', 'b.safetensors'] -> {task: path}; ValueError on an unknown task."""
    from o2o_core.tasks import get_task

    weights: dict[str, str] = {}
    for item in items:
        task, sep, path = item.partition("=")
        if sep and not task.endswith((".safetensors", "/")):
            weights[get_task(task).name] = path
        else:
            weights.update({t: item for t in tasks})
    return weights


def _run(args) -> int:
    from o2o_afford_ros.demo.run import run_demo
    from o2o_core.tasks import get_task

    tasks = tuple(get_task(t.strip()).name for t in args.tasks.split(",") if t.strip())
    if not tasks:
        raise ValueError("--tasks names no task")
    if args.repeats < 1:
        raise ValueError(f"--repeats must be >= 1, got {args.repeats}")
    return run_demo(parse_weights(args.weights, tasks), source=args.source, out_dir=args.out,
                    repeats=args.repeats, timeout=args.timeout, seed=args.seed, save=args.save,
                    tasks=tasks)
