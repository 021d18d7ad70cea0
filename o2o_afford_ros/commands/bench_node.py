"""``o2o bench-node``: the node under a camera stream (o2o_afford_ros/tools/bench_node.py).

Starts the node as its own process, publishes one scene cloud at 2, 10 and 30 Hz (then with
malformed clouds, then a large cloud), and prints a markdown table and one JSON line.
"""

from __future__ import annotations


def register(subparsers) -> None:
    """Add the ``bench-node`` sub-parser."""
    parser = subparsers.add_parser(
        "bench-node", help="the node under a 2/10/30 Hz camera stream: answer rate, latency, "
                           "staleness, memory (JSON last line)",
        description="Run the affordance node as its own process and publish a fixed scene cloud "
                    "at fixed rates; report answers per second, publish -> answer latency, how "
                    "far behind the newest cloud each answer is, the node's memory growth, and "
                    "the goals against the node's own 2 Hz latency (docs/PERFORMANCE.md).")
    parser.add_argument("--task", default="placement", help="the node's task (default placement)")
    parser.add_argument("--weights", default="", help="checkpoint (default: the shipped weights)")
    parser.add_argument("--duration", type=float, default=30.0,
                        help="seconds per phase (the malformed phase runs twice as long)")
    parser.add_argument("--rates", default="2,10,30", help="comma-separated input rates in Hz "
                        "(2 Hz is the reference and must be among them)")
    parser.add_argument("--malformed-every", type=int, default=7,
                        help="add a phase at the highest rate where every Nth cloud is malformed (0: none)")
    parser.add_argument("--large-points", type=int, default=100000,
                        help="add 2 Hz and 10 Hz phases with a cloud this large (0: none)")
    parser.add_argument("--normals", action="store_true", help="send the scan's normals too")
    parser.add_argument("--out", default="", help="also write the JSON report here")
    parser.set_defaults(func=_run)


def phases_from_args(args, base_points: int):
    """The phases the flags ask for (see o2o_afford_ros.tools.bench_node.default_phases)."""
    from o2o_afford_ros.tools.bench_node import Phase

    rates = sorted({float(r) for r in args.rates.split(",") if r.strip()})
    if 2.0 not in rates:
        raise ValueError("--rates must include 2 (the reference rate)")
    if args.duration <= 0:
        raise ValueError(f"--duration must be > 0, got {args.duration}")
    phases = [Phase(base_points, r, args.duration) for r in rates]
    if args.malformed_every:
        if args.malformed_every < 2:
            raise ValueError("--malformed-every must be 0 or >= 2")
        phases.append(Phase(base_points, rates[-1], 2 * args.duration, args.malformed_every))
    if args.large_points:
        if args.large_points <= base_points:
            raise ValueError(f"--large-points must exceed the scan's {base_points} points")
        phases += [Phase(args.large_points, r, args.duration) for r in (2.0, 10.0)]
    return phases


def _run(args) -> int:
    import json
    import sys
    from pathlib import Path

    from o2o_afford_ros.demo import scenes as demo_scenes
    from o2o_afford_ros.tools import bench_node as benchmark

    base = len(demo_scenes.load_shipped("placement").scene_xyz)
    phases = phases_from_args(args, base)
    try:
        report = benchmark.run(args.weights, args.task, phases, normals=args.normals,
                               progress=lambda line: print(line, file=sys.stderr, flush=True))
    except RuntimeError as exc:
        print(f"o2o bench-node: error: {exc}", file=sys.stderr)
        return 2
    print(f"bench-node: task {report['task']}, {report['cpu']} ({report['cores']} cores), "
          f"weights {report['weights']}")
    print(benchmark.table(report))
    line = json.dumps(report, sort_keys=True)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    print(line)
    return 0
