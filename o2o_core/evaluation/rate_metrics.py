"""Rate-independent metrics in ``o2o eval`` reports: ROC-AUC and the rate-matched AP.

AP moves with a split's positive rate (``o2o_core.evaluation.metrics``), so the held-out categories,
whose positive rate differs from the held-out shapes', cannot be read on the AP scale of
the held-out shapes.  Beside AP and F-score every run of a report therefore carries, per
evaluation split, ROC-AUC and the AP at one *reference* positive rate per report (the
training split's), each with a bootstrap interval::

    report["reference_rate"] = {"value": pi_ref, "source": "where pi_ref comes from"}
    report["bootstrap"] = {"draws": 1000, "seed": 0, "level": 0.95}
    run["metrics"][split] |= {"auc": AUC, "rate_matched_ap": AP at pi_ref,
                              "positive_rate": pi of the split, "reference_rate": pi_ref,
                              "intervals": {"ap" | "rate_matched_ap" | "auc": [lo, hi]}}

All from the run's per-trial scores (``per_trial[split]``), so a report written before these
metrics existed gets them the same way (``o2o eval --from-reports``, and the results page
from its records).  Fractions; intervals are 95 % percentile intervals of the bootstrap
over the split's trials (``o2o_core.evaluation.bootstrap.resample``: the same draws as the
paired margins between methods).

Where the reference rate comes from, first found wins (:func:`resolve_reference_rate`):
``--reference-rate``; the training split's manifest (``--train-data DIR`` or ``--data DIR``
holding ``<task>/train_cat_train_shape``); the training data the evaluated checkpoints
record (their sidecar's ``extra.data``: the trials and positives they trained on); the
report's own held-out-shape split (``train_cat_test_shape``: the training categories), and
the report says which.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from o2o_core.data.manifest import read_manifest
from o2o_core.data.schema import split_dir
from o2o_core.data.splits import EVAL_SPLITS, TRAIN_SPLIT
from o2o_core.evaluation.bootstrap import (
    DRAWS,
    RESAMPLED_METRICS,
    SEED,
    percentile_interval,
    resample,
)
from o2o_core.evaluation.metrics import ranking_metrics
from o2o_core.evaluation.report import METHOD_NAMES, TASK_ORDER, markdown_table

#: Printed names of the metrics of this module, in table order.
METRIC_LABELS: dict[str, str] = {"ap": "AP", "rate_matched_ap": "AP at π_ref", "auc": "ROC-AUC"}


def _rate(trials, positives) -> float | None:
    trials, positives = int(trials or 0), int(positives or 0)
    return positives / trials if 0 < positives < trials else None


def manifest_reference(data_dir: str | Path, task: str) -> dict | None:
    """``{"value", "source"}`` from ``DIR/<task>/train_cat_train_shape/manifest.json``, None
    when there is no such manifest (or it holds only one class)."""
    where = split_dir(Path(data_dir), task, TRAIN_SPLIT)
    manifest = read_manifest(where, missing_ok=True) if where.is_dir() else None
    if not manifest or (rate := _rate(manifest.get("trials"), manifest.get("positives"))) is None:
        return None
    return {"value": rate, "source": f"training split manifest {where / 'manifest.json'}: "
                                     f"{manifest['positives']} of {manifest['trials']} trials positive"}


def checkpoint_reference(metas) -> dict | None:
    """``{"value", "source"}`` from the training data the first of the checkpoint sidecars
    ``metas`` ((name, meta) pairs) that records one (``extra.data`` trials and positives)."""
    for name, meta in metas:
        data = (meta.get("extra") or {}).get("data") or {}
        if (rate := _rate(data.get("trials"), data.get("positives"))) is not None:
            return {"value": rate, "source": f"the training data recorded in {name}'s checkpoint: "
                                             f"{data['positives']} of {data['trials']} trials positive"}
    return None


def split_reference(report: dict) -> dict | None:
    """``{"value", "source"}``: the positive rate of the report's held-out-shape split (the
    training categories), None when it has none."""
    info = report.get("splits", {}).get(EVAL_SPLITS[0]) or {}
    rate = _rate(info.get("trials"), info.get("positives"))
    return None if rate is None else {
        "value": rate, "source": f"evaluation split {EVAL_SPLITS[0]}; no training split's rate was found"}


def resolve_reference_rate(task: str, report: dict, explicit: float | None = None, data_dirs=(),
                           checkpoint_metas=()) -> dict | None:
    """The report's reference rate (module docstring): ``explicit``, else the training
    manifest in the first of ``data_dirs`` that holds one, else the checkpoints' recorded
    training data, else the report's held-out-shape split; None when none is known."""
    if explicit is not None:
        if not 0 < explicit < 1:
            raise ValueError(f"--reference-rate must be in (0, 1), not {explicit}")
        return {"value": float(explicit), "source": "--reference-rate"}
    for data_dir in data_dirs:
        if data_dir is not None and (found := manifest_reference(data_dir, task)) is not None:
            return found
    return checkpoint_reference(checkpoint_metas) or split_reference(report)


def add_rate_metrics(report: dict, reference: dict | None, intervals: bool = True, draws: int = DRAWS,
                     seed: int = SEED) -> dict:
    """Add the module docstring's fields to every run and split of ``report`` that has
    per-trial scores (in place; returns ``report``).  ``reference``: ``{"value", "source"}``
    or None (the rate-matched AP is then NaN).  ``intervals``: also bootstrap each metric."""
    rate = None if reference is None else float(reference["value"])
    report["reference_rate"] = None if reference is None else {"value": rate, "source": reference["source"]}
    if intervals:
        report["bootstrap"] = {"draws": draws, "seed": seed, "level": 0.95}
    for run in report.get("runs", []):
        for split, per in (run.get("per_trial") or {}).items():
            metrics = run.setdefault("metrics", {}).setdefault(split, {})
            scores, labels = np.asarray(per["score"], np.float64), np.asarray(per["label"])
            metrics.update(ranking_metrics(scores, labels, rate))
            if intervals:
                drawn = resample({"run": scores}, labels, RESAMPLED_METRICS, rate, draws, seed)["run"]
                metrics["intervals"] = {m: list(percentile_interval(drawn[m])) for m in RESAMPLED_METRICS}
    return report


def _ordered(reports: list[dict]) -> list[dict]:
    return sorted(reports, key=lambda r: TASK_ORDER.index(r["task"]) if r["task"] in TASK_ORDER else 99)


def rate_table(reports: list[dict], methods) -> str:
    """The paper-style table of the rate-independent metrics (cells "train-category test
    shapes / test categories", best of each column half bold; Markdown)."""
    return markdown_table(reports, methods, metrics=("rate_matched_ap", "auc"))


def reference_note(reports: list[dict]) -> str:
    """One line: each report's reference rate (percent) and where it comes from."""
    parts = []
    for report in _ordered(reports):
        ref = report.get("reference_rate")
        parts.append(f"{report['task']} {100 * ref['value']:.1f} % ({ref['source']})" if ref
                     else f"{report['task']} unknown")
    return "π_ref, the reference positive rate of the rate-matched AP: " + "; ".join(parts) + "."


def _pct(value) -> str:
    return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{100 * value:.1f}"


def _with_interval(metrics: dict, key: str) -> str:
    lo, hi = (metrics.get("intervals") or {}).get(key) or (None, None)
    interval = "" if lo is None or math.isnan(lo) else f" [{_pct(lo)}, {_pct(hi)}]"
    return _pct(metrics.get(key)) + interval


def interval_table(reports: list[dict]) -> str:
    """Markdown: per task, run and split, AP, AP at π_ref and ROC-AUC (%) with their 95 %
    bootstrap intervals in brackets, the split's positive rate and F-score (a run is named by
    its method, and by method and run path where two runs of a report share a method)."""
    header = " | ".join(f"{METRIC_LABELS[m]} (%) [95 %]" for m in RESAMPLED_METRICS)
    lines = [f"| task | method | split | positive rate (%) | F-score (%) | {header} |", "|---|---|---|---|---|---|---|---|"]
    for report in _ordered(reports):
        methods = [run["method"] for run in report["runs"]]
        for run in report["runs"]:
            name = METHOD_NAMES.get(run["method"], run["method"])
            name = name if methods.count(run["method"]) == 1 else f"{name} ({run.get('run')})"
            for split in (s for s in EVAL_SPLITS if s in run.get("metrics", {})):
                m = run["metrics"][split]
                lines.append(f"| {report['task']} | {name} | {split} | "
                             f"{_pct(m.get('positive_rate'))} | {_pct(m.get('f_score'))} | "
                             + " | ".join(_with_interval(m, key) for key in RESAMPLED_METRICS) + " |")
    return "\n".join(lines) + "\n"
