"""``o2o calibrate``: fit a score calibration on a validation split and store it beside the weights.

    o2o calibrate --weights o2o_core/weights/placement.safetensors --data DATA --task placement
                  [--split train_cat_test_shape] [--method auto|prior|temperature|isotonic]
                  [--holdout 0.5] [--eval-data EVAL_DATA] [--report-dir DIR] [--dry-run]
    o2o calibrate --run runs/placement-ours --data DATA --task placement

Scores every trial of DATA/<task>/<split> with the model as ``o2o eval`` does
(o2o_core.evaluation.scoring: the trials as simulated, the same subsampling seed), fits the
calibration (o2o_core/inference/calibration.py; ``auto``: the method of least log-loss
under cross-validation by scene) and writes it as ``<weights stem>.calibration.json``
beside the weights (``RUN/checkpoint.calibration.json`` for a run), which the Predictor,
the node and ``o2o predict`` then apply to every score they publish.

``--holdout F`` (default 0.5) keeps that fraction of the split's scenes (whole scenes,
never trials of one scene on both sides) out of the fit and reports on them; 0 fits on
every trial.  The report: ECE (15 equal-width bins, and equal-mass bins), log-loss, mean
score against success rate, and AP (unchanged by construction), before and after, on the
fitted trials, the held-out scenes and, with ``--eval-data``, the evaluation splits
(held-out shapes and held-out categories); ``--report-dir`` also writes report.json,
report.md and one reliability diagram (PNG) per set of trials.
"""

from __future__ import annotations

import argparse

from o2o_core.tasks import TASK_NAMES


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate", help="fit calibrated scores on a validation split; write <weights>.calibration.json",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--weights", help="a .safetensors checkpoint (e.g. o2o_core/weights/<task>.safetensors)")
    which.add_argument("--run", help="a training run directory (its checkpoint.safetensors)")
    p.add_argument("--data", required=True, help="dataset directory (DATA/<task>/<split>/shard-*.h5)")
    p.add_argument("--task", required=True, choices=TASK_NAMES)
    p.add_argument("--split", default="train_cat_test_shape",
                   help="the split to fit on (default: the validation split, train_cat_test_shape)")
    p.add_argument("--method", default="auto", choices=("auto", "prior", "temperature", "isotonic"))
    p.add_argument("--holdout", type=float, default=0.5, metavar="F",
                   help="fraction of the split's scenes kept out of the fit and reported on (default 0.5)")
    p.add_argument("--folds", type=int, default=5, help="cross-validation folds (by scene) of --method auto")
    p.add_argument("--eval-data", metavar="EVAL_DATA",
                   help="also report on EVAL_DATA/<task>/{train_cat_test_shape,test_cat}")
    p.add_argument("--bins", type=int, default=15, help="reliability bins (default 15)")
    p.add_argument("--report-dir", metavar="DIR", help="write report.json, report.md and reliability PNGs here")
    p.add_argument("--dry-run", action="store_true", help="report only; write no sidecar")
    p.add_argument("--seed", type=int, default=0, help="decides the held-out scenes, folds and point subsampling")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--device", default="auto", help="auto | cpu | cuda[:N]")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def scene_ids(dataset, indices):
    """A scene id [T] per trial of ``indices``: trials of one scan (shard, scan row) share one."""
    import numpy as np

    keys = np.stack([np.asarray(dataset.shard_index)[indices], np.asarray(dataset.scan_index)[indices]], 1)
    return np.unique(keys, axis=0, return_inverse=True)[1].reshape(-1)


def holdout_mask(scenes, fraction: float, seed: int):
    """[T] bool: the trials of round(fraction x scenes) scenes drawn with (seed, 31); the rest fit."""
    import numpy as np

    if not 0.0 <= fraction < 1.0:
        raise ValueError(f"--holdout must be in [0, 1), got {fraction}")
    count = int(scenes.max()) + 1
    held = int(round(fraction * count))
    if fraction > 0 and (held < 1 or count - held < 2):
        raise ValueError(f"the split has {count} scenes: too few to hold {fraction:g} of them out")
    chosen = np.random.default_rng([seed, 31]).permutation(count)[:held]
    return np.isin(scenes, chosen)


def summarize(logits, labels, scenes, calibration, bins: int, seed: int) -> dict:
    """Before/after calibration summaries (o2o_core/inference/calibration.py), AP, the
    equal-width reliability bins (count, mean score, success rate per bin; JSON lists, NaN
    as None), and the scene-bootstrap 95 % intervals of the ECE before, after and of its
    change, of one set."""
    from o2o_core.evaluation.metrics import average_precision
    from o2o_core.inference.calibration import (
        calibration_summary,
        ece_change_interval,
        reliability_bins,
        sigmoid,
    )

    def side(probs):
        table = reliability_bins(probs, labels, bins)
        listed = {k: [None if v != v else float(v) for v in table[k]] for k in ("mean_score", "rate", "lower")}
        return {**calibration_summary(probs, labels, bins), "ap": average_precision(probs, labels),
                "reliability": {**listed, "count": table["count"].tolist()}}

    raw = sigmoid(logits)
    cal = calibration.apply(logits, logits=True)
    return {"before": side(raw), "after": side(cal),
            "ece_interval": ece_change_interval(raw, cal, labels, scenes, bins, seed=seed)}


def markdown(report: dict) -> str:
    """The report's table: one row per set of trials, before -> after."""
    cal = report["calibration"]
    lines = [f"{report['task']}: {cal['method']} ({report['description']}), fitted on {cal['fitted_on']['trials']} "
             f"trials of {cal['fitted_on']['scenes']} scenes of `{cal['fitted_on']['split']}` "
             f"(positive rate {cal['positive_rate']:.3f})", "",
             "| trials | n (pos.) | success rate | mean score | ECE | ECE change [95 % CI] | ECE (equal mass) "
             "| log-loss | AP |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, s in report["sets"].items():
        b, a = s["before"], s["after"]
        lo, hi = s["ece_interval"]["change"]
        lines.append(f"| {name} | {a['trials']} ({a['positives']}) | {a['positive_rate']:.3f} | "
                     f"{b['mean_score']:.3f} → {a['mean_score']:.3f} | {b['ece']:.3f} → {a['ece']:.3f} | "
                     f"{a['ece'] - b['ece']:+.3f} [{lo:+.3f}, {hi:+.3f}] | "
                     f"{b['ece_equal_mass']:.3f} → {a['ece_equal_mass']:.3f} | "
                     f"{b['log_loss']:.3f} → {a['log_loss']:.3f} | {b['ap']:.4f} → {a['ap']:.4f} |")
    cv = cal.get("selection", {}).get("cv_log_loss", {})
    lines += ["", f"ECE: {report['bins']} equal-width bins (equal mass: {report['bins']} bins of equal count); "
              "intervals: 1000 bootstrap draws of whole scenes."]
    if cv:
        lines += ["", "Cross-validated log-loss of the fit trials (folds by scene): "
                  + ", ".join(f"{m} {v:.4f}" if v is not None else f"{m} (cannot fit)" for m, v in cv.items())]
    return "\n".join(lines) + "\n"


def _score(model, dataset, indices, args, trained: dict, desc: str) -> dict:
    from o2o_core.evaluation.scoring import score_trials

    return score_trials(model, dataset, indices, batch_size=args.batch_size, device=args.device_resolved,
                        seed=args.seed, scene_points=trained.get("scene_points"),
                        object_points=trained.get("object_points"), progress=not args.no_progress, desc=desc)


def _dataset(data, task: str, split: str):
    from o2o_core.data import TrialDataset
    from o2o_core.data.splits import split_path

    dataset = TrialDataset(split_path(data, task, split))
    if dataset.task != task:
        raise ValueError(f"{data}/{task}/{split} holds {dataset.task} trials, not {task}")
    return dataset


def run(args) -> int:
    import json
    from pathlib import Path

    import numpy as np

    from o2o_core.data.splits import EVAL_SPLITS, split_path
    from o2o_core.evaluation.runs import resolve_checkpoint
    from o2o_core.inference.calibration import (
        fit_calibration,
        reliability_figure,
        save_calibration,
        sidecar_path,
        sigmoid,
    )
    from o2o_core.models.checkpoint import load_checkpoint
    from o2o_core.platform.devices import resolve_device
    from o2o_core.platform.provenance import portable_path

    if args.threads:
        import torch
        torch.set_num_threads(args.threads)
    checkpoint = resolve_checkpoint(args.weights or args.run)
    model, meta = load_checkpoint(str(checkpoint), device="cpu")
    if model.task != args.task:
        raise ValueError(f"{checkpoint} holds {model.task} weights, not {args.task}")
    args.device_resolved = resolve_device(args.device)
    model = model.to(args.device_resolved)
    trained = (meta.get("extra") or {}).get("train_config") or {}
    dataset = _dataset(args.data, args.task, args.split)
    if int(dataset.labels.sum()) == 0:
        raise ValueError(f"{args.task}/{args.split} under {args.data} has no positive trial: nothing to calibrate on")
    every = np.arange(len(dataset))
    scenes = scene_ids(dataset, every)
    held = holdout_mask(scenes, args.holdout, args.seed)
    fit = ~held
    if int(dataset.labels[fit].sum()) == 0:
        raise ValueError(f"the fitting scenes of {args.task}/{args.split} have no positive trial")
    scored = _score(model, dataset, every, args, trained, f"{args.task} {args.split}")
    logits, labels = scored["logits"], scored["labels"]
    generated = (dataset.manifests or [{}])[0]
    fitted_on = {"split": args.split, "task": args.task,
                 "data_seed": (generated.get("config") or {}).get("seed"),
                 "generator_version": generated.get("generator_version"),
                 "trials": int(fit.sum()), "positives": int(labels[fit].sum()),
                 "scenes": int(len(np.unique(scenes[fit]))),
                 "holdout": {"fraction": args.holdout, "seed": args.seed, "trials": int(held.sum()),
                             "scenes": int(len(np.unique(scenes[held])))}}
    calibration = fit_calibration(logits[fit], labels[fit], scenes[fit], args.method, args.folds, args.seed,
                                  task=args.task, weights_sha256=meta["weights_sha256"], fitted_on=fitted_on)
    sets = {f"{args.split} (fit)": (logits[fit], labels[fit], scenes[fit])}
    if held.any():
        sets[f"{args.split} (held-out scenes)"] = (logits[held], labels[held], scenes[held])
    for split in EVAL_SPLITS if args.eval_data else ():
        if split_path(args.eval_data, args.task, split, required=False) is None:
            print(f"note: no {args.task}/{split} under {args.eval_data}; not reported")
            continue
        ds = _dataset(args.eval_data, args.task, split)
        result = _score(model, ds, np.arange(len(ds)), args, trained, f"{args.task} {split}")
        sets[f"{split} (evaluation)"] = (result["logits"], result["labels"], scene_ids(ds, result["trials"]))
    report = {"task": args.task, "checkpoint": portable_path(checkpoint), "weights_sha256": meta["weights_sha256"],
              "calibration": calibration.to_json(), "description": calibration.describe(), "bins": args.bins,
              "sets": {name: summarize(z, y, g, calibration, args.bins, args.seed) for name, (z, y, g) in sets.items()}}
    table = markdown(report)
    print(table, end="")
    if not args.dry_run:
        path = save_calibration(calibration, sidecar_path(checkpoint))
        print(f"wrote {path}")
    if args.report_dir:
        out = Path(args.report_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "report.json").write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
        (out / "report.md").write_text(table)
        for name, (z, y, _) in sets.items():
            slug = name.replace(" (", "-").replace(")", "").replace(" ", "-")
            reliability_figure(out / f"reliability-{slug}.png",
                               {"raw": (sigmoid(z), y), calibration.method: (calibration.apply(z, logits=True), y)},
                               args.bins, f"{args.task}: {name}")
        print(f"wrote {out}/report.json, report.md and {len(sets)} reliability diagrams")
    return 0
