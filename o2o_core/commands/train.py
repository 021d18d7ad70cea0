"""``o2o train``: train one method on one task's ``train_cat_train_shape`` split.

    o2o train --task placement --data data --out runs/placement-ours [--method ours]
              [--preset small|paper] [--steps N] [--queries Q] [--resume] [--init WEIGHTS]
    torchrun --nproc_per_node 2 -m o2o_core.cli train ...      # DDP, same flags

Writes RUN/checkpoint.safetensors + .json (latest weights), RUN/checkpoints/step-*.*,
RUN/train_state.pt (for --resume), RUN/log.csv and RUN/tb/ (TensorBoard).
Validation (loss, accuracy, AP, F-score in the log) uses DIR/<task>/train_cat_test_shape
when it exists, as the reference trainer does; no checkpoint is selected by it (the last
one is the result), so evaluation on that split stays fair.
``--init WEIGHTS`` starts from trained weights of the same method, preset and task (e.g. the
shipped o2o_core/weights/<task>.safetensors) with a fresh optimiser
(o2o_core/training/init_weights.py); the file and its sha256 go into the run's train_config.
"""

from __future__ import annotations

import argparse

_TASKS = ("placement", "fitting", "pushing", "stacking")
_METHODS = ("ours", "b-posnor", "b-bbox", "b-3branch", "ablated")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "train", help="train an affordance network on simulated trials",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", required=True, choices=_TASKS)
    p.add_argument("--data", required=True, help="dataset directory (DIR/<task>/<split>/shard-*.h5)")
    p.add_argument("--out", required=True, help="run directory for checkpoints and logs")
    p.add_argument("--method", default="ours", choices=_METHODS)
    p.add_argument("--preset", default="small", choices=("small", "paper"))
    p.add_argument("--steps", type=int, default=1000, help="total optimisation steps (default 1000)")
    p.add_argument("--resume", action="store_true", help="continue RUN from its last checkpoint")
    p.add_argument("--init", default=None, metavar="WEIGHTS",
                   help="start from these weights (a .safetensors of the same method, preset and task, e.g. "
                        "o2o_core/weights/<task>.safetensors) with a fresh optimiser; recorded in the run")
    p.add_argument("--batch-size", type=int, default=32, help="global batch, half positives (default 32)")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--lr-decay", type=float, default=0.9, help="StepLR factor (default 0.9)")
    p.add_argument("--lr-decay-every", type=int, default=5000, help="steps between decays (default 5000)")
    p.add_argument("--weight-decay", type=float, default=1e-5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="auto", help="auto | cpu | cuda[:N] (default auto)")
    p.add_argument("--amp", default="none", choices=("none", "bf16"),
                   help="bf16 autocast for the network (default none: float32); on a CPU without native "
                        "bf16 (AMX / AVX512-BF16) the run stays float32 and warns")
    p.add_argument("--queries", type=int, default=1, metavar="Q",
                   help="trials per scanned scene in a batch: batch-size/Q scans (even) x Q trials, each "
                        "scan and acting object encoded once (default 1: one query per sample)")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    p.add_argument("--workers", type=int, default=0, help="DataLoader worker processes (default 0)")
    p.add_argument("--checkpoint-every", type=int, default=500, help="steps (0: only at the end)")
    p.add_argument("--val-every", type=int, default=250, help="steps (0: only at the end)")
    p.add_argument("--val-size", type=int, default=512, help="validation trials (0: no validation)")
    p.add_argument("--log-every", type=int, default=10, help="steps between log.csv rows")
    p.add_argument("--scene-points", type=int, default=None,
                   help="scene points fed per sample (default: the preset's n; smaller only for smoke tests)")
    p.add_argument("--object-points", type=int, default=None,
                   help="object points fed per sample (default: the preset's m)")
    p.add_argument("--yaw-range", type=float, default=None,
                   help="yaw augmentation, degrees (default: 180, pushing 0)")
    p.add_argument("--scale-jitter", type=float, default=0.05, help="scale augmentation (default 0.05)")
    p.add_argument("--no-mirror", action="store_true", help="no y-mirror augmentation")
    p.add_argument("--no-augmented-negatives", action="store_true",
                   help="placement/fitting: do not add applicable-but-not-possible negatives")
    p.add_argument("--no-category-balance", action="store_true", help="sample trials uniformly")
    p.add_argument("--no-tensorboard", action="store_true")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def build_config(args):
    """TrainConfig from parsed arguments (ValueError on bad values)."""
    from o2o_core.training.config import AugmentConfig, DEFAULT_YAW_RANGE_DEG, TrainConfig

    yaw = DEFAULT_YAW_RANGE_DEG[args.task] if args.yaw_range is None else args.yaw_range
    return TrainConfig(
        task=args.task, method=args.method, preset=args.preset, steps=args.steps,
        batch_size=args.batch_size, lr=args.lr, lr_decay=args.lr_decay,
        lr_decay_every=args.lr_decay_every, weight_decay=args.weight_decay,
        augmented_negatives=False if args.no_augmented_negatives else None,
        category_balanced=not args.no_category_balance,
        augment=AugmentConfig(yaw_range_deg=yaw, mirror_y=not args.no_mirror,
                              scale_jitter=args.scale_jitter),
        seed=args.seed, checkpoint_every=args.checkpoint_every, val_every=args.val_every,
        log_every=args.log_every, val_size=args.val_size, num_workers=args.workers,
        threads=args.threads, device=args.device, amp=args.amp,
        scene_points=args.scene_points, object_points=args.object_points, queries=args.queries,
        init=getattr(args, "init", None))


def _check_resume(config, run_dir) -> dict:
    """--resume must repeat the run's settings (only --steps may grow); returns the saved config."""
    import json
    from pathlib import Path

    meta_path = Path(run_dir) / "checkpoint.json"
    if not meta_path.exists():
        raise FileNotFoundError(f"--resume: {meta_path} does not exist")
    meta = json.loads(meta_path.read_text())
    saved = meta.get("train_config") or (meta.get("extra") or {}).get("train_config") or {}
    for key in ("task", "method", "preset", "batch_size", "seed", "lr", "lr_decay_every", "queries"):
        if key in saved and saved[key] != getattr(config, key):
            raise ValueError(f"--resume: the run was trained with {key}={saved[key]!r}, "
                             f"this command says {getattr(config, key)!r}")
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
    val_path = split_path(args.data, args.task, EVAL_SPLITS[0], required=False) if config.val_size else None
    val_data = TrialDataset(val_path) if val_path is not None else None
    result = train(config, train_data, run_dir, val_data=val_data, resume=args.resume,
                   progress=not args.no_progress, tensorboard=not args.no_tensorboard)
    val = result.get("val") or {}
    ap = f", val AP {val['val_ap']:.3f}" if "val_ap" in val else ""
    print(f"trained {args.task}/{args.method} to step {result['step']} in {result['train_seconds']:.0f} s "
          f"({result['samples_per_s']:.1f} samples/s){ap}; weights: {result['checkpoint']}")
    return 0
