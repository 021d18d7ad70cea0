"""``o2o train``: train one method on one task's ``train_cat_train_shape`` split.

    o2o train --task placement --data data --out runs/placement-ours [--method ours]
              [--preset small|paper] [--steps N] [--queries Q] [--resume] [--init WEIGHTS]
    torchrun --nproc_per_node 2 -m o2o_core.cli train ...      # DDP, same flags

Writes RUN/checkpoint.safetensors + .json (latest weights), RUN/checkpoints/step-*.*,
RUN/train_state.pt (for --resume), RUN/log.csv and RUN/tb/ (TensorBoard).
Validation (loss, accuracy, AP, its bootstrap error, F-score in the log) scores all of
DIR/<task>/train_cat_test_shape when it exists, as the reference trainer does (``--val-size
N``: a seeded subset of N trials, for quick runs); no checkpoint is selected by it (the last
one is the result), so evaluation on that split stays fair.
The recipe (docs/training.md): natural pools (``--sampler``), a cosine learning rate over
the step budget (``--lr-schedule``, ``--lr-min``, ``--lr-warmup``, ``--lr-horizon``), and
the checkpoints hold an exponential moving average of the weights (``--ema-decay``),
optionally with recomputed BatchNorm statistics (``--bn-recompute``); ``--sampler
category-balanced --lr-schedule step --ema-decay 0`` is the recipe before.  ``--resume``
must repeat the run's recipe, and with the cosine its horizon.
``--init WEIGHTS`` starts from trained weights of the same method, preset and task (e.g. the
shipped o2o_core/weights/<task>.safetensors) with a fresh optimiser
(o2o_core/training/init_weights.py); the file and its sha256 go into the run's train_config.
"""

from __future__ import annotations

import argparse
import math

from o2o_core.config_flags import ConfigFlags, field_values, resolve


def register(subparsers) -> None:
    """The flags: TrainConfig's fields (defaults, types and help from the dataclass) + run options."""
    from o2o_core.training.config import AugmentConfig, TrainConfig

    p = subparsers.add_parser(
        "train", help="train an affordance network on simulated trials",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    flags = ConfigFlags(p)
    flags.add_fields(TrainConfig, "task")
    p.add_argument("--data", required=True, help="dataset directory (DIR/<task>/<split>/shard-*.h5)")
    p.add_argument("--out", required=True, help="run directory for checkpoints and logs")
    flags.add_fields(TrainConfig, "method", "preset", "steps")
    p.add_argument("--resume", action="store_true", help="continue RUN from its last checkpoint")
    flags.add_fields(TrainConfig, "init", "batch_size", "lr", "lr_schedule", "lr_min", "lr_warmup", "lr_horizon",
                     "lr_decay", "lr_decay_every", "weight_decay", "ema_decay", "bn_recompute", "sampler",
                     "seed", "device", "amp", "queries", "threads", "num_workers", "checkpoint_every",
                     "val_every", "val_size", "log_every", "scene_points", "object_points")
    flags.add_fields(AugmentConfig, "yaw_range_deg", "scale_jitter", "mirror_y")
    flags.add_fields(TrainConfig, "augmented_negatives")
    p.add_argument("--no-tensorboard", action="store_true")
    flags.add_config_argument("batch-size: 64")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def build_config(args):
    """TrainConfig from parsed arguments, ``--config`` file applied (ValueError on bad values)."""
    from o2o_core.training.config import DEFAULT_YAW_RANGE_DEG, AugmentConfig, TrainConfig

    args = resolve(args)
    augment = field_values(args, AugmentConfig)
    if augment["yaw_range_deg"] is None:
        augment["yaw_range_deg"] = DEFAULT_YAW_RANGE_DEG[args.task]
    return TrainConfig(**field_values(args, TrainConfig), augment=AugmentConfig(**augment))


#: Settings a resumed run must repeat (a run from before the recipe fields has LEGACY_RECIPE's).
RESUME_KEYS = ("task", "method", "preset", "batch_size", "seed", "lr", "lr_decay_every", "queries",
               "sampler", "lr_schedule", "ema_decay", "bn_recompute")
#: ... and those of the cosine schedule.
COSINE_RESUME_KEYS = ("lr_min", "lr_warmup")


def _check_resume(config, run_dir) -> dict:
    """--resume must repeat the run's settings (only --steps may grow, and with the cosine
    schedule only up to its horizon unless the horizon stays); returns the saved config."""
    import json
    from pathlib import Path

    from o2o_core.training.config import stored_recipe

    meta_path = Path(run_dir) / "checkpoint.json"
    if not meta_path.exists():
        raise FileNotFoundError(f"--resume: {meta_path} does not exist")
    meta = json.loads(meta_path.read_text())
    saved = meta.get("train_config") or (meta.get("extra") or {}).get("train_config") or {}
    recipe = stored_recipe(saved) if saved else {}
    keys = RESUME_KEYS + (COSINE_RESUME_KEYS if config.lr_schedule == "cosine" else ())
    for key in keys:
        if key in recipe and recipe[key] != getattr(config, key):
            flag = "--" + key.replace("_", "-")
            raise ValueError(f"--resume: the run was trained with {key}={recipe[key]!r}, "
                             f"this command says {getattr(config, key)!r} (give {flag} {recipe[key]})")
    if config.lr_schedule == "cosine" and "steps" in saved:
        horizon = saved.get("lr_horizon") or saved["steps"]
        if horizon != config.schedule_horizon:
            raise ValueError(
                f"--resume: the run's cosine schedule reaches --lr-min at step {horizon}, this command's at "
                f"{config.schedule_horizon}; give --lr-horizon {horizon} to continue it (steps past the horizon "
                f"train at --lr-min), or start a new run with the budget as --steps")
    return saved


def run(args) -> int:
    from pathlib import Path

    from o2o_core.training.omp import prefer_passive_wait

    prefer_passive_wait()                   # before torch loads (o2o_core/training/omp.py)
    from o2o_core.data import TrialDataset
    from o2o_core.data.splits import EVAL_SPLITS, TRAIN_SPLIT, split_path
    from o2o_core.training.trainer import train

    config = build_config(args)
    run_dir = Path(args.out)
    if args.resume:
        if config.init is not None:
            raise ValueError("--init starts a new run from weights; --resume continues RUN from its own")
        saved = _check_resume(config, run_dir)
        config.init, config.init_sha256 = saved.get("init"), saved.get("init_sha256")   # kept in the record
    elif (run_dir / "checkpoint.safetensors").exists():
        raise ValueError(f"{run_dir} already holds a run; pass --resume to continue it or choose another --out")
    if config.init is not None and not args.resume:
        from o2o_core.training.init_weights import check_init_weights

        config.init_sha256 = check_init_weights(config.init, config.method, config.preset, config.task)["sha256"]
    train_data = TrialDataset(split_path(args.data, args.task, TRAIN_SPLIT))
    val_path = split_path(args.data, args.task, EVAL_SPLITS[0], required=False) if config.val_size != 0 else None
    val_data = TrialDataset(val_path) if val_path is not None else None
    result = train(config, train_data, run_dir, val_data=val_data, resume=args.resume,
                   progress=not args.no_progress, tensorboard=not args.no_tensorboard)
    val = result.get("val") or {}
    ap = f", val AP {val['val_ap']:.3f}" if "val_ap" in val else ""
    if math.isnan(result["samples_per_s"]):         # resumed at or past --steps: no step ran now
        print(f"{args.task}/{args.method} is already at step {result['step']} "
              f"({result['train_seconds']:.0f} s of training); nothing to train; weights: {result['checkpoint']}")
    else:
        print(f"trained {args.task}/{args.method} to step {result['step']} in {result['train_seconds']:.0f} s "
              f"({result['samples_per_s']:.1f} samples/s){ap}; weights: {result['checkpoint']}")
    return 0
