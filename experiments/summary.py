"""``docs/results/summary.json``: the results run's numbers, machine-readable, from its records.

    python -m experiments.summary --records experiments/records --out docs/results/summary.json

Everything is read from the records (``experiments.records_io``): nothing typed in.
The bootstrap is seeded (``--seed``, default 0), so a rerun on the same records writes the
same bytes.  Layout (``null`` where a record is missing)::

    {"format": "o2o-afford-results-summary", "format_version": 2,
     "bootstrap": {"draws": 1000, "seed": 0, "level": 0.95},
     "tasks": {"<task>": {
        "table_step": ours' last validated step (every method is compared there),
        "reference_rate": {"value", "source"},        # pi_ref of the rate-matched AP
        "data": {"training" | "validation" | "evaluation": {"<split>": {"trials", "positives"}}},
        "evaluation": {"<split>": {
            "trials", "positives",                       # the report's evaluated trials
            "methods": {"<method>": {"step", "trials", "positives", "ap", "f_score",
                                     "auc", "rate_matched_ap",
                                     "intervals": {"ap" | "rate_matched_ap" | "auc": [lo, hi]},
                                     "threads", "train_cpu_hours"}},
            "ours_vs_best_other": {"method", "ours_ap", "other_ap", "margin_points",
                                   "interval_points": [lo, hi]},
            "ours_vs_ablated": {... the same with method "ablated"},
            "ours_vs_best_other_auc" | "ours_vs_ablated_auc":
                {"method", "ours_auc", "other_auc", "margin_points", "interval_points"},
            "ours_vs_best_other_rate_matched_ap" | "ours_vs_ablated_rate_matched_ap":
                {"method", "ours_rate_matched_ap", "other_rate_matched_ap", "margin_points",
                 "interval_points"},
            "by_category": {"scene" | "object" | "stack_offset": {"<category>": {"trials", "positives",
                            "ap" | "auc" | "rate_matched_ap": {"<method>": value}}}},
            "reference_protocol": stacking only, else null: the AP on the reference code's
                protocol (experiments.reference_protocol.reference_protocol_ap)}},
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

Rate-independent metrics (``o2o_core.evaluation.metrics``), from each run's per-trial scores (null
without them): ``auc`` is ROC-AUC and ``rate_matched_ap`` the AP at the task's reference
positive rate pi_ref (:func:`reference_rate`: the training split's, from its manifest).
``intervals`` are each method's own 95 % bootstrap intervals (fractions); the ``_auc`` and
``_rate_matched_ap`` margins compare ours with the best other method *by that metric* and
with the ablation, in points, with the same paired bootstrap (every metric and method of a
split resampled on the same draws, :func:`resample`).  Format version 2 added these.

``reference_protocol`` (stacking): per scene the trial nearest the stack, counted a
success as the reference code counted its constructed stack, and one random trial on the
ground >= 10 cm away; every method's AP on those trials with a bootstrap over scenes, and
ours' margin over the best other method.  The paper's stacking numbers were measured so:
this AP, not the one over every trial, compares with them.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from experiments.records_io import Records, cpu_hours
from experiments.reference_protocol import reference_protocol_ap, trials_per_scene_of
from o2o_core.data.splits import EVAL_SPLITS
from o2o_core.evaluation.bootstrap import (
    DRAWS,
    RESAMPLED_METRICS,
    SEED,
    bootstrap_difference,
    paired_scores,
    percentile_interval,
    resample,
)
from o2o_core.evaluation.by_category import category_metrics, recorded_roles
from o2o_core.evaluation.metrics import rate_matched_average_precision, roc_auc
from o2o_core.methods import METHODS
from o2o_core.tasks import TASK_NAMES

FORMAT = "o2o-afford-results-summary"
FORMAT_VERSION = 2


def _number(value, digits: int):
    """``value`` rounded, None for a missing or non-finite one (JSON has no NaN)."""
    if value is None or not math.isfinite(float(value)):
        return None
    return round(float(value), digits)


def _method_order(methods) -> list[str]:
    return [m for m in METHODS if m in methods] + sorted(m for m in methods if m not in METHODS)


def reference_rate(records: Records, task: str, report: dict | None = None) -> dict | None:
    """The positive rate ``task``'s rate-matched AP is taken at, and where it comes from:
    ``{"value": fraction, "source": text}``.

    The training split's positive rate from its manifest on record; without that manifest,
    the rate the evaluation report recorded (``report["reference_rate"]``, ``o2o eval``);
    None when neither is known (the rate-matched AP is then null).
    """
    for use, split, manifest in records.splits(task):
        trials, positives = manifest.get("trials") or 0, manifest.get("positives") or 0
        if use == "training" and 0 < positives < trials:
            return {"value": positives / trials,
                    "source": f"training split {split}, its manifest: {positives} of {trials} trials positive"}
    recorded = (report or {}).get("reference_rate") or {}
    if recorded.get("value") is not None:
        return {"value": float(recorded["value"]), "source": f"the evaluation report's ({recorded.get('source')})"}
    return None


def aligned_scores(runs: dict[str, dict], split: str, first: str | None = None):
    """(labels [T], {method: scores [T]}) of ``split`` in the trial order of run ``first``
    (default: the first run), when every run scored exactly the same trials with the same
    labels; None otherwise (or when a run has no per-trial scores)."""
    names = list(runs)
    if not names:
        return None
    lead = runs[first if first in runs else names[0]].get("per_trial", {}).get(split)
    if not lead:
        return None
    order = {t: i for i, t in enumerate(lead["trial"])}
    labels = np.asarray(lead["label"])
    scores = {}
    for name in names:
        per = runs[name].get("per_trial", {}).get(split)
        if not per or len(per["trial"]) != len(order) or set(per["trial"]) != order.keys():
            return None
        at = np.fromiter((order[t] for t in per["trial"]), dtype=np.int64, count=len(order))
        values, method_labels = np.empty(len(order)), np.empty(len(order), dtype=labels.dtype)
        values[at], method_labels[at] = per["score"], per["label"]
        if not np.array_equal(method_labels, labels):
            return None
        scores[name] = values
    return labels, scores


def _ranking_values(run: dict, split: str, reference: float | None) -> dict:
    """{"auc", "rate_matched_ap"} of a report run on ``split`` from its per-trial scores (None
    each without them, without a class, or, for the rate-matched AP, without a reference)."""
    per = run.get("per_trial", {}).get(split)
    if not per:
        return {"auc": None, "rate_matched_ap": None}
    scores, labels = per["score"], per["label"]
    matched = math.nan if reference is None else rate_matched_average_precision(scores, labels, reference)
    return {"auc": _finite(roc_auc(scores, labels)), "rate_matched_ap": _finite(matched)}


def _finite(value) -> float | None:
    """``value`` as a float, None for a missing or non-finite one (unrounded)."""
    return None if value is None or not math.isfinite(float(value)) else float(value)


def _interval(values: np.ndarray, scale: float, digits: int) -> list:
    return [_number(x, digits) for x in percentile_interval(np.asarray(values) * scale)]


def _margin(metric: str, other: str, values: dict[str, dict], interval) -> dict:
    """Ours' ``metric`` minus ``other``'s (points) with its interval (points or None)."""
    a, b = values["ours"][metric], values[other][metric]
    return {"method": other, f"ours_{metric}": _number(a, 6), f"other_{metric}": _number(b, 6),
            "margin_points": None if a is None or b is None else _number(100 * (a - b), 3),
            "interval_points": interval}


def _by_category(report: dict, runs: dict[str, dict], split: str, reference: float | None) -> dict | None:
    """{role: {category: trials, positives, AP / ROC-AUC / rate-matched AP per method}} of
    ``split``, None without categories."""
    out = {}
    for role in recorded_roles(report.get("splits", {}).get(split, {}).get("categories")):
        rows = category_metrics(report, {m: runs[m] for m in _method_order(runs)}, split, role, reference)
        if rows is None:
            return None
        out[role] = {c: {"trials": r["trials"], "positives": r["positives"],
                         **{key: {m: _number(v, 6) for m, v in r[key].items()} for key in RESAMPLED_METRICS}}
                     for c, r in rows.items()}
    return out


def _reference_protocol(records: Records, task: str, split: str, report: dict, runs: dict[str, dict],
                        draws: int, seed: int) -> dict | None:
    """Stacking: every method's AP on the reference code's protocol (per scene the stacked
    trial and one random ground trial; ``experiments.reference_protocol``, the
    stacked trial counted a success as the reference counted it) on ``split``; None for the
    other tasks and where the report cannot tell its trials' scenes apart."""
    if task != "stacking":
        return None
    manifest = next((m for use, s, m in records.splits(task) if use == "evaluation" and s == split), None)
    try:
        return reference_protocol_ap({**report, "runs": [runs[m] for m in _method_order(runs)]}, split, seed,
                                     trials_per_scene_of(manifest) if manifest else None, draws=draws)
    except (KeyError, ValueError):
        return None


def _split_summary(records: Records, task: str, split: str, report: dict, runs: dict[str, dict],
                   reference: float | None, draws: int, seed: int) -> dict:
    info = report.get("splits", {}).get(split, {})
    order = _method_order(runs)
    aligned = aligned_scores({m: runs[m] for m in order}, split, first="ours")
    shared = None if aligned is None else resample(aligned[1], aligned[0], RESAMPLED_METRICS, reference, draws, seed)
    methods, values = {}, {}
    for method in order:
        metrics = runs[method]["metrics"][split]
        step = runs[method].get("step")
        threads = records.threads(task, method)
        hours = cpu_hours(records.log(task, method), step, threads) if step is not None else math.nan
        values[method] = {"ap": _finite(metrics.get("ap")), **_ranking_values(runs[method], split, reference)}
        if shared is not None:
            own = shared[method]
        else:
            alone = aligned_scores({method: runs[method]}, split)
            own = None if alone is None else resample(alone[1], alone[0], RESAMPLED_METRICS, reference,
                                                      draws, seed)[method]
        methods[method] = {"step": step, "trials": metrics.get("count"), "positives": metrics.get("positives"),
                           "f_score": _number(metrics.get("f_score"), 6),
                           **{k: _number(v, 6) for k, v in values[method].items()},
                           "intervals": None if own is None else {k: _interval(own[k], 1, 6) for k in RESAMPLED_METRICS},
                           "threads": threads, "train_cpu_hours": _number(hours, 4)}

    def versus(other: str, metric: str) -> dict:
        if shared is not None:
            interval = _interval(shared["ours"][metric] - shared[other][metric], 100, 3)
        else:
            paired = paired_scores(runs["ours"], runs[other], split)
            interval = None if paired is None else [
                _number(x, 3) for x in bootstrap_difference(*paired, metric, reference, draws, seed)]
        return _margin(metric, other, values, interval)

    out = {"trials": info.get("trials"), "positives": info.get("positives"), "methods": methods,
           "by_category": _by_category(report, runs, split, reference),
           "reference_protocol": _reference_protocol(records, task, split, report, runs, draws, seed)}
    for metric in RESAMPLED_METRICS:
        suffix = "" if metric == "ap" else f"_{metric}"
        out[f"ours_vs_best_other{suffix}"] = out[f"ours_vs_ablated{suffix}"] = None
        if "ours" not in runs:
            continue
        others = [m for m in order if m != "ours" and values[m][metric] is not None]
        if others:
            best = max(others, key=lambda m: values[m][metric])      # first of equals
            out[f"ours_vs_best_other{suffix}"] = versus(best, metric)
        if "ablated" in runs:
            out[f"ours_vs_ablated{suffix}"] = versus("ablated", metric)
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
    reference = reference_rate(records, task, report)
    rate = None if reference is None else reference["value"]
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
                evaluation[split] = _split_summary(records, task, split, report, runs, rate, draws, seed)
    return {"table_step": table_step, "data": data, "evaluation": evaluation, "excluded_runs": excluded,
            "reference_rate": None if reference is None else {"value": _number(rate, 6),
                                                              "source": reference["source"]}}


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
    parser = argparse.ArgumentParser(prog="python -m experiments.summary", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--records", type=Path, default=Path("experiments/records"))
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
