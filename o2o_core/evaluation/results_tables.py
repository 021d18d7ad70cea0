"""Markdown tables for docs/RESULTS.md from what a results run left on disk.

    python -m o2o_core.evaluation.results_tables --data data --eval-data data-eval --runs runs \\
        [--table-step 400] [--curve-every 40] > tables.md

Prints four sections (each a Markdown table), all read from files, none typed in:

- data: trials, positives, positive rate, scenes and generation wall time (summed over the
  generation runs that wrote it) of every split, from each split's ``manifest.json`` (training + validation under ``--data``, evaluation under
  ``--eval-data``);
- training: per run, the training wall time to ``--table-step`` (``wall_s`` in log.csv),
  the last step and the median samples/s;
- learning curves: validation AP (%) of every run every ``--curve-every`` steps (log.csv);
- with ``--reports`` (``o2o eval --out`` JSON files): whether ``ours`` has the best AP of
  all methods on each split of each task, with its margin over the best other method, and
  its margin over the ablation (both with paired-bootstrap 95 % intervals).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from o2o_core.evaluation.metrics import average_precision
from o2o_core.tasks import TASK_NAMES
from o2o_core.training.logger import read_log
from o2o_core.training.data_paths import EVAL_SPLITS, TRAIN_SPLIT

METHODS = ("ours", "b-posnor", "b-bbox", "b-3branch", "ablated")


def read_run_log(run: Path) -> list[dict]:
    """Rows of RUN/log.csv (o2o_core.training.logger.read_log) with empty cells as nan."""
    path = run / "log.csv"
    if not path.is_file():
        return []
    return [{k: (math.nan if v is None else v) for k, v in row.items()} for row in read_log(path)]


def data_table(data: Path, eval_data: Path | None) -> str:
    """Markdown: one row per (task, split) found under ``data`` and ``eval_data``."""
    lines = ["| task | split | use | trials | positives | positive rate | scenes | generation wall s |",
             "|---|---|---|---|---|---|---|---|"]
    sources = [(data, TRAIN_SPLIT, "training")] + [(data, s, "validation") for s in EVAL_SPLITS]
    if eval_data is not None:
        sources += [(eval_data, s, "evaluation") for s in EVAL_SPLITS]
    for task in TASK_NAMES:
        for root, split, use in sources:
            path = root / task / split / "manifest.json"
            if not path.is_file():
                continue
            m = json.loads(path.read_text())
            lines.append(f"| {task} | {split} | {use} | {m['trials']} | {m['positives']} | "
                         f"{100 * m['positives'] / max(1, m['trials']):.1f} % | {m['scenes']} | "
                         f"{sum(run.get('wall_s', 0.0) for run in m.get('runs', [])):.0f} |")
    return "\n".join(lines)


def _at_step(rows: list[dict], step: int, key: str) -> float:
    hits = [r[key] for r in rows if int(r["step"]) == step]
    return hits[-1] if hits else math.nan


def training_table(runs: Path, table_step: int) -> str:
    """Markdown: per run the wall time to ``table_step``, its last step and median samples/s."""
    lines = ["| task | method | train s (to step %d) | last step | samples/s (median) |" % table_step,
             "|---|---|---|---|---|"]
    for task in TASK_NAMES:
        for method in METHODS:
            rows = read_run_log(runs / f"{task}-{method}")
            if not rows:
                continue
            rates = [r["samples_per_s"] for r in rows if not math.isnan(r["samples_per_s"])]
            wall = _at_step(rows, table_step, "wall_s")
            lines.append(f"| {task} | {method} | {wall:.0f} | {int(rows[-1]['step'])} | "
                         f"{np.median(rates):.1f} |")
    return "\n".join(lines)


def curves_table(runs: Path, every: int, last: int) -> str:
    """Markdown: validation AP (%) every ``every`` steps up to ``last``."""
    steps = list(range(every, last + 1, every))
    lines = ["| task | method | " + " | ".join(map(str, steps)) + " |", "|---|---|" + "---|" * len(steps)]
    for task in TASK_NAMES:
        for method in METHODS:
            rows = read_run_log(runs / f"{task}-{method}")
            if not rows:
                continue
            cells = [_at_step(rows, s, "val_ap") for s in steps]
            lines.append(f"| {task} | {method} | " + " | ".join("" if math.isnan(c) else f"{100 * c:.1f}"
                                                               for c in cells) + " |")
    return "\n".join(lines)


def bootstrap_ap_difference(a: np.ndarray, b: np.ndarray, labels: np.ndarray, draws: int = 1000,
                            seed: int = 0) -> tuple[float, float]:
    """95 % interval of AP(a) - AP(b) in points, resampling trials with replacement (paired).

    ``a``, ``b``: scores [T] of two methods on the same trials; ``labels`` [T] in {0, 1}.
    """
    rng = np.random.default_rng(seed)
    diffs = []
    for _ in range(draws):
        rows = rng.integers(0, len(labels), len(labels))
        diffs.append(average_precision(a[rows], labels[rows]) - average_precision(b[rows], labels[rows]))
    lo, hi = np.nanpercentile(np.asarray(diffs) * 100, [2.5, 97.5])
    return float(lo), float(hi)


def _paired(run_a: dict, run_b: dict, split: str):
    """(scores a, scores b, labels) on the trials both runs scored, or None without per-trial data."""
    ta, tb = (run.get("per_trial", {}).get(split) for run in (run_a, run_b))
    if not ta or not tb:
        return None
    b_by_trial = dict(zip(tb["trial"], tb["score"]))
    keep = [i for i, t in enumerate(ta["trial"]) if t in b_by_trial]
    a = np.asarray([ta["score"][i] for i in keep])
    b = np.asarray([b_by_trial[ta["trial"][i]] for i in keep])
    return a, b, np.asarray([ta["label"][i] for i in keep])


def verdict_table(reports: list[Path]) -> str:
    """Markdown: per task and split, ours' AP minus the best other method's (points), who that
    is, and a paired-bootstrap 95 % interval of the difference when the reports hold per-trial
    scores (``o2o eval`` writes them)."""
    lines = ["| task | split | ours AP (%) | best other method | its AP (%) | ours - best (points) "
             "| 95 % interval (bootstrap) | ours best? |",
             "|---|---|---|---|---|---|---|---|"]
    for path in reports:
        report = json.loads(Path(path).read_text())
        runs = {r["method"]: r for r in report["runs"]}
        if "ours" not in runs or len(runs) < 2:
            continue
        for split in EVAL_SPLITS:
            ours = 100 * runs["ours"]["metrics"][split]["ap"]
            name, best = max(((m, 100 * r["metrics"][split]["ap"]) for m, r in runs.items() if m != "ours"),
                             key=lambda item: item[1])
            paired = _paired(runs["ours"], runs[name], split)
            interval = "" if paired is None else "{:+.1f} .. {:+.1f}".format(*bootstrap_ap_difference(*paired))
            lines.append(f"| {report['task']} | {split} | {ours:.1f} | {name} | {best:.1f} | {ours - best:+.1f} | "
                         f"{interval} | {'yes' if ours > best else 'no'} |")
    return "\n".join(lines)


def ablation_margin_table(reports: list[Path]) -> str:
    """Markdown: ours' AP minus the ablation's, with the paired-bootstrap 95 % interval."""
    lines = ["| task | split | ours AP (%) | ablated AP (%) | ours - ablated (points) | 95 % interval (bootstrap) |",
             "|---|---|---|---|---|---|"]
    for path in reports:
        report = json.loads(Path(path).read_text())
        runs = {r["method"]: r for r in report["runs"]}
        if "ours" not in runs or "ablated" not in runs:
            continue
        for split in EVAL_SPLITS:
            ours, abl = (100 * runs[m]["metrics"][split]["ap"] for m in ("ours", "ablated"))
            paired = _paired(runs["ours"], runs["ablated"], split)
            interval = "" if paired is None else "{:+.1f} .. {:+.1f}".format(*bootstrap_ap_difference(*paired))
            lines.append(f"| {report['task']} | {split} | {ours:.1f} | {abl:.1f} | {ours - abl:+.1f} | {interval} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=Path("data"))
    parser.add_argument("--eval-data", type=Path, default=None)
    parser.add_argument("--runs", type=Path, default=Path("runs"))
    parser.add_argument("--table-step", type=int, required=True)
    parser.add_argument("--curve-every", type=int, default=40)
    parser.add_argument("--curve-last", type=int, default=None, help="last step of the curves (default: table step)")
    parser.add_argument("--reports", nargs="*", type=Path, default=[], help="o2o eval --out reports (verdict table)")
    args = parser.parse_args(argv)
    if args.reports:
        print("### Does ours have the best AP?\n\n" + verdict_table(args.reports) + "\n")
        print("### Ours against the ablation\n\n" + ablation_margin_table(args.reports) + "\n")
    print("### Data\n\n" + data_table(args.data, args.eval_data) + "\n")
    print("### Training\n\n" + training_table(args.runs, args.table_step) + "\n")
    print("### Learning curves (validation AP %)\n\n"
          + curves_table(args.runs, args.curve_every, args.curve_last or args.table_step) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
