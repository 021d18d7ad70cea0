"""``o2o datagen``: simulate trials and write HDF5 shards + manifest.json (resumable)."""

from __future__ import annotations

import json

from o2o_core.config_flags import ConfigFlags, field_values, resolve
from sim_datagen.commands._args import (
    add_catalog_arguments,
    add_scan_flags,
    camera_from_args,
    catalog_from_args,
    parse_env_config,
)


def register(subparsers) -> None:
    """The flags: GenerationConfig's fields (defaults, types and help from the dataclass) + run options."""
    from sim_datagen.generation.plan import GenerationConfig

    p = subparsers.add_parser(
        "datagen", help="simulate labelled trials into HDF5 shards (resumable, parallel)",
        description="Simulate trials of TASK on SPLIT and write OUT/<task>/<split>/shard-*.h5 + manifest.json. "
                    "Rerunning the same command keeps finished shards and redoes the rest.")
    flags = ConfigFlags(p)
    flags.add_fields(GenerationConfig, "task", "split", "trials", "out", "workers")
    p.add_argument("--backend", default="local", help="local (processes) | ray")
    p.add_argument("--ray-address", default=None, help="join this Ray cluster instead of starting a local one")
    flags.add_fields(GenerationConfig, "seed", "trials_per_shard", "trials_per_scene")
    add_scan_flags(flags)
    flags.add_argument("--camera", default="open3d", help="camera backend: open3d (CPU) | sapien (Vulkan)")
    p.add_argument("--env-config", default="{}", help="JSON dict of task-environment options")
    flags.add_fields(GenerationConfig, "env_factory")
    add_catalog_arguments(p)
    flags.add_fields(GenerationConfig, "target_positives", "max_trials")
    p.add_argument("--measure-amortisation", type=int, default=0, metavar="K",
                   help="after generating, time K trials amortised vs rebuilt per trial; stored in the manifest")
    p.add_argument("--dry-run", action="store_true",
                   help="with --target-positives: run a short pilot, print the trials/s, positive rate and the "
                        "estimated wall-clock time to that many positives; writes nothing")
    p.add_argument("--pilot-scenes", type=int, default=3,
                   help="--dry-run: scenes in the pilot, --trials-per-scene trials each (default 3)")
    p.add_argument("--ray-workers", type=int, default=32,
                   help="--dry-run: also estimate for this many Ray workers (default 32)")
    flags.add_config_argument("trials-per-scene: 20")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def build_config(args):
    """GenerationConfig from parsed arguments, ``--config`` file applied (ValueError on bad values).

    Without ``--dry-run``, ``--trials`` and ``--out`` are required; a dry run uses 1 and '.'.
    """
    from sim_datagen.generation.plan import DEFAULT_ENV_FACTORY, GenerationConfig

    args = resolve(args)
    env_config = parse_env_config(args.env_config)
    if args.dry_run:
        if args.target_positives is None:
            raise ValueError("--dry-run estimates the time to --target-positives P; give P")
    else:
        for flag, value in (("--trials", args.trials), ("--out", args.out)):
            if value is None:
                raise ValueError(f"{flag} is required (unless --dry-run)")
    fields = field_values(args, GenerationConfig)
    fields["trials"] = 1 if args.trials is None else args.trials
    fields["out"] = "." if args.out is None else args.out
    fields["env_factory"] = fields["env_factory"] or DEFAULT_ENV_FACTORY
    return GenerationConfig(**fields, camera=camera_from_args(args, args.camera), env_config=env_config).validate()


def run(args) -> int:
    from sim_datagen.generation import WorkerDied, generate

    args = resolve(args)
    cfg = build_config(args)
    cfg.catalog = catalog_from_args(args, "datagen")
    if args.dry_run:
        return _dry_run(cfg, args)
    try:
        manifest = generate(cfg, backend=args.backend, ray_address=args.ray_address,
                            measure_amortisation=args.measure_amortisation, show_progress=not args.no_progress)
    except WorkerDied as exc:
        print(f"o2o datagen: error: {exc}")
        return 1
    run_info = manifest["runs"][-1]
    rate = run_info["trials_per_s"]
    print(f"{manifest['trials']} trials ({manifest['positives']} positive, "
          f"{(manifest['positive_rate'] or 0):.1%}) in {cfg.split_dir}; this run: {run_info['trials']} new trials, "
          f"{run_info['shards_kept']} shards kept, " + (f"{rate:.2f} trials/s" if rate else "nothing to do"))
    if "amortisation" in manifest:
        a = manifest["amortisation"]
        print(f"amortisation: {a['speedup']:.1f}x faster than rebuilding per trial "
              f"({a['amortised_s_per_trial'] * 1e3:.0f} vs {a['rebuilt_s_per_trial'] * 1e3:.0f} ms/trial)")
    return 0


def _dry_run(cfg, args) -> int:
    """The pilot and the estimate (sim_datagen.generation.pilot); writes nothing under --out."""
    from o2o_core.platform.cpu_features import cpu_features
    from sim_datagen.generation.pilot import estimate, human_estimate, run_pilot

    cfg.validate()
    if args.workers < 1 or args.ray_workers < 1:
        raise ValueError("--workers and --ray-workers must be >= 1")
    pilot = run_pilot(cfg, args.pilot_scenes)
    est = estimate(pilot, cfg.target_positives, cfg.workers, args.ray_workers)
    print(human_estimate(cfg, pilot, est))
    print(json.dumps({"task": cfg.task, "split": cfg.split, "dry_run": True, "pilot": pilot, "estimate": est,
                      "cpu": cpu_features().model}, sort_keys=True))
    return 0
