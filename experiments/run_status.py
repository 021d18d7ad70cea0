"""Where a results run stands, read from its directories while it runs.

    python -m experiments.run_status --data data --eval-data data-eval --runs runs \\
        [--train-positives 20000,pushing=10000] [--eval-positives 1000,pushing=500] \\
        [--val-positives 500] [--min-steps 5000] [--max-steps 40000] [--cut TASK=METHOD+METHOD...] TASK...

``experiments/pipeline.sh status [TASK...]`` calls it with the run's own targets.  For each
task it prints one line per split (trials and positives so far, against the positives the
split is generated to) and one line per training run (last step with a validation AP, that
AP, its verdict: for ``ours`` the convergence rule's, ``converged``, ``max-steps`` or the
step it trains to next (o2o_core/training/convergence.py); for the other methods ``done``
or the step ours stopped at, which they train to).  Where a split or run is not finished yet, it
adds its rate and the hours left at that rate: a split's trials/s of its latest generation
run and the trials its positive rate so far needs to reach the target, or the end of the
wave it generates if that is further (a wave runs whole), never past its trial cap; a run's
training seconds per step over its last logged rows (``wall_s``: validation and checkpoints
excluded) and the steps to the step it trains to next.  It reads the split manifests and
``log.csv`` files only, so it is safe to run beside the run; a split or run not started yet
is listed as such.  A method the run's budget cut for a task (``--cut``) is listed as
``cut``.  Every default (directories, targets, steps, cut) is the recipe's
(experiments/recipe.py), with the environment's overrides.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from experiments.recipe import Recipe, cut_methods, cut_spec, targets_spec
from experiments.records_io import Records
from o2o_core.data.splits import EVAL_SPLITS, TRAIN_SPLIT
from o2o_core.methods import METHODS
from o2o_core.tasks import TASK_NAMES, get_task
from o2o_core.training.convergence import (
    ConvergenceRule,
    next_target,
    schedule_horizon,
    validation_series,
)

#: The split roles of a results run, in the order it generates them.
SPLIT_ROLES = (("validation", "train_cat_test_shape"),
               *(("evaluation", s) for s in EVAL_SPLITS),
               ("training", TRAIN_SPLIT))


def task_targets(spec: str) -> dict[str, int]:
    """``"N"``, ``"task=N,..."`` or ``"N,task=M,..."`` -> {task: positives} for every task
    (a bare N is the default of the tasks not named); ValueError on a bad entry."""
    default, named = None, {}
    for entry in (e.strip() for e in str(spec).split(",") if e.strip()):
        name, sep, value = entry.rpartition("=")
        try:
            number = int(value)
        except ValueError:
            raise ValueError(f"bad positives target {entry!r} (N or task=N)") from None
        if number < 1:
            raise ValueError(f"positives target {entry!r} must be >= 1")
        if sep:
            named[get_task(name.strip()).name] = number
        else:
            default = number
    missing = [t for t in TASK_NAMES if t not in named and default is None]
    if missing:
        raise ValueError(f"positives target {spec!r} names no value for {', '.join(missing)}")
    return {t: named.get(t, default) for t in TASK_NAMES}


def describe_targets(targets: dict[str, int]) -> str:
    """``"20000"`` when every task has that target, else the most common one with the
    exceptions: ``"20000 (pushing: 10000)"``."""
    values = [targets[t] for t in TASK_NAMES]
    common = max(values, key=values.count)
    others = [f"{t}: {targets[t]}" for t in TASK_NAMES if targets[t] != common]
    return f"{common}" + (f" ({', '.join(others)})" if others else "")


def add_run_arguments(parser, recipe: Recipe | None = None) -> None:
    """The run's targets and convergence-rule flags (``run_status`` and ``results_page``),
    their defaults the recipe's (experiments/recipe.yaml with the environment's overrides)."""
    recipe = recipe or Recipe.load()
    train, evaluation = targets_spec(recipe.targets("training")), targets_spec(recipe.targets("evaluation"))
    cut = cut_spec(recipe.cut)
    parser.add_argument("--train-positives", default=train, metavar="N[,TASK=N...]",
                        help=f"the run's training split targets (default, the recipe's: {train})")
    parser.add_argument("--eval-positives", default=evaluation, metavar="N[,TASK=N...]",
                        help=f"the run's evaluation split targets (default, the recipe's: {evaluation})")
    parser.add_argument("--min-steps", type=int, default=recipe.min_steps)
    parser.add_argument("--max-steps", type=int, default=recipe.max_steps)
    parser.add_argument("--cut", default=cut, metavar="TASK=M+M[,...]",
                        help=f"methods the run's budget cut, per task ('' for none; default, the recipe's: {cut!r})")


def run_arguments(args) -> tuple[dict[str, int], dict[str, int], ConvergenceRule, dict[str, tuple[str, ...]]]:
    """(training targets, evaluation targets, convergence rule, cut methods) from
    :func:`add_run_arguments`' flags; ValueError on a bad target or cut."""
    return (task_targets(args.train_positives), task_targets(args.eval_positives),
            ConvergenceRule(min_steps=args.min_steps, max_steps=args.max_steps), cut_methods(args.cut))


#: Logged rows (the last ones) whose training wall time gives a run's seconds per step.
RECENT_ROWS = 10


def _split_hours_left(manifest: dict, target: int | None) -> tuple[float | None, float | None]:
    """(trials/s of the split's latest generation run, hours left at that rate); None where
    unknown or nothing is left.

    The split grows to the trials its positive rate so far needs for ``target`` positives;
    while ``o2o datagen`` still writes to it, at least to the end of the wave it is
    generating (a wave runs whole, past the target); never past the run's trial cap.  The
    wave's end and the cap are in the latest run's entry (``wave_trials``, ``max_trials``;
    manifests written before they were recorded have neither).
    """
    runs = manifest.get("runs") or []
    last = runs[-1] if runs else {}
    rate = float(last.get("trials_per_s") or 0.0)
    trials, positives = int(manifest["trials"]), int(manifest["positives"])
    goal = trials
    if target is not None and positives < target:
        if positives == 0:
            return (rate or None), None          # no positive rate yet: no estimate
        goal = target * trials / positives
    if not manifest.get("complete", True) and last.get("wave_trials"):
        goal = max(goal, int(last["wave_trials"]))
    if last.get("max_trials"):
        goal = min(goal, int(last["max_trials"]))
    if goal <= trials or rate <= 0.0:
        return (rate or None), None
    return rate, (goal - trials) / rate / 3600.0


def split_status(records: Records, task: str, train_positives: int, eval_positives: int,
                 val_positives: int | None = None) -> list[dict]:
    """One dict per split role of ``task``: use, split, trials, positives (None: not started),
    the positives it is generated to (``val_positives`` for the validation split; None: no
    target, as for the recorded validation splits of 1200 trials),
    ``complete`` (False while ``o2o datagen`` still writes to it), ``trials_per_s`` and
    ``hours_left`` (module docstring; None where unknown or done)."""
    found = {(use, split): manifest for use, split, manifest in records.splits(task)}
    targets = {"training": train_positives, "evaluation": eval_positives, "validation": val_positives}
    out = []
    for use, split in SPLIT_ROLES:
        manifest = found.get((use, split))
        rate, hours = (None, None) if manifest is None else _split_hours_left(manifest, targets[use])
        out.append({"use": use, "split": split, "target_positives": targets[use],
                    "trials": None if manifest is None else int(manifest["trials"]),
                    "positives": None if manifest is None else int(manifest["positives"]),
                    "complete": None if manifest is None else bool(manifest.get("complete", True)),
                    "trials_per_s": rate, "hours_left": hours})
    return out


def seconds_per_step(rows: list[dict], recent: int = RECENT_ROWS) -> float | None:
    """Training seconds per step over the last ``recent`` logged rows of a log.csv (``wall_s``
    against ``step``); None with fewer than two rows."""
    rows = [r for r in rows if math.isfinite(r.get("wall_s", math.nan))][-recent:]
    if len(rows) < 2 or rows[-1]["step"] <= rows[0]["step"]:
        return None
    return (rows[-1]["wall_s"] - rows[0]["wall_s"]) / (rows[-1]["step"] - rows[0]["step"])


def run_status(records: Records, task: str, rule: ConvergenceRule, cut=()) -> list[dict]:
    """One dict per method: last validated step, its validation AP and its verdict (all
    None while the run has no validation AP yet), its last logged step, its recent
    ``seconds_per_step`` and the ``hours_left`` to the step it trains to next (None when
    the verdict is final or the rate unknown).

    ``ours``' verdict is the convergence rule's (``converged``, ``max-steps`` or the step it
    trains to next); every other method trains to the step ours stopped at: ``done`` once
    there, that step while below it, ``"after ours"`` while ours is still training; a method
    in ``cut`` (the budget's cut for this task) is ``"cut"``, with or without a log."""
    out = []
    ours_stop = None
    for method in METHODS:                         # ours first: the others' target is its stop
        log = records.run_dir(task, method) / "log.csv"
        row = {"method": method, "step": None, "val_ap": None, "verdict": None,
               "logged_step": None, "seconds_per_step": None, "hours_left": None}
        try:
            steps, aps, ses = validation_series(log)
        except (FileNotFoundError, ValueError):
            out.append({**row, "verdict": "cut"} if method in cut else row)
            continue
        verdict = next_target(steps, aps, rule, ses=ses, horizon=schedule_horizon(log))   # a cosine run: its budget
        if method == "ours":
            ours_stop = int(steps[-1]) if isinstance(verdict, str) else None
        elif method in cut:
            verdict = "cut"
        else:
            verdict = "after ours" if ours_stop is None else ("done" if steps[-1] >= ours_stop else ours_stop)
        rows = records.log(task, method)
        rate = seconds_per_step(rows)
        logged = int(rows[-1]["step"]) if rows else int(steps[-1])
        row.update(step=int(steps[-1]), val_ap=float(aps[-1]), verdict=verdict, logged_step=logged,
                   seconds_per_step=rate)
        if isinstance(verdict, int) and rate is not None:
            row["hours_left"] = max(0, verdict - logged) * rate / 3600.0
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
        reached = s["target_positives"] is not None and s["positives"] >= s["target_positives"]
        pace = (f", {s['trials_per_s']:.1f} trials/s, ~{s['hours_left']:.1f} h left"
                if s["hours_left"] is not None else "")
        if reached and s["complete"]:
            state = "  done"
        elif reached:
            state = "  target reached, the rest of its wave" + pace
        elif s["complete"] and s["target_positives"] is not None:
            state = "  done, short of its target: stopped by its trial cap"
        else:
            state = pace
        lines.append(f"{name} {s['trials']:>7} trials, {s['positives']:>6}{goal} positives ({rate:.1%})" + state)
    for r in runs:
        name = f"  train      {r['method']:<21}"
        if r["step"] is None:
            lines.append(f"{name} {'cut by the budget' if r['verdict'] == 'cut' else 'not started'}")
            continue
        verdict = r["verdict"] if isinstance(r["verdict"], str) else f"next: step {r['verdict']}"
        pace = (f" (at step {r['logged_step']}, {r['seconds_per_step']:.2f} s/step, ~{r['hours_left']:.1f} h)"
                if r["hours_left"] is not None else "")
        lines.append(f"{name} step {r['step']:>6}, val AP {100 * r['val_ap']:.1f}, {verdict}{pace}")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.run_status",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("tasks", nargs="+", metavar="TASK")
    recipe = Recipe.load()
    p.add_argument("--data", default=str(recipe.data), help=f"training and validation splits (default {recipe.data})")
    p.add_argument("--eval-data", default=str(recipe.eval_data), help=f"evaluation splits (default {recipe.eval_data})")
    p.add_argument("--runs", default=str(recipe.runs), help=f"run directories <task>-<method> (default {recipe.runs})")
    add_run_arguments(p, recipe)
    validation = targets_spec(recipe.targets("validation"))
    p.add_argument("--val-positives", default=validation, metavar="N[,TASK=N...]",
                   help=f"the run's validation split targets (default, the recipe's: {validation})")
    args = p.parse_args(argv)
    try:
        tasks = [get_task(t).name for t in args.tasks]
        train, evaluation, rule, cut = run_arguments(args)
        validation = task_targets(args.val_positives)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    records = Records(Path(args.data), Path(args.eval_data), Path(args.runs), Path(args.runs) / "eval")
    for task in tasks:
        print(render(task, split_status(records, task, train[task], evaluation[task], validation[task]),
                     run_status(records, task, rule, cut[task])))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
