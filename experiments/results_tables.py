"""Markdown tables for docs/RESULTS.md from the results run's records.

    python -m experiments.results_tables --records experiments/records > tables.md
    python -m experiments.results_tables --data data --eval-data data-eval --runs runs \\
        [--reports runs/eval/*.json] > tables.md          (the run's own directories)

``--records`` reads a records directory (``experiments.records_io``: manifests, logs,
checkpoint sidecars, evaluation reports); the second form reads the same files where the
run left them (reports: ``--reports`` files, else ``RUNS/eval/<task>.json``).  Each
task's *table step* is ours' last validated step (the step the other methods trained to
and the evaluation compared); training stops differ per task.  Prints, all read from
files, none typed in:

- the comparison and the ablation in the paper's table formats (F-score / AP of each
  method at the table step, per task, from the evaluation reports;
  ``o2o_core.evaluation.report``), each followed by the same table of the rate-independent
  metrics (the AP at the reference positive rate pi_ref, the training split's, and ROC-AUC,
  from the reports' per-trial scores; ``o2o_core.evaluation.rate_metrics``) and the
  reference rates;
- base rates: per task and evaluation split, its positive rate, pi_ref and ours' AP,
  rate-matched AP and ROC-AUC (why AP falls with the positive rate and the others do not);
- stacking on the reference protocol: every method's AP over every trial beside its AP on
  the reference code's two trials per scene (``experiments.reference_protocol``,
  through the summary), the number that compares with the paper's stacking table;
- does ours have the best AP: per task and evaluation split, ours' AP, the best other
  method at the table step, the margin with its paired-bootstrap 95 % interval (computed
  by ``experiments.summary``, the numbers of ``docs/results/summary.json``); then
  the same for the rate-matched AP and ROC-AUC (the best other method by each);
- ours against the ablation: the same margins over ``ablated``;
- data: trials, positives, positive rate, scenes and generation wall time (summed over the
  generation runs that wrote it) of every split, from each split's ``manifest.json``;
- training: per run the task's table step, the training wall time and CPU-hours to it
  (log.csv ``wall_s`` x the run's threads), its last step and its median samples/s;
- AP by category: per task and evaluation split, every method's AP on the trials of each
  scene and acting-object category (``o2o_core.evaluation.by_category``), when the
  report recorded them, and a second table of their rate-matched AP and ROC-AUC;
- learning curves: per task, validation AP (%) of every run at about ``--curve-points``
  steps up to the table step (multiples of ours' validation interval, or ``--curve-every``).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from experiments.recipe import Recipe
from experiments.records_io import Records, cpu_hours
from experiments.summary import DRAWS, SEED, build_summary, reference_rate
from o2o_core.evaluation.rate_metrics import (
    METRIC_LABELS,
    add_rate_metrics,
    rate_table,
    reference_note,
)
from o2o_core.evaluation.report import (
    ABLATION_METHODS,
    COMPARISON_METHODS,
    RATE_METRICS,
    category_rate_table,
    category_table,
    markdown_table,
    percent,
)
from o2o_core.methods import METHODS
from o2o_core.tasks import TASK_NAMES


def splits_table(records: Records) -> str:
    """Markdown: one row per (task, split) on record."""
    lines = ["| task | split | use | trials | positives | positive rate | scenes | generation wall s |",
             "|---|---|---|---|---|---|---|---|"]
    for task in TASK_NAMES:
        for use, split, m in records.splits(task):
            lines.append(f"| {task} | {split} | {use} | {m['trials']} | {m['positives']} | "
                         f"{100 * m['positives'] / max(1, m['trials']):.1f} % | {m['scenes']} | "
                         f"{sum(run.get('wall_s', 0.0) for run in m.get('runs', [])):.0f} |")
    return "\n".join(lines)


def _at_step(rows: list[dict], step: int | None, key: str) -> float:
    hits = [r[key] for r in rows if step is not None and int(r["step"]) == step]
    return hits[-1] if hits else math.nan


def _cell(value: float, fmt: str) -> str:
    return "" if math.isnan(value) else format(value, fmt)


def training_table(records: Records) -> str:
    """Markdown: per run its task's table step, wall time and CPU-hours to it, its last
    step and its median samples/s."""
    lines = ["| task | method | table step | train s (to table step) | CPU-hours (to table step) | threads "
             "| last step | samples/s (median) |",
             "|---|---|---|---|---|---|---|---|"]
    for task in TASK_NAMES:
        step = records.table_step(task)
        for method in METHODS:
            rows = records.log(task, method)
            if not rows:
                continue
            threads = records.threads(task, method)
            rates = [r["samples_per_s"] for r in rows if not math.isnan(r["samples_per_s"])]
            lines.append(f"| {task} | {method} | {'' if step is None else step} | "
                         f"{_cell(_at_step(rows, step, 'wall_s'), '.0f')} | "
                         f"{_cell(cpu_hours(rows, step, threads) if step else math.nan, '.2f')} | "
                         f"{threads or ''} | {int(rows[-1]['step'])} | "
                         f"{_cell(float(np.median(rates)) if rates else math.nan, '.1f')} |")
    return "\n".join(lines)


def curve_steps(records: Records, task: str, every: int | None = None, points: int = 10) -> list[int]:
    """The learning-curve table's steps of ``task``: multiples of ``every`` (default: the
    multiple of ours' validation interval giving at most ``points`` columns) up to the
    table step, which is always the last column."""
    step = records.table_step(task)
    if step is None:
        return []
    if every is None:
        validated = sorted({int(r["step"]) for r in records.log(task, "ours") if not math.isnan(r["val_ap"])})
        interval = int(np.min(np.diff(validated))) if len(validated) > 1 else step
        every = interval * max(1, math.ceil(step / interval / max(1, points)))
    steps = list(range(every, step + 1, every))
    return steps if steps and steps[-1] == step else steps + [step]


def curves_table(records: Records, every: int | None = None, points: int = 10) -> str:
    """Markdown: per task a table of validation AP (%) at :func:`curve_steps`."""
    blocks = []
    for task in TASK_NAMES:
        steps = curve_steps(records, task, every, points)
        if not steps:
            continue
        lines = [f"{task} (table step {steps[-1]}):", "",
                 "| method | " + " | ".join(map(str, steps)) + " |", "|---|" + "---|" * len(steps)]
        for method in METHODS:
            rows = records.log(task, method)
            if rows:
                lines.append(f"| {method} | " + " | ".join(_cell(100 * _at_step(rows, s, "val_ap"), ".1f")
                                                           for s in steps) + " |")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


def _interval(margin: dict) -> str:
    interval = margin.get("interval_points")
    return "" if interval is None else "{:+.1f} .. {:+.1f}".format(*interval)


def _points(value) -> str:
    return "n/a" if value is None else f"{value:+.1f}"


def _margins(summary: dict, key: str):
    """(task, split, ours' step, margin) of every comparison ``key`` in the summary."""
    for task, entry in summary["tasks"].items():
        for split, result in entry["evaluation"].items():
            if result[key] is not None:
                yield task, split, result["methods"]["ours"]["step"], result[key]


def verdict_table(summary: dict) -> str:
    """Markdown: per task and split, ours' AP minus the best other method's at the table
    step (points), who that is, and the paired-bootstrap 95 % interval of the difference
    (empty when the report holds no per-trial scores)."""
    lines = ["| task | split | step | ours AP (%) | best other method | its AP (%) | ours - best (points) "
             "| 95 % interval (bootstrap) | ours best? |",
             "|---|---|---|---|---|---|---|---|---|"]
    for task, split, step, m in _margins(summary, "ours_vs_best_other"):
        best = m["margin_points"] is not None and m["margin_points"] > 0
        lines.append(f"| {task} | {split} | {step} | {percent(m['ours_ap'])} | {m['method']} | {percent(m['other_ap'])} | "
                     f"{_points(m['margin_points'])} | {_interval(m)} | {'yes' if best else 'no'} |")
    return "\n".join(lines)


#: The rate-independent metrics of the margin tables, as summary keys.
def rate_verdict_table(summary: dict) -> str:
    """Markdown: per task, split and rate-independent metric (AP at pi_ref, ROC-AUC), ours'
    value minus the best other method's by that metric at the table step (points), who that
    is, and the paired-bootstrap 95 % interval of the difference."""
    lines = ["| task | split | metric | ours (%) | best other method | its (%) | ours - best (points) "
             "| 95 % interval (bootstrap) | ours best? |",
             "|---|---|---|---|---|---|---|---|---|"]
    for task, entry in summary["tasks"].items():
        for split, result in entry["evaluation"].items():
            for metric in RATE_METRICS:
                m = result.get(f"ours_vs_best_other_{metric}")
                if m is None:
                    continue
                best = m["margin_points"] is not None and m["margin_points"] > 0
                lines.append(f"| {task} | {split} | {METRIC_LABELS[metric]} | {percent(m[f'ours_{metric}'])} | "
                             f"{m['method']} | {percent(m[f'other_{metric}'])} | {_points(m['margin_points'])} | "
                             f"{_interval(m)} | {'yes' if best else 'no'} |")
    return "\n".join(lines)


def rate_ablation_margin_table(summary: dict) -> str:
    """Markdown: ours' rate-matched AP and ROC-AUC minus the ablation's at the table step,
    with the paired-bootstrap 95 % intervals."""
    lines = ["| task | split | metric | ours (%) | ablated (%) | ours - ablated (points) | 95 % interval (bootstrap) |",
             "|---|---|---|---|---|---|---|"]
    for task, entry in summary["tasks"].items():
        for split, result in entry["evaluation"].items():
            for metric in RATE_METRICS:
                m = result.get(f"ours_vs_ablated_{metric}")
                if m is not None:
                    lines.append(f"| {task} | {split} | {METRIC_LABELS[metric]} | {percent(m[f'ours_{metric}'])} | "
                                 f"{percent(m[f'other_{metric}'])} | {_points(m['margin_points'])} | {_interval(m)} |")
    return "\n".join(lines)


def base_rate_table(summary: dict) -> str | None:
    """Markdown: per task and evaluation split, the split's positive rate, the task's
    reference rate pi_ref and ours' AP, AP at pi_ref and ROC-AUC at the table step; None
    without an evaluated ours."""
    lines = ["| task | split | positive rate (%) | π_ref (%) | ours AP (%) | ours AP at π_ref (%) | ours ROC-AUC (%) |",
             "|---|---|---|---|---|---|---|"]
    for task, entry in summary["tasks"].items():
        rate = (entry.get("reference_rate") or {}).get("value")
        for split, result in entry["evaluation"].items():
            ours = result["methods"].get("ours")
            if ours is None:
                continue
            positive = result["positives"] / result["trials"] if result.get("trials") else None
            lines.append(f"| {task} | {split} | {percent(positive)} | {percent(rate)} | {percent(ours['ap'])} | "
                         f"{percent(ours['rate_matched_ap'])} | {percent(ours['auc'])} |")
    return "\n".join(lines) if len(lines) > 2 else None


def reference_protocol_table(summary: dict, reports: list[dict] = ()) -> str | None:
    """Markdown: stacking's AP of every method per evaluation split over every trial (the
    comparison table's, from the stacking report among ``reports`` where given, else the
    summary's rounded one) beside its AP on the reference code's protocol with the 95 %
    bootstrap interval over scenes, then per split the scenes and trials that protocol used;
    None without it."""
    stacking = next((r for r in reports if r.get("task") == "stacking"), None)
    reported = {} if stacking is None else {run["method"]: run.get("metrics", {}) for run in stacking["runs"]}
    entry = summary["tasks"].get("stacking") or {}
    found = [(split, r["reference_protocol"], r) for split, r in entry.get("evaluation", {}).items()
             if r.get("reference_protocol")]
    if not found:
        return None
    lines = ["| split | method | AP (%), every trial | AP (%), reference protocol | 95 % interval (bootstrap over scenes) |",
             "|---|---|---|---|---|"]
    notes = []
    for split, protocol, result in found:
        for method, value in protocol["methods"].items():
            interval = value.get("interval")
            every = (reported.get(method, {}).get(split) or result["methods"].get(method, {})).get("ap")
            lines.append(f"| {split} | {method} | {percent(every)} | "
                         f"{percent(value.get('ap'))} | "
                         + ("" if not interval or None in interval else
                            f"{percent(interval[0])} .. {percent(interval[1])}") + " |")
        notes.append(f"`{split}`: {protocol['used']} of {protocol['scenes']} scenes "
                     f"({protocol['no_stacked']} without a trial within 2 cm of the stack, {protocol['no_ground']} "
                     f"without one on the ground), {protocol['trials']} trials, {protocol['positives']} positives "
                     f"({protocol['stacked_positives']} of the stacked trials succeeded in our simulation, "
                     f"{protocol['ground_positives']} of the ground trials)")
    return "\n".join(lines) + "\n\nTrials of the protocol: " + "; ".join(notes) + "."


def ablation_margin_table(summary: dict) -> str:
    """Markdown: ours' AP minus the ablation's at the table step, with the paired-bootstrap
    95 % interval."""
    lines = ["| task | split | step | ours AP (%) | ablated AP (%) | ours - ablated (points) "
             "| 95 % interval (bootstrap) |",
             "|---|---|---|---|---|---|---|"]
    for task, split, step, m in _margins(summary, "ours_vs_ablated"):
        lines.append(f"| {task} | {split} | {step} | {percent(m['ours_ap'])} | {percent(m['other_ap'])} | "
                     f"{_points(m['margin_points'])} | {_interval(m)} |")
    return "\n".join(lines)


def category_tables(summary: dict) -> str | None:
    """Markdown: :func:`category_table` of every evaluated task and split that recorded its
    trials' categories, each under a bold ``task, split`` line and followed by its
    :func:`category_rate_table`; None when none did."""
    blocks = [f"**{task}, `{split}`**\n\n{table}\n\nThe same trials, AP at π_ref "
              f"({percent((entry.get('reference_rate') or {}).get('value'))} %) and ROC-AUC:\n\n"
              f"{category_rate_table(result)}"
              for task, entry in summary["tasks"].items() for split, result in entry["evaluation"].items()
              if (table := category_table(result)) is not None]
    return "\n\n".join(blocks) if blocks else None


def excluded_note(summary: dict) -> str:
    """One line per report run left out of the comparison (not at its task's table step)."""
    return "\n".join(f"- {task}: {run['method']} (step {run['step']}) is not at the table step "
                     f"{entry['table_step']}; left out" for task, entry in summary["tasks"].items()
                     for run in entry["excluded_runs"])


def evaluation_reports(records: Records) -> list[dict]:
    """Every task's evaluation report on record, in task order (read once per caller), each
    run's metrics with its ROC-AUC and rate-matched AP at the task's reference rate
    (``experiments.summary.reference_rate``) from its per-trial scores."""
    return [add_rate_metrics(r, reference_rate(records, t, r), intervals=False)
            for t in TASK_NAMES if (r := records.report(t)) is not None]


def comparison_table(reports: list[dict]) -> str | None:
    """The paper's Table 1 format (the four compared methods) over ``reports``
    (:func:`evaluation_reports`); None before any task is evaluated."""
    return markdown_table(reports, COMPARISON_METHODS).rstrip() if reports else None


def comparison_rate_table(reports: list[dict]) -> str | None:
    """:func:`comparison_table`'s cells in AP at pi_ref and ROC-AUC, then each task's pi_ref;
    None before any task is evaluated."""
    return (rate_table(reports, COMPARISON_METHODS) + "\n" + reference_note(reports)) if reports else None


def _has_ablation(reports: list[dict]) -> bool:
    return any(r["method"] == "ablated" for report in reports for r in report["runs"])


def ablation_table(reports: list[dict]) -> str | None:
    """The paper's ablation table format (ablated against ours) over ``reports``; None
    before any report holds the ablation."""
    return markdown_table(reports, ABLATION_METHODS).rstrip() if _has_ablation(reports) else None


def ablation_rate_table(reports: list[dict]) -> str | None:
    """:func:`ablation_table`'s cells in AP at pi_ref and ROC-AUC; None before any report
    holds the ablation."""
    return rate_table(reports, ABLATION_METHODS).rstrip() if _has_ablation(reports) else None


def render(records: Records, curve_every: int | None = None, curve_points: int = 10,
           draws: int = DRAWS, seed: int = SEED) -> str:
    """Every section (module docstring) as one Markdown text."""
    summary = build_summary(records, draws, seed)
    reports = evaluation_reports(records)
    parts = [f"### {title}\n\n{table}" for title, table in
             (("Comparison (paper Table 1 format)", comparison_table(reports)),
              ("Comparison, rate-independent", comparison_rate_table(reports)),
              ("Ablation (paper's ablation table format)", ablation_table(reports)),
              ("Ablation, rate-independent", ablation_rate_table(reports)),
              ("Base rates", base_rate_table(summary)),
              ("Stacking on the reference protocol", reference_protocol_table(summary, reports))) if table]
    if any(entry["evaluation"] for entry in summary["tasks"].values()):
        note = excluded_note(summary)
        parts.append("### Does ours have the best AP?\n\n" + verdict_table(summary) + ("\n\n" + note if note else ""))
        parts.append("### Does ours have the best rate-matched AP and ROC-AUC?\n\n" + rate_verdict_table(summary))
        parts.append("### Ours against the ablation\n\n" + ablation_margin_table(summary)
                     + "\n\n" + rate_ablation_margin_table(summary))
        if (categories := category_tables(summary)) is not None:
            parts.append("### AP by category\n\n" + categories)
    parts.append("### Data\n\n" + splits_table(records))
    parts.append("### Training\n\n" + training_table(records))
    parts.append("### Learning curves (validation AP %)\n\n" + curves_table(records, curve_every, curve_points))
    return "\n\n".join(parts) + "\n"


def main(argv=None) -> int:
    recipe = Recipe.load()                     # the default directories
    parser = argparse.ArgumentParser(prog="python -m experiments.results_tables", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--records", type=Path, default=None, help="a records directory (experiments/records)")
    parser.add_argument("--data", type=Path, default=recipe.data, help="without --records: training + validation")
    parser.add_argument("--eval-data", type=Path, default=None, help="without --records: evaluation splits")
    parser.add_argument("--runs", type=Path, default=recipe.runs, help="without --records: run directories")
    parser.add_argument("--reports", nargs="*", type=Path, default=None,
                        help="without --records: o2o eval --out reports (default RUNS/eval/<task>.json)")
    parser.add_argument("--curve-every", type=int, default=None, help="learning-curve column interval (steps)")
    parser.add_argument("--curve-points", type=int, default=10, help="learning-curve columns per task (about)")
    parser.add_argument("--draws", type=int, default=DRAWS, help="bootstrap resamples")
    parser.add_argument("--seed", type=int, default=SEED, help="bootstrap seed")
    args = parser.parse_args(argv)
    if args.records is not None:
        if not args.records.is_dir():
            parser.error(f"no records directory {args.records}")
        records = Records.at(args.records)
    else:
        records = Records(args.data, args.eval_data, args.runs,
                          tuple(args.reports) if args.reports else args.runs / "eval")
    print(render(records, args.curve_every, args.curve_points, args.draws, args.seed), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
