"""``docs/results/summary.json``: the results run's numbers, machine-readable, from its records.

    python -m o2o_core.evaluation.summary --records docs/results/records --out docs/results/summary.json

Everything is read from the records (``o2o_core.evaluation.records``): nothing typed in.
The bootstrap is seeded (``--seed``, default 0), so a rerun on the same records writes the
same bytes.  Layout (``null`` where a record is missing)::

    {"format": "o2o-afford-results-summary", "format_version": 1,
     "bootstrap": {"draws": 1000, "seed": 0, "level": 0.95},
     "tasks": {"<task>": {
        "table_step": ours' last validated step (every method is compared there),
        "data": {"training" | "validation" | "evaluation": {"<split>": {"trials", "positives"}}},
        "evaluation": {"<split>": {
            "trials", "positives",                       # the report's evaluated trials
            "methods": {"<method>": {"step", "trials", "positives", "ap", "f_score",
                                     "threads", "train_cpu_hours"}},
            "ours_vs_best_other": {"method", "ours_ap", "other_ap", "margin_points",
                                   "interval_points": [lo, hi]},
            "ours_vs_ablated": {... the same with method "ablated"},
            "by_category": {"scene" | "object" | "stack_offset": {"<category>": {"trials", "positives",
                                                                                 "ap": {"<method>": ap}}}}}},
        "excluded_runs": [{"method", "step"}]}}}     # report runs not at the table step

``data`` counts come from the splits' manifests; ``evaluation`` from the ``o2o eval``
report (``metrics`` per run and split); ``step`` is the step of the checkpoint the report
evaluated (the steps that method trained); ``train_cpu_hours`` is ``wall_s`` of that
step's log.csv row x the run's torch threads (checkpoint.json) / 3600.  AP, F-score are
fractions (6 decimals); margins and their paired-bootstrap 95 % intervals are AP points
(3 decimals): ours minus the best other method (any method but ours, ablation included)
and ours minus the ablation, resampling the evaluation trials with replacement, the same
draw for both methods.  ``by_category`` is every method's AP on the trials of each scene
and acting-object category, and for stacking of each band of the query's distance to the
stack (``stack_offset``; ``o2o_core.evaluation.by_category``; ``ap`` null for a category
without positives, ``by_category`` null for a report that does not record categories).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from o2o_core.data.splits import EVAL_SPLITS
from o2o_core.evaluation.by_category import category_metrics, recorded_roles
from o2o_core.evaluation.records import Records, cpu_hours
from o2o_core.methods import METHODS
from o2o_core.tasks import TASK_NAMES

FORMAT = "o2o-afford-results-summary"
FORMAT_VERSION = 1
DRAWS = 1000
SEED = 0


def resampled_average_precision(scores: np.ndarray, labels: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """AP of every bootstrap draw at once: ``scores`` [T], ``labels`` [T] in {0, 1}, ``counts``
    [D, T] how often draw d picked trial t; returns [D] (NaN for a draw without a positive).

    Equals :func:`o2o_core.metrics.average_precision` of the resampled trials
    (``scores[rows]``, ``labels[rows]``; tested): copies of a trial tie, so they fall into
    one step of the precision-recall curve, and a score no draw picked adds a zero step.
    """
    scores = np.asarray(scores, dtype=np.float64)
    order = np.argsort(-scores, kind="mergesort")
    weights = np.asarray(counts, dtype=np.float64)[:, order]
    last_of_each_score = np.r_[np.flatnonzero(np.diff(scores[order])), len(scores) - 1]
    true_pos = np.cumsum(weights * np.asarray(labels, dtype=np.float64)[order], axis=1)[:, last_of_each_score]
    predicted = np.cumsum(weights, axis=1)[:, last_of_each_score]
    positives = true_pos[:, -1:]
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = np.where(predicted > 0, true_pos / np.maximum(predicted, 1), 0.0)
        recall = true_pos / positives
    steps = np.diff(recall, axis=1, prepend=0.0)
    ap = np.sum(steps * precision, axis=1)
    ap[positives[:, 0] == 0] = math.nan
    return ap


def bootstrap_ap_difference(a: np.ndarray, b: np.ndarray, labels: np.ndarray, draws: int = DRAWS,
                            seed: int = SEED) -> tuple[float, float]:
    """95 % interval of AP(a) - AP(b) in points, resampling trials with replacement (paired:
    both methods see the same draw).

    ``a``, ``b``: scores [T] of two methods on the same trials; ``labels`` [T] in {0, 1}.
    Draw d picks ``rng.integers(0, T, T)`` of ``numpy.random.default_rng(seed)``.
    """
    rng = np.random.default_rng(seed)
    count = len(labels)
    chunk = max(1, 2_000_000 // max(1, count))          # draws per batch: [chunk, T] float64 arrays
    diffs = []
    for start in range(0, draws, chunk):
        counts = np.stack([np.bincount(rng.integers(0, count, count), minlength=count)
                           for _ in range(min(chunk, draws - start))])
        diffs.append(resampled_average_precision(a, labels, counts) - resampled_average_precision(b, labels, counts))
    lo, hi = np.nanpercentile(np.concatenate(diffs) * 100, [2.5, 97.5])
    return float(lo), float(hi)


def paired_scores(run_a: dict, run_b: dict, split: str):
    """(scores a [T], scores b [T], labels [T]) on the trials of ``split`` that both report
    runs scored (matched by trial index), or None when either lacks per-trial scores."""
    ta, tb = (run.get("per_trial", {}).get(split) for run in (run_a, run_b))
    if not ta or not tb:
        return None
    b_by_trial = dict(zip(tb["trial"], tb["score"]))
    keep = [i for i, t in enumerate(ta["trial"]) if t in b_by_trial]
    a = np.asarray([ta["score"][i] for i in keep], dtype=np.float64)
    b = np.asarray([b_by_trial[ta["trial"][i]] for i in keep], dtype=np.float64)
    return a, b, np.asarray([ta["label"][i] for i in keep])


def _number(value, digits: int):
    """``value`` rounded, None for a missing or non-finite one (JSON has no NaN)."""
    if value is None or not math.isfinite(float(value)):
        return None
    return round(float(value), digits)


def _method_order(methods) -> list[str]:
    return [m for m in METHODS if m in methods] + sorted(m for m in methods if m not in METHODS)


def comparison(ours: dict, other: dict, split: str, draws: int, seed: int) -> dict:
    """Ours' AP margin over ``other`` on ``split`` (report runs) with its bootstrap interval."""
    a, b = ours["metrics"][split]["ap"], other["metrics"][split]["ap"]
    paired = paired_scores(ours, other, split)
    interval = None if paired is None else [_number(x, 3) for x in bootstrap_ap_difference(*paired, draws, seed)]
    return {"method": other["method"], "ours_ap": _number(a, 6), "other_ap": _number(b, 6),
            "margin_points": _number(100 * (a - b), 3), "interval_points": interval}


def _by_category(report: dict, runs: dict[str, dict], split: str) -> dict | None:
    """{role: {category: trials, positives, AP per method}} of ``split``, None without categories."""
    out = {}
    for role in recorded_roles(report.get("splits", {}).get(split, {}).get("categories")):
        rows = category_metrics(report, {m: runs[m] for m in _method_order(runs)}, split, role)
        if rows is None:
            return None
        out[role] = {c: {"trials": r["trials"], "positives": r["positives"],
                         "ap": {m: _number(ap, 6) for m, ap in r["ap"].items()}} for c, r in rows.items()}
    return out


def _split_summary(records: Records, task: str, split: str, report: dict, runs: dict[str, dict],
                   draws: int, seed: int) -> dict:
    info = report.get("splits", {}).get(split, {})
    methods = {}
    for method in _method_order(runs):
        metrics = runs[method]["metrics"][split]
        step = runs[method].get("step")
        threads = records.threads(task, method)
        hours = cpu_hours(records.log(task, method), step, threads) if step is not None else math.nan
        methods[method] = {"step": step, "trials": metrics.get("count"), "positives": metrics.get("positives"),
                           "ap": _number(metrics.get("ap"), 6), "f_score": _number(metrics.get("f_score"), 6),
                           "threads": threads, "train_cpu_hours": _number(hours, 4)}
    out = {"trials": info.get("trials"), "positives": info.get("positives"), "methods": methods,
           "ours_vs_best_other": None, "ours_vs_ablated": None, "by_category": _by_category(report, runs, split)}
    if "ours" in runs:
        others = [m for m in _method_order(runs)
                  if m != "ours" and _number(runs[m]["metrics"][split].get("ap"), 6) is not None]
        if others:
            best = max(others, key=lambda m: runs[m]["metrics"][split]["ap"])   # first of equals
            out["ours_vs_best_other"] = comparison(runs["ours"], runs[best], split, draws, seed)
        if "ablated" in runs:
            out["ours_vs_ablated"] = comparison(runs["ours"], runs["ablated"], split, draws, seed)
    return out


def task_summary(records: Records, task: str, draws: int = DRAWS, seed: int = SEED) -> dict | None:
    """The summary of one task (module docstring), None when it has no record at all."""
    data: dict[str, dict] = {}
    for use, split, manifest in records.splits(task):
        data.setdefault(use, {})[split] = {"trials": manifest.get("trials"), "positives": manifest.get("positives")}
    table_step = records.table_step(task)
    report = records.report(task)
    if not data and table_step is None and report is None:
        return None
    evaluation, excluded = {}, []
    if report is not None:
        by_method = {}
        for run in report["runs"]:
            by_method[run["method"]] = run          # the last run of a method counts
        step = table_step if table_step is not None else (by_method.get("ours") or {}).get("step")
        runs = {m: r for m, r in by_method.items() if step is None or r.get("step") == step}
        excluded = [{"method": m, "step": by_method[m].get("step")} for m in _method_order(by_method)
                    if m not in runs]
        for split in EVAL_SPLITS:
            if all(split in r.get("metrics", {}) for r in runs.values()) and runs:
                evaluation[split] = _split_summary(records, task, split, report, runs, draws, seed)
    return {"table_step": table_step, "data": data, "evaluation": evaluation, "excluded_runs": excluded}


def build_summary(records: Records, draws: int = DRAWS, seed: int = SEED) -> dict:
    """The whole summary (module docstring) of every task with a record."""
    tasks = {}
    for task in TASK_NAMES:
        summary = task_summary(records, task, draws, seed)
        if summary is not None:
            tasks[task] = summary
    return {"format": FORMAT, "format_version": FORMAT_VERSION,
            "bootstrap": {"draws": draws, "seed": seed, "level": 0.95}, "tasks": tasks}


def summary_json(summary: dict) -> str:
    """The summary as written to disk (sorted keys, 2-space indent, final newline)."""
    return json.dumps(summary, indent=2, sort_keys=True, allow_nan=False) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m o2o_core.evaluation.summary", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--records", type=Path, default=Path("docs/results/records"))
    parser.add_argument("--out", type=Path, default=Path("docs/results/summary.json"))
    parser.add_argument("--draws", type=int, default=DRAWS, help="bootstrap resamples (default 1000)")
    parser.add_argument("--seed", type=int, default=SEED, help="bootstrap seed (default 0)")
    args = parser.parse_args(argv)
    if not args.records.is_dir():
        parser.error(f"no records directory {args.records}")
    text = summary_json(build_summary(Records.at(args.records), args.draws, args.seed))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
