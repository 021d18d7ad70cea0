"""``o2o eval``: F-score and AP (threshold 0.5), ROC-AUC and rate-matched AP of trained runs
on the held-out splits.

    o2o eval --task placement --data data --runs runs/placement-ours runs/placement-b-bbox
             [--out report.json] [--markdown table.md] [--figures DIR] [--by-category]
             [--reuse earlier.json ... [--carry-over STEP]] [--train-data DIR | --reference-rate R]
    o2o eval --from-reports r1.json r2.json ... --markdown table.md [--ablation] [--by-category]

Evaluates every trial of DIR/<task>/train_cat_test_shape and DIR/<task>/test_cat as it
was simulated (no augmentation, no rebalancing).  A RUN is a training run directory
(its checkpoint.safetensors) or a .safetensors file (e.g. o2o_core/weights/<task>.safetensors).
Prints the paper-style table (cells "train-category test shapes / test categories"), the
same table of the rate-independent metrics (ROC-AUC, and the AP at a reference positive
rate pi_ref: the training split's, from its manifest under ``--train-data`` or ``--data``,
else from the training data the checkpoints record; o2o_core/evaluation/rate_metrics.py),
the reference rate and where it comes from, and every run's AP, rate-matched AP and AUC
with 95 % bootstrap intervals; ``--by-category`` adds each run's AP, rate-matched AP and
AUC per scene and acting-object category of every split.
The report records each evaluated trial's categories and every run's per-trial scores.
``--reuse`` takes a run's scores from an earlier report instead of scoring it again when
they are the same weights (sha256) on the same trials (o2o_core/evaluation/reuse.py);
``--carry-over STEP`` also keeps the reused reports' entries of the other methods at training
step STEP, scored on the same trials, whose checkpoints may be gone (a report completed after
its run directories were lost).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from o2o_core.tasks import TASK_NAMES


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "eval", help="evaluate trained runs: F-score / AP per split, tables, figures",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", choices=TASK_NAMES)
    p.add_argument("--data", help="dataset directory (DIR/<task>/<split>/shard-*.h5)")
    p.add_argument("--runs", nargs="+", help="run directories or .safetensors checkpoints")
    p.add_argument("--out", help="write the JSON report here")
    p.add_argument("--markdown", help="write the Markdown table here")
    p.add_argument("--from-reports", nargs="+", metavar="REPORT",
                   help="no evaluation: build the table from earlier --out reports")
    p.add_argument("--ablation", action="store_true", help="the ablation table (Ablated vs Ours)")
    p.add_argument("--max-trials", type=int, default=None, help="evaluate a seeded subset per split")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--device", default="auto", help="auto | cpu | cuda[:N]")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    p.add_argument("--seed", type=int, default=0, help="decides subsets and point subsampling")
    p.add_argument("--by-category", action="store_true",
                   help="also print each run's AP per scene and acting-object category of every split")
    p.add_argument("--figures", help="write Fig.5/Fig.6-style PNGs of each run here")
    p.add_argument("--figure-count", type=int, default=3, help="scenes per heatmap figure")
    p.add_argument("--reuse", nargs="+", metavar="REPORT", default=(),
                   help="earlier --out reports: a run whose weights (sha256) these already scored on the "
                        "same trials is copied from them, not scored again (--out may name one of them)")
    p.add_argument("--carry-over", type=int, metavar="STEP", default=None,
                   help="with --reuse: also keep their entries of methods not among --runs that were "
                        "trained STEP steps and scored the same trials (their checkpoints need not exist; "
                        "marked carried_over)")
    p.add_argument("--train-data", metavar="DIR",
                   help="where the training split is (DIR/<task>/train_cat_train_shape/manifest.json): its "
                        "positive rate is the rate-matched AP's reference (default: --data, then the training "
                        "data the checkpoints record)")
    p.add_argument("--reference-rate", type=float, default=None, metavar="R",
                   help="the rate-matched AP's reference positive rate in (0, 1), instead of the training split's")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def resolve_checkpoint(run: str) -> Path:
    """RUN dir -> RUN/checkpoint.safetensors; a .safetensors path -> itself."""
    path = Path(run)
    if path.is_dir():
        path = path / "checkpoint.safetensors"
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    return path


def _table(reports, ablation: bool) -> str:
    """The paper-style table, the same of the rate-independent metrics, the reference rates
    and every run's metrics with their intervals (Markdown)."""
    from o2o_core.evaluation.rate_metrics import interval_table, rate_table, reference_note
    from o2o_core.evaluation.report import ABLATION_METHODS, COMPARISON_METHODS, markdown_table

    methods = ABLATION_METHODS if ablation else COMPARISON_METHODS
    return (markdown_table(reports, methods) + "\nRate-independent, the same runs and trials:\n\n"
            + rate_table(reports, methods) + "\n" + reference_note(reports) + "\n\nEvery run, with 95 % bootstrap "
            "intervals over the split's trials:\n\n" + interval_table(reports))


def category_text(report: dict) -> str:
    """Markdown: per split of ``report``, each run's AP per scene and acting-object category
    (o2o_core/evaluation/by_category.py); a run is named by its method, or by method and run
    path where two runs share a method.  Empty for a report without categories."""
    from o2o_core.data.splits import EVAL_SPLITS
    from o2o_core.evaluation.by_category import category_metrics, recorded_roles
    from o2o_core.evaluation.report import category_rate_table, category_table

    methods = [r["method"] for r in report["runs"]]
    runs = {(m if methods.count(m) == 1 else f"{m} ({r['run']})"): r for m, r in zip(methods, report["runs"])}
    rate = (report.get("reference_rate") or {}).get("value")
    blocks = []
    for split in (s for s in EVAL_SPLITS if s in report["splits"]):
        by_role = {role: category_metrics(report, runs, split, role, rate)
                   for role in recorded_roles(report["splits"][split].get("categories"))}
        if any(rows is None for rows in by_role.values()):
            continue
        table = category_table({"methods": runs, "by_category": by_role})
        rates = category_rate_table({"methods": runs, "by_category": by_role})
        blocks.append(f"AP by category, {report['task']} `{split}`:\n\n{table}\n\n"
                      f"AP at π_ref and ROC-AUC by category, the same trials:\n\n{rates}\n")
    return "\n".join(blocks)


def evaluate_runs(task: str, data: str, runs: list[str], max_trials=None, batch_size=32, device="auto",
                  seed=0, progress=True, figures=None, figure_count=3, reuse=(), carry_over=None,
                  train_data=None, reference_rate=None) -> dict:
    """Evaluate each run on both held-out splits; returns the report dict (report.py), with
    ROC-AUC, rate-matched AP and bootstrap intervals (rate_metrics.py; the reference rate
    ``reference_rate``, else the training split's manifest under ``train_data`` or ``data``,
    else the training data the checkpoints record).

    ``reuse``: (path, report) pairs (o2o_core/evaluation/reuse.py) whose entries stand in
    for scoring a run with the same weights on the same trials.  ``carry_over`` (a step):
    also add their entries of the methods not among ``runs``, trained that many steps, that
    scored the same trials (``reuse.carried_over``); the report's runs are then in the order
    of ``o2o_core.methods.METHODS``.
    """
    import numpy as np

    from o2o_core.data import TrialDataset
    from o2o_core.data.splits import EVAL_SPLITS, split_path
    from o2o_core.evaluation.by_category import stack_offset_bands, stack_queries
    from o2o_core.evaluation.metrics import binary_metrics
    from o2o_core.evaluation.rate_metrics import add_rate_metrics, resolve_reference_rate
    from o2o_core.evaluation.reuse import carried_over, find_reusable, split_scores
    from o2o_core.evaluation.scoring import score_trials
    from o2o_core.models.checkpoint import load_checkpoint
    from o2o_core.platform.devices import resolve_device

    device = resolve_device(device)
    datasets, subsets, splits = {}, {}, {}
    for split in EVAL_SPLITS:
        path = split_path(data, task, split, required=False)
        if path is None:
            continue
        ds = TrialDataset(path)
        idx = np.arange(len(ds))
        if max_trials is not None and max_trials < len(ds):
            idx = np.sort(np.random.default_rng([seed, 11]).permutation(len(ds))[:max_trials])
        datasets[split], subsets[split] = ds, idx
        splits[split] = {"path": str(path), "trials": int(len(idx)), "positives": int(ds.labels[idx].sum()),
                         "trials_in_split": len(ds),
                         "categories": {"trial": idx.tolist(),             # o2o_core/evaluation/by_category.py
                                        "scene": ds.scene_categories[idx].tolist(),
                                        "object": ds.object_categories[idx].tolist()}}
        bands = stack_offset_bands(ds, idx) if task == "stacking" else None
        if bands is not None:
            splits[split]["categories"]["stack_offset"] = bands
        queries = stack_queries(ds, idx) if task == "stacking" else None
        if queries is not None:                         # the stacking reference protocol's inputs
            splits[split]["stacking"] = queries
    if not datasets:
        raise FileNotFoundError(f"no evaluation split ({', '.join(EVAL_SPLITS)}) for {task} under {data}")
    labels = {split: dict(zip(subsets[split].tolist(), ds.labels[subsets[split]].tolist()))
              for split, ds in datasets.items()}
    report = {"task": task, "threshold": 0.5, "seed": seed, "batch_size": batch_size, "splits": splits,
              "runs": []}
    metas = []                     # (run, checkpoint sidecar): the training data they record
    for run in runs:
        checkpoint = resolve_checkpoint(run)
        model, meta = load_checkpoint(str(checkpoint), device=str(device))
        metas.append((str(run), meta))
        config = model.config
        if config.get("task") != task:
            raise ValueError(f"{checkpoint} is a {config.get('task')} model, not {task}")
        entry = {"run": str(run), "checkpoint": str(checkpoint), "method": config["method"],
                 "preset": config["preset"]["name"] if isinstance(config.get("preset"), dict) else config.get("preset"),
                 "step": meta.get("step", (meta.get("extra") or {}).get("step")),
                 "weights_sha256": meta["weights_sha256"], "metrics": {}}
        trained = (meta.get("extra") or {}).get("train_config") or {}
        earlier = find_reusable(list(reuse), task, meta["weights_sha256"], seed, batch_size, splits, labels)
        if earlier is not None:
            entry.update(split_scores(earlier[1], splits), reused_from=earlier[0])
            print(f"{config['method']} ({run}): same weights and trials as in {earlier[0]}; its scores are "
                  "reused", file=sys.stderr)
        for split, ds in datasets.items() if earlier is None else ():
            result = score_trials(model, ds, subsets[split], batch_size=batch_size, device=device, seed=seed,
                                  scene_points=trained.get("scene_points"), object_points=trained.get("object_points"),
                                  progress=progress, desc=f"{config['method']} {split}")
            entry["metrics"][split] = binary_metrics(result["scores"], result["labels"])
            entry.setdefault("per_trial", {})[split] = {      # for paired bootstrap intervals
                "trial": result["trials"].tolist(), "label": result["labels"].tolist(),
                "score": [round(float(x), 6) for x in result["scores"]]}
        report["runs"].append(entry)
        if figures:
            _figures(model, task, datasets, Path(figures) / f"{task}-{config['method']}", device, figure_count, seed)
    if carry_over is not None:
        _add_carried(report, carried_over(list(reuse), task, seed, batch_size, splits, labels,
                                          {entry["method"] for entry in report["runs"]}, carry_over))
    add_rate_metrics(report, resolve_reference_rate(task, report, reference_rate, (train_data, data), metas))
    return report


def _add_carried(report: dict, carried: list[tuple[str, dict]]) -> None:
    """Append the carried-over entries (marked ``carried_over``, ``reused_from``) and order the
    report's runs as o2o_core.methods.METHODS (unknown methods last)."""
    from o2o_core.evaluation.reuse import split_scores
    from o2o_core.methods import METHODS

    for path, entry in carried:
        kept = {k: v for k, v in entry.items() if k not in ("metrics", "per_trial")}
        kept.update(split_scores(entry, report["splits"]), reused_from=path, carried_over=True)
        report["runs"].append(kept)
        print(f"{entry.get('method')} ({entry.get('run')}): not evaluated now; its scores on the same trials are "
              f"carried over from {path}", file=sys.stderr)
    rank = {method: i for i, method in enumerate(METHODS)}
    report["runs"].sort(key=lambda entry: rank.get(entry.get("method"), len(rank)))


def _figures(model, task, datasets, out_dir, device, count, seed) -> None:
    from o2o_core.evaluation.figures import heatmap_figure, pick_examples, sensitivity_figure

    for split, ds in datasets.items():
        picks = pick_examples(ds, count, seed)
        if not picks:
            continue
        examples = [ds[i] for i in picks]
        heatmap_figure(out_dir / f"heatmaps-{split}.png", model, task, examples, device,
                       title=f"{task} / {model.config['method']}: {split}")
        sensitivity_figure(out_dir / f"sensitivity-{split}.png", model, task, examples[0], device)


def run(args) -> int:
    from o2o_core.evaluation.report import load_reports

    if args.from_reports:
        from o2o_core.evaluation.rate_metrics import add_rate_metrics, resolve_reference_rate

        reports = load_reports(args.from_reports)
        for report in reports:              # reports of any age: the metrics from their per-trial scores
            recorded = None if args.reference_rate is not None or args.train_data else report.get("reference_rate")
            add_rate_metrics(report, recorded or resolve_reference_rate(
                report["task"], report, args.reference_rate, (args.train_data,)))
    else:
        missing = [flag for flag, value in (("--task", args.task), ("--data", args.data), ("--runs", args.runs))
                   if not value]
        if missing:
            raise ValueError(f"needs {', '.join(missing)} (or --from-reports)")
        if args.max_trials is not None and args.max_trials < 1:
            raise ValueError("--max-trials must be >= 1")
        if args.carry_over is not None and not args.reuse:
            raise ValueError("--carry-over needs --reuse REPORT (the report whose entries it keeps)")
        if args.threads:
            import torch
            torch.set_num_threads(args.threads)
        from o2o_core.evaluation.reuse import load_reusable

        report = evaluate_runs(args.task, args.data, args.runs, args.max_trials, args.batch_size,
                               args.device, args.seed, not args.no_progress, args.figures, args.figure_count,
                               load_reusable(args.reuse), args.carry_over, args.train_data,
                               args.reference_rate)
        if args.out:
            out = Path(args.out)
            out.parent.mkdir(parents=True, exist_ok=True)
            partial = out.with_name(out.name + ".partial")     # an interrupted write keeps the old report
            partial.write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
            partial.replace(out)
        reports = [report]
    table = _table(reports, args.ablation)
    if args.by_category:
        for report in reports:
            text = category_text(report)
            if not text:
                print(f"note: the {report['task']} report records no trial categories (written by an older "
                      "o2o eval, or without per-trial scores); evaluate again for --by-category", file=sys.stderr)
            table += "\n" + text if text else ""
    if args.markdown:
        Path(args.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(args.markdown).write_text(table)
    print(table, end="")
    return 0
