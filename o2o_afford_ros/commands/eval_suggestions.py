"""``o2o eval-suggestions``: simulate the node's top-k start poses in fresh scenes (closed loop).

The work is o2o_afford_ros/tools/suggestion_eval.py (scene jobs, records, resume) and
suggestion_summary.py (the JSON); the figure is o2o_core/evaluation/suggestion_figure.py.  Bad input -> one line, exit 2.
"""

from __future__ import annotations


def register(subparsers) -> None:
    """Add the ``eval-suggestions`` sub-parser."""
    p = subparsers.add_parser(
        "eval-suggestions", help="simulate the node's top-k suggested start poses in fresh scenes "
                                 "(success@1/@k vs random, a geometric heuristic and an oracle)",
        description="For SCENES fresh scenes of each task and split (their own seeds), build and scan the "
                    "scene and draw the held object as o2o datagen does, run the node's pipeline on the scan "
                    "with the node's parameters, and simulate every suggested start pose with the task "
                    "environment. Writes the summary JSON to --out and a figure (success@1 by method) beside "
                    "it; per-scene records go to --records (resumable: the same command continues).")
    p.add_argument("--task", nargs="+", required=True, help="placement | fitting | pushing | stacking")
    p.add_argument("--split", nargs="+", default=["train_cat_test_shape", "test_cat"],
                   help="splits (default: train_cat_test_shape test_cat)")
    p.add_argument("--scenes", type=int, required=True, help="scenes per task and split")
    p.add_argument("--out", required=True, help="summary JSON path (the figure: same name, .png)")
    p.add_argument("--weights", action="append", default=[], metavar="NAME=PATH",
                   help="a method to evaluate (repeatable; '{task}' in PATH becomes the task); default "
                        "ours=the shipped weights o2o_core/weights/<task>.safetensors")
    p.add_argument("--top-k", type=int, default=5, help="suggestions simulated per scene, k (default 5)")
    p.add_argument("--oracle-draws", type=int, default=20,
                   help="random applicable points simulated per scene for the oracle, N >= 20 (default 20)")
    p.add_argument("--param", action="append", default=[], metavar="NAME:=VALUE",
                   help="a node parameter (repeatable), e.g. yaw_samples:=4 suggestion_min_distance:=0.1")
    p.add_argument("--scan-normals", action="store_true",
                   help="publish the scan's own normals with the cloud (default: x, y, z only; the node "
                        "estimates normals facing the sensor)")
    p.add_argument("--seed", type=int, default=0, help="master seed of the scenes (default 0)")
    p.add_argument("--workers", type=int, default=1, help="worker processes, one scene at a time each")
    p.add_argument("--records", default=None,
                   help="folder of the per-scene records (default ~/.cache/o2o-afford/eval-suggestions/<digest>)")
    p.add_argument("--points", type=int, default=10000, help="scan points after FPS (default 10000, as datagen)")
    p.add_argument("--object-points", type=int, default=1000, help="acting-object cloud size (default 1000)")
    p.add_argument("--env-config", default="{}", help="JSON dict of task-environment options")
    p.add_argument("--env-factory", default=None, help="module:function building a custom environment")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def parse_weights(items: list[str]) -> dict:
    """``NAME=PATH`` items -> {name: path} in order; default {"ours": ""} (the shipped weights)."""
    if not items:
        return {"ours": ""}
    out: dict = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise ValueError(f"--weights wants NAME=PATH, got {item!r}")
        if name in out:
            raise ValueError(f"--weights names {name!r} twice")
        out[name] = path
    return out


def run(args) -> int:
    import json
    from pathlib import Path

    from o2o_afford_ros.tools.replay_offline import parse_param
    from o2o_afford_ros.tools.suggestion_eval import SuggestionEvalConfig, default_records_dir
    from o2o_afford_ros.tools.suggestion_eval import run as run_eval
    from o2o_core.evaluation.suggestion_figure import success_figure

    if args.oracle_draws < 20:
        raise ValueError(f"--oracle-draws must be >= 20 (the oracle estimate), got {args.oracle_draws}")
    try:
        env_config = json.loads(args.env_config)
    except json.JSONDecodeError as exc:
        raise ValueError(f"--env-config is not valid JSON: {exc}") from None
    if not isinstance(env_config, dict):
        raise ValueError("--env-config must be a JSON object")
    params = dict(parse_param(p) for p in args.param)
    if "top_k" in params:
        raise ValueError("give k as --top-k, not --param top_k:=...")
    cfg = SuggestionEvalConfig(tasks=list(args.task), splits=list(args.split), scenes=args.scenes, records="",
                               seed=args.seed, workers=args.workers, methods=parse_weights(args.weights),
                               top_k=args.top_k, oracle_draws=args.oracle_draws, node_params=params,
                               scan_normals=args.scan_normals, n_points=args.points,
                               object_points=args.object_points, env_config=env_config,
                               **({"env_factory": args.env_factory} if args.env_factory else {}))
    cfg.validate()
    for task in cfg.tasks:                       # missing weights -> one line now, not in a worker
        for name in cfg.methods:
            try:
                cfg.weights_path(task, name)
            except FileNotFoundError as exc:
                raise ValueError(str(exc)) from None
    cfg.records = str(Path(args.records).expanduser() if args.records else default_records_dir(cfg))
    summary, _ = run_eval(cfg, show_progress=not args.no_progress)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".partial")
    partial.write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n")
    partial.replace(out)
    figure = out.with_suffix(".png")
    success_figure(summary, figure)
    k = cfg.top_k
    for task, splits in summary["results"].items():
        for split, block in splits.items():
            cells = "; ".join(f"{name} {_pct(m['success_at_1'])} @1, {_pct(m['success_at_k'])} @{k}"
                              for name, m in block["methods"].items())
            print(f"{task}/{split} ({block['scenes']} scenes, oracle {_pct(block['oracle'])}): {cells}")
    print(f"wrote {out} and {figure}; records {cfg.records} "
          f"({summary['run']['scenes_run']} scenes run now, {summary['run']['wall_s']:.0f} s)")
    return 0


def _pct(r: dict) -> str:
    return "-" if r["rate"] is None else f"{100 * r['rate']:.0f} %"
