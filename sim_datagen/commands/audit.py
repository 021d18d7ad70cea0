"""``o2o audit``: the generator's fast labels against a slow, reference-faithful re-simulation."""

from __future__ import annotations

import json

from o2o_core.config_flags import ConfigFlags
from sim_datagen.commands._args import (
    add_catalog_arguments,
    add_scan_flags,
    camera_from_args,
    catalog_from_args,
    parse_env_config,
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "audit", help="check the generator's labels against a slow reference-faithful re-simulation",
        description="Generate TRIALS trials of TASK on SPLIT the fast way (the generator's path: one scene "
                    "build and scan, trials restored from its snapshot, every shortcut on), re-simulate each "
                    "of the same trials the slow way (fresh scene rebuild, PhysX sleeping off, no early "
                    "exits, full step counts) and compare the labels. Prints a summary, then one JSON line. "
                    "Exits 0 whatever the agreement (it is a measurement).")
    p.add_argument("--task", required=True, help="placement | fitting | pushing | stacking")
    p.add_argument("--split", required=True, help="train_cat_train_shape | train_cat_test_shape | test_cat")
    p.add_argument("--trials", type=int, required=True, help="trials to audit (discards included)")
    p.add_argument("--seed", type=int, default=0, help="master seed (default 0); same seed, same trials")
    p.add_argument("--workers", type=int, default=1, help="worker processes, one scene at a time each (default 1)")
    p.add_argument("--out", default=None, help="write every trial's record and the result to DIR/audit-<task>-<split>-seed<K>.json")
    p.add_argument("--trials-per-scene", type=int, default=10,
                   help="trials sampled from one built and scanned scene (default 10)")
    add_scan_flags(ConfigFlags(p))
    p.add_argument("--env-config", default="{}",
                   help="JSON dict of task-environment options for both paths (not the audit's own "
                        "rebuild_per_trial / reference_mode / use_sleep)")
    p.add_argument("--env-factory", default=None, help="module:function building a custom environment (tests)")
    add_catalog_arguments(p)
    p.add_argument("--max-disagreements", type=int, default=10, help="disagreements listed in the JSON (default 10)")
    p.add_argument("--job", type=int, action="append", default=None, metavar="J",
                   help="re-run only job J (a disagreement's \"job\"; same trials as in the full run); repeatable")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from sim_datagen.generation import WorkerDied
    from sim_datagen.generation.audit import AuditConfig, human_summary, run_audit
    from sim_datagen.generation.plan import DEFAULT_ENV_FACTORY

    env_config = parse_env_config(args.env_config)
    cfg = AuditConfig(task=args.task, split=args.split, trials=args.trials, seed=args.seed, workers=args.workers,
                      trials_per_scene=args.trials_per_scene, n_points=args.points,
                      object_points=args.object_points, camera=camera_from_args(args, "open3d"),
                      env_config=env_config, env_factory=args.env_factory or DEFAULT_ENV_FACTORY,
                      max_disagreements=args.max_disagreements, only_jobs=args.job).validate()
    cfg.catalog = catalog_from_args(args, "audit")
    out = Path(args.out) if args.out else None
    if out is not None and out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a directory")
    try:
        result, records = run_audit(cfg, show_progress=not args.no_progress)
    except WorkerDied as exc:
        print(f"o2o audit: error: {exc}")
        return 1
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        path = out / f"audit-{cfg.task}-{cfg.split}-seed{cfg.seed}.json"
        path.write_text(json.dumps({"result": result, "records": records}, indent=1) + "\n")
        result["records_file"] = str(path)
    print(human_summary(result))
    print(json.dumps(result, sort_keys=True))
    return 0
