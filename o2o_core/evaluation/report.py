"""Evaluation reports (JSON, plain or gzip'd): their one reader and writer, and the paper's tables (Markdown).

A report is the JSON that ``o2o eval --out`` writes for one task::

    {"task": "placement", "threshold": 0.5,
     "splits": {"train_cat_test_shape": {"trials": T, "positives": P, "path": ...,
                                         "categories": {"trial", "scene", "object": [T] lists}},
                "test_cat": {...}},
     "runs": [{"run": "runs/placement-ours", "method": "ours", "preset": "small", "step": 2000,
               "metrics": {"train_cat_test_shape": {binary_metrics...}, "test_cat": {...}},
               "per_trial": {"<split>": {"trial", "label", "score": [T] lists}}}, ...]}

(``categories``: each evaluated trial's scene and acting-object category,
o2o_core/evaluation/by_category.py; ``per_trial``: each run's score of every trial, for the
paired bootstrap and the per-category APs.)  Each run's metrics of a split also hold ROC-AUC,
the rate-matched AP at the report's ``reference_rate`` and bootstrap intervals
(o2o_core/evaluation/rate_metrics.py).

Tables follow the paper's Table 1 (main comparison) and its ablation table: one block
per task, one row per method, cells "a / b" = train-category test shapes / test
categories, in percent with one decimal; the best value of each column half in a task
block is bold.
"""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path

from o2o_core.data.splits import EVAL_SPLITS
from o2o_core.evaluation.by_category import recorded_roles

#: Row order and printed names of the paper's tables.
METHOD_NAMES: dict[str, str] = {
    "b-posnor": "B-PosNor", "b-bbox": "B-Bbox", "b-3branch": "B-3Branch", "ablated": "Ablated", "ours": "Ours",
}
COMPARISON_METHODS: tuple[str, ...] = ("b-posnor", "b-bbox", "b-3branch", "ours")
ABLATION_METHODS: tuple[str, ...] = ("ablated", "ours")
TASK_ORDER: tuple[str, ...] = ("placement", "fitting", "pushing", "stacking")

#: The paper's Table 1 and ablation table: (F-score, AP) per method, each as (train-category
#: test shapes, test categories), percent.
PAPER_TABLE: dict[str, dict[str, tuple[tuple[float, float], tuple[float, float]]]] = {
    "placement": {"b-posnor": ((62.1, 81.7), (60.5, 78.2)), "b-bbox": ((80.9, 90.6), (90.5, 94.5)),
                  "b-3branch": ((63.8, 77.1), (69.8, 82.3)), "ablated": ((82.2, 91.3), (90.0, 95.3)),
                  "ours": ((81.4, 90.0), (91.1, 95.2))},
    "fitting": {"b-posnor": ((45.4, 59.3), (46.8, 66.7)), "b-bbox": ((69.5, 79.5), (80.1, 80.6)),
                "b-3branch": ((48.2, 56.9), (47.1, 60.7)), "ablated": ((68.0, 78.3), (77.8, 84.2)),
                "ours": ((73.6, 80.3), (80.1, 86.3))},
    "pushing": {"b-posnor": ((31.9, 34.9), (37.0, 35.5)), "b-bbox": ((33.2, 35.0), (39.2, 37.6)),
                "b-3branch": ((35.2, 36.6), (42.2, 36.4)), "ablated": ((34.9, 38.6), (40.5, 39.5)),
                "ours": ((35.5, 40.3), (46.9, 43.1))},
    "stacking": {"b-posnor": ((79.3, 77.9), (79.9, 76.5)), "b-bbox": ((85.7, 83.2), (87.7, 87.2)),
                 "b-3branch": ((87.3, 84.8), (90.8, 88.2)), "ablated": ((82.6, 80.4), (87.2, 83.5)),
                 "ours": ((89.6, 87.5), (91.7, 90.8))},
}

#: The paper's AP anchors for ours (train-cat test shapes, test categories), percent.
PAPER_AP: dict[str, tuple[float, float]] = {task: rows["ours"][1] for task, rows in PAPER_TABLE.items()}


def read_report(path: str | Path) -> dict:
    """The ``o2o eval --out`` report at ``path``, plain ``.json`` or gzip'd ``.json.gz``.

    FileNotFoundError when there is none; ValueError naming the file when it is not JSON (or
    not gzip where the name says so) or not a report (a mapping with ``task`` and ``runs``).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"report {path} does not exist")
    try:
        data = gzip.decompress(path.read_bytes()) if path.name.endswith(".gz") else path.read_bytes()
        report = json.loads(data)
    except (OSError, EOFError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path} is not a JSON report: {exc}") from None
    if not isinstance(report, dict) or "task" not in report or "runs" not in report:
        raise ValueError(f"{path} is not an o2o eval report (needs 'task' and 'runs')")
    return report


def load_reports(paths) -> list[dict]:
    """:func:`read_report` of every path, in order."""
    return [read_report(path) for path in paths]


def report_json(report: dict) -> str:
    """The report's text as ``o2o eval --out`` writes it (sorted keys, 2-space indent, newline)."""
    return json.dumps(report, indent=2, sort_keys=True) + "\n"


def report_bytes(report_or_text, gzipped: bool) -> bytes:
    """:func:`report_json` (or that text, given) as bytes; gzip'd without a file name or time
    stamp when ``gzipped``, so equal reports give equal bytes."""
    data = (report_or_text if isinstance(report_or_text, (str, bytes)) else report_json(report_or_text))
    data = data.encode() if isinstance(data, str) else data
    return gzip.compress(data, mtime=0) if gzipped else data


def write_report(report: dict, path: str | Path) -> Path:
    """Write ``report`` to ``path`` (gzip'd where the name ends in ``.gz``) through a
    ``.partial`` file, so an interrupted write keeps the report that was there."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    partial.write_bytes(report_bytes(report, path.name.endswith(".gz")))
    partial.replace(path)
    return path


def percent(value) -> str:
    """A fraction as a percentage with one decimal, ``n/a`` for None or NaN."""
    return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{100 * value:.1f}"


def _cell_values(run: dict, metric: str) -> list:
    return [run.get("metrics", {}).get(split, {}).get(metric) for split in EVAL_SPLITS]


def _runs_by_method(report: dict) -> dict[str, dict]:
    """The last run of each method in a report."""
    runs = {}
    for run in report["runs"]:
        runs[run["method"]] = run
    return runs


def _block(report: dict, methods: tuple[str, ...], metrics=("f_score", "ap")) -> list[str]:
    runs = _runs_by_method(report)
    present = [m for m in methods if m in runs]
    best: dict[tuple[str, int], float] = {}
    for metric in metrics:
        for j in range(len(EVAL_SPLITS)):
            values = [v for m in present
                      if (v := _cell_values(runs[m], metric)[j]) is not None and not math.isnan(v)]
            if values:
                best[(metric, j)] = max(values)
    lines = []
    for k, method in enumerate(present):
        cells = []
        for metric in metrics:
            parts = []
            for j, value in enumerate(_cell_values(runs[method], metric)):
                text = percent(value)
                if value is not None and len(present) > 1 and (metric, j) in best \
                        and round(100 * value, 1) == round(100 * best[(metric, j)], 1):
                    text = f"**{text}**"
                parts.append(text)
            cells.append(" / ".join(parts))
        task = report["task"] if k == 0 else ""
        lines.append(f"| {task} | {METHOD_NAMES.get(method, method)} | " + " | ".join(cells) + " |")
    return lines


#: Column headings of the report's metrics (``metrics`` keys of a run and split).
METRIC_HEADINGS: dict[str, str] = {"f_score": "F-score (%)", "ap": "AP (%)", "rate_matched_ap": "AP at π_ref (%)",
                                   "auc": "ROC-AUC (%)"}


def markdown_table(reports: list[dict], methods: tuple[str, ...] = COMPARISON_METHODS,
                   metrics: tuple[str, ...] = ("f_score", "ap")) -> str:
    """The paper-style table of ``methods`` over the tasks of ``reports`` (Markdown), one
    column per metric (default the paper's F-score and AP; METRIC_HEADINGS)."""
    ordered = sorted(reports, key=lambda r: TASK_ORDER.index(r["task"]) if r["task"] in TASK_ORDER else 99)
    lines = ["| task | method | " + " | ".join(METRIC_HEADINGS[m] for m in metrics) + " |",
             "|---|---|" + "---|" * len(metrics)]
    for report in ordered:
        lines.extend(_block(report, methods, metrics))
    return "\n".join(lines) + "\n"


def data_table(reports: list[dict]) -> str:
    """Trials and positives of each evaluation split per task (Markdown)."""
    lines = ["| task | split | trials | positives | positive rate |", "|---|---|---|---|---|"]
    for report in sorted(reports, key=lambda r: TASK_ORDER.index(r["task"]) if r["task"] in TASK_ORDER else 99):
        for split in EVAL_SPLITS:
            info = report.get("splits", {}).get(split)
            if info:
                rate = info["positives"] / info["trials"] if info["trials"] else math.nan
                lines.append(f"| {report['task']} | {split} | {info['trials']} | {info['positives']} | {percent(rate)} % |")
    return "\n".join(lines) + "\n"


def ours_beats_baselines(report: dict, metric: str = "ap") -> dict[str, bool]:
    """Per evaluation split: does ``ours`` strictly beat every other method in the report?"""
    runs = _runs_by_method(report)
    if "ours" not in runs:
        return {}
    out = {}
    for j, split in enumerate(EVAL_SPLITS):
        ours = _cell_values(runs["ours"], metric)[j]
        others = [_cell_values(r, metric)[j] for m, r in runs.items() if m != "ours"]
        out[split] = ours is not None and all(o is None or ours > o for o in others)
    return out


#: The rate-independent metrics of a run's metrics (o2o_core/evaluation/rate_metrics.py), in table order.
RATE_METRICS: tuple[str, ...] = ("rate_matched_ap", "auc")


def category_table(split_summary: dict) -> str | None:
    """Markdown: per scene and acting-object category of one evaluated split (a summary's
    ``evaluation[split]``), and per stacking ``stack_offset`` band where recorded, its
    trials, positives (count and rate) and every method's AP (%) on those trials, the best
    of the row bold (where two or more have one); None when the report recorded no
    categories."""
    by_category = split_summary.get("by_category")
    if not by_category:
        return None
    methods = list(split_summary["methods"])
    lines = ["| role | category | trials | positives | " + " | ".join(f"{m} AP (%)" for m in methods) + " |",
             "|---|---|---|---|" + "---|" * len(methods)]
    for role in recorded_roles(by_category):
        for category, row in by_category[role].items():
            aps = [row["ap"].get(m) for m in methods]
            known = [a for a in aps if a is not None]
            best = max(known) if len(known) > 1 else None           # bold needs a comparison
            cells = [f"**{percent(a)}**" if a is not None and a == best else percent(a) for a in aps]
            rate = row["positives"] / row["trials"] if row["trials"] else None
            lines.append(f"| {role} | {category} | {row['trials']} | {row['positives']} ({percent(rate)} %) | "
                         + " | ".join(cells) + " |")
    return "\n".join(lines)


def _bold_best(values: list) -> list[str]:
    """Each fraction in percent, the largest bold where two or more are known."""
    known = [v for v in values if v is not None]
    best = max(known) if len(known) > 1 else None
    return [f"**{percent(v)}**" if v is not None and v == best else percent(v) for v in values]


def category_rate_table(split_summary: dict) -> str | None:
    """Markdown: :func:`category_table`'s rows with every method's AP at pi_ref and ROC-AUC
    (cells "AP at pi_ref / ROC-AUC", %, the best of each half of a row bold); None when the
    report recorded no categories."""
    by_category = split_summary.get("by_category")
    if not by_category:
        return None
    methods = list(split_summary["methods"])
    lines = ["| role | category | trials | positives | "
             + " | ".join(f"{m} AP at π_ref / ROC-AUC (%)" for m in methods) + " |",
             "|---|---|---|---|" + "---|" * len(methods)]
    for role in recorded_roles(by_category):
        for category, row in by_category[role].items():
            halves = [_bold_best([(row.get(key) or {}).get(m) for m in methods]) for key in RATE_METRICS]
            rate = row["positives"] / row["trials"] if row["trials"] else None
            lines.append(f"| {role} | {category} | {row['trials']} | {row['positives']} ({percent(rate)} %) | "
                         + " | ".join(" / ".join(parts) for parts in zip(*halves)) + " |")
    return "\n".join(lines)
