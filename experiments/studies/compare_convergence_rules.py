"""What the stopping rule before and the slope test decide on recorded training logs.

    .venv/bin/python -m experiments.studies.compare_convergence_rules [experiments/records/runs/*/log.csv]
        [--min-steps 5000] [--max-steps 40000]
    .venv/bin/python -m experiments.studies.compare_convergence_rules --errors [--positives 500]

For each log.csv (default: every run on record, experiments/records/runs/*/log.csv) it
prints the run, its last validated step, the rule before's verdict with its smoothed gain,
and the slope test's verdict (o2o_core/training/convergence.py) with the slope, its
standard error and its upper bound (AP points per 1000 steps) and where the error came
from.  A verdict is ``converged``, ``max-steps`` or the step the run would train to next.
Only ``ours`` is stopped by a rule in the results run (the others train to its step); the
others' verdicts show what the rules make of more curves.

``--errors`` measures, instead, the noise the rule works against: for each task on record,
the bootstrap AP error (:func:`o2o_core.evaluation.metrics.bootstrap_ap_se`, 200 draws, seed 0) of
``ours`` at the table step on its evaluation report's ``train_cat_test_shape`` trials (the
same kind of split as validation, another seed): all of them, and the first trials (by
trial id, the order ``o2o datagen`` makes them in) up to ``--positives`` positives, the size
validation is now generated to.

The rule before, frozen here for the comparison (it no longer steers any run): converged
at ``min_steps`` or later once the best validation AP after step ``0.8 * last``, smoothed
by a trailing mean over 3 evaluations, exceeds the best one up to that step by at most
0.5 points.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from experiments.recipe import Recipe
from experiments.records_io import Records
from o2o_core.evaluation.metrics import bootstrap_ap_se
from o2o_core.tasks import TASK_NAMES
from o2o_core.training.convergence import (
    ConvergenceRule,
    next_target,
    slope_test,
    smoothed,
    validation_series,
)

ROOT = Path(__file__).resolve().parents[2]
RECORDS = ROOT / "experiments" / "records"
#: The rule before's parameters: fraction of the steps, gain (AP), evaluations smoothed.
OLD_WINDOW, OLD_MIN_GAIN, OLD_SMOOTH = 0.2, 0.005, 3


def old_gain(steps: np.ndarray, aps: np.ndarray) -> float:
    """Best smoothed AP after step 0.8 * last minus the best one up to it (+inf when either
    side has no evaluation)."""
    ap = smoothed(aps, OLD_SMOOTH)
    cut = (1.0 - OLD_WINDOW) * steps[-1]
    before, after = ap[steps <= cut], ap[steps > cut]
    if len(before) == 0 or len(after) == 0:
        return math.inf
    return float(after.max() - before.max())


def old_next_target(steps: np.ndarray, aps: np.ndarray, rule: ConvergenceRule):
    """The rule before's verdict; where it does not stop, the same min/max/growth as now."""
    if int(steps[-1]) >= rule.min_steps and old_gain(steps, aps) <= OLD_MIN_GAIN:
        return "converged"
    return next_target(steps, aps, dataclasses.replace(rule, max_slope=-math.inf))


def compare(log_csv: Path, rule: ConvergenceRule) -> dict:
    """Both verdicts of one log: run, step, old (verdict), old_gain (points), new (verdict), test."""
    steps, aps, ses = validation_series(log_csv)
    return {"run": log_csv.parent.name, "step": int(steps[-1]), "old": old_next_target(steps, aps, rule),
            "old_gain": 100 * old_gain(steps, aps), "new": next_target(steps, aps, rule, ses=ses),
            "test": slope_test(steps, aps, rule, ses)}


def render(rows: list[dict]) -> str:
    """A Markdown table of :func:`compare`'s rows."""
    lines = ["| run | last step | rule before (gain, points) | slope test | slope +- error | upper bound "
             "| error from |", "|---|---:|---|---|---:|---:|---|"]
    for r in rows:
        t = r["test"]
        lines.append(f"| {r['run']} | {r['step']} | {r['old']} ({r['old_gain']:+.2f}) | {r['new']} | "
                     f"{t.slope:+.2f} +- {t.se:.2f} | {t.upper:+.2f} | {t.source} ({t.points} points) |")
    return "\n".join(lines)


def validation_errors(records: Records, positives: int) -> str:
    """A Markdown table of ``--errors`` (module docstring): per task, the trials and
    positives and the bootstrap AP error (points) of ours on all its scored held-out-shape
    trials, then on their first trials up to ``positives`` positives."""
    lines = [f"| task | trials / positives | AP error, all (points) | first trials to {positives} positives "
             "| AP error there (points) |", "|---|---:|---:|---:|---:|"]
    for task in TASK_NAMES:
        report = records.report(task) or {}
        step = records.table_step(task)
        ours = [r for r in report.get("runs", []) if r.get("method") == "ours" and r.get("step") == step]
        per = (ours[0].get("per_trial") or {}).get("train_cat_test_shape") if ours else None
        if not per:
            continue
        order = np.argsort(per["trial"], kind="stable")
        labels, scores = np.asarray(per["label"])[order], np.asarray(per["score"], dtype=np.float64)[order]
        end = int(np.searchsorted(np.cumsum(labels), positives)) + 1
        lines.append(f"| {task} | {len(labels)} / {int(labels.sum())} | {100 * bootstrap_ap_se(scores, labels):.2f} | "
                     f"{min(end, len(labels))} / {int(labels[:end].sum())} | "
                     f"{100 * bootstrap_ap_se(scores[:end], labels[:end]):.2f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("logs", nargs="*", type=Path, help="log.csv files (default: the recorded runs)")
    recipe = Recipe.load()                         # the run's step budget and validation size
    p.add_argument("--min-steps", type=int, default=recipe.min_steps)
    p.add_argument("--max-steps", type=int, default=recipe.max_steps)
    p.add_argument("--errors", action="store_true", help="the bootstrap AP error of ours' held-out-shape trials")
    positives = max(recipe.positives["validation"].values())
    p.add_argument("--positives", type=int, default=positives,
                   help=f"with --errors: the validation size (default, the recipe's: {positives})")
    args = p.parse_args(argv)
    if args.errors:
        print(validation_errors(Records.at(RECORDS), args.positives))
        return 0
    logs = args.logs or sorted((RECORDS / "runs").glob("*/log.csv"))
    if not logs:
        print("error: no log.csv given or on record", file=sys.stderr)
        return 2
    rule = ConvergenceRule(min_steps=args.min_steps, max_steps=args.max_steps)
    print(render([compare(path, rule) for path in logs]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
