"""Evaluating trained runs on the held-out splits: the loop behind ``o2o eval``, and its text.

    from o2o_core.evaluation.runs import evaluate_runs, markdown_summary
    from o2o_core.evaluation.report import write_report
    report = evaluate_runs("placement", "data", ["runs/placement-ours", "runs/placement-b-bbox"])
    write_report(report, "placement.json")
    print(markdown_summary([report]))

:func:`evaluate_runs` scores every trial of DIR/<task>/train_cat_test_shape and
DIR/<task>/test_cat as it was simulated (no augmentation, no rebalancing) with each run's
checkpoint and returns the report (o2o_core/evaluation/report.py): F-score and AP at
threshold 0.5 (o2o_core/evaluation/metrics.py), every trial's score and categories, and
ROC-AUC, the rate-matched AP and bootstrap intervals (rate_metrics.py).  A run whose
weights an earlier report already scored on the same trials is copied from it
(reuse.py).  :func:`markdown_summary` and :func:`category_text` are what ``o2o eval`` prints.
"""

from __future__ import annotations

import sys
from pathlib import Path


def resolve_checkpoint(run: str) -> Path:
    """RUN dir -> RUN/checkpoint.safetensors; a .safetensors path -> itself."""
    path = Path(run)
    if path.is_dir():
        path = path / "checkpoint.safetensors"
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    return path


def markdown_summary(reports: list[dict], ablation: bool = False) -> str:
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
