"""Where a results run stands, read from its directories while it runs.

    python -m o2o_core.evaluation.run_status --data data --eval-data data-eval --runs runs \\
        [--train-positives 20000] [--eval-positives 1000] [--min-steps 5000] [--max-steps 40000] TASK...

``tools/results_pipeline.sh status [TASK...]`` calls it with the run's own targets.  For each
task it prints one line per split (trials and positives so far, against the positives the
split is generated to) and one line per training run (last step with a validation AP, that
AP, the convergence rule's verdict: ``converged``, ``max-steps`` or the step it trains to
next; o2o_core/training/convergence.py).  It reads the split manifests and ``log.csv``
files only, so it is safe to run beside the run; a split or run not started yet is
listed as such.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from o2o_core.data.splits import EVAL_SPLITS, TRAIN_SPLIT
from o2o_core.evaluation.records import Records
from o2o_core.methods import METHODS
from o2o_core.tasks import get_task
from o2o_core.training.convergence import ConvergenceRule, next_target, validation_points

#: The split roles of a results run, in the order it generates them.
SPLIT_ROLES = (("validation", "train_cat_test_shape"),
               *(("evaluation", s) for s in EVAL_SPLITS),
               ("training", TRAIN_SPLIT))


def split_status(records: Records, task: str, train_positives: int, eval_positives: int) -> list[dict]:
    """One dict per split role of ``task``: use, split, trials, positives (None: not started)
    and the positives it is generated to (None for the validation split, sized in trials)."""
    found = {(use, split): manifest for use, split, manifest in records.splits(task)}
    targets = {"training": train_positives, "evaluation": eval_positives, "validation": None}
    out = []
    for use, split in SPLIT_ROLES:
        manifest = found.get((use, split))
        out.append({"use": use, "split": split, "target_positives": targets[use],
                    "trials": None if manifest is None else int(manifest["trials"]),
                    "positives": None if manifest is None else int(manifest["positives"])})
    return out


def run_status(records: Records, task: str, rule: ConvergenceRule) -> list[dict]:
    """One dict per method: last validated step, its validation AP and the rule's verdict
    (all None while the run has no validation AP yet)."""
    out = []
    for method in METHODS:
        log = records.run_dir(task, method) / "log.csv"
        row = {"method": method, "step": None, "val_ap": None, "verdict": None}
        try:
            steps, aps = validation_points(log)
        except (FileNotFoundError, ValueError):
            out.append(row)
            continue
        row.update(step=int(steps[-1]), val_ap=float(aps[-1]), verdict=next_target(steps, aps, rule))
        out.append(row)
    return out


def render(task: str, splits: list[dict], runs: list[dict]) -> str:
    """The lines printed for one task."""
    lines = [f"{task}"]
    for s in splits:
        name = f"  {s['use']:<10} {s['split']:<21}"
        if s["trials"] is None:
            lines.append(f"{name} not started")
            continue
        rate = s["positives"] / s["trials"] if s["trials"] else 0.0
        goal = "" if s["target_positives"] is None else f" of {s['target_positives']}"
        done = s["target_positives"] is not None and s["positives"] >= s["target_positives"]
        lines.append(f"{name} {s['trials']:>7} trials, {s['positives']:>6}{goal} positives ({rate:.1%})"
                     + ("  done" if done else ""))
    for r in runs:
        name = f"  train      {r['method']:<21}"
        if r["step"] is None:
            lines.append(f"{name} not started")
            continue
        verdict = r["verdict"] if isinstance(r["verdict"], str) else f"next: step {r['verdict']}"
        lines.append(f"{name} step {r['step']:>6}, val AP {100 * r['val_ap']:.1f}, {verdict}")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m o2o_core.evaluation.run_status",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("tasks", nargs="+", metavar="TASK")
    p.add_argument("--data", default="data", help="training and validation splits (default data)")
    p.add_argument("--eval-data", default="data-eval", help="evaluation splits (default data-eval)")
    p.add_argument("--runs", default="runs", help="run directories <task>-<method> (default runs)")
    p.add_argument("--train-positives", type=int, default=20000)
    p.add_argument("--eval-positives", type=int, default=1000)
    d = ConvergenceRule()
    p.add_argument("--min-steps", type=int, default=d.min_steps)
    p.add_argument("--max-steps", type=int, default=d.max_steps)
    args = p.parse_args(argv)
    try:
        tasks = [get_task(t).name for t in args.tasks]
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    records = Records(Path(args.data), Path(args.eval_data), Path(args.runs), Path(args.runs) / "eval")
    rule = ConvergenceRule(min_steps=args.min_steps, max_steps=args.max_steps)
    for task in tasks:
        print(render(task, split_status(records, task, args.train_positives, args.eval_positives),
                     run_status(records, task, rule)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
