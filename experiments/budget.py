"""The results run's machine-hours, estimated before it starts, from rates on record.

    python -m experiments.budget [--rates experiments/records] [--steps N] [--budget-hours 40] [--json OUT]

What the run still has to do, from the recipe (experiments/recipe.yaml) and what already
lies in its DATA and EVAL_DATA directories, priced at rates measured by an earlier run
(the records directory, default experiments/records):

- **data generation**, per task and split: the positives still missing (the recipe's target
  less the positives already in the split's manifest), divided by the rate at which that
  split kind produced positives in the records (its manifest's positives per trial times
  its trials per wall-second over every generation run, at that run's worker count), and
  never beyond the split's trial cap (``max_trials``);
- **training**: ours and every method the recipe trains for the task (less the budget's
  cut), ``--steps`` steps each (default: the recipe's ``min_steps``, the fixed budget of the
  cosine schedule), at each method's CPU-seconds per step in the records (``wall_s`` of
  its log's last row x its torch threads / step), ``parallel`` runs at a time on as many
  cores;
- **evaluation**: every trained method scores both evaluation splits once, at
  ``--eval-trials-per-s`` trials per second.

Data generation and training are assumed not to overlap (each takes the whole machine).
A split without a record to price it is reported as such, never guessed.  The rates are
the recorded run's machine's, under that run's load: name the CPU when quoting the total.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from experiments.recipe import Recipe
from experiments.records_io import Records
from o2o_core.data.manifest import read_manifest
from o2o_core.data.schema import split_dir
from o2o_core.data.splits import EVAL_SPLITS, TRAIN_SPLIT

#: (split use, split name, where the split lives: "data" or "eval_data").
SPLITS: tuple[tuple[str, str, str], ...] = (
    ("training", TRAIN_SPLIT, "data"),
    ("validation", EVAL_SPLITS[0], "data"),
    *(("evaluation", s, "eval_data") for s in EVAL_SPLITS),
)
#: Trials per second of ``o2o eval`` scoring (``small`` preset, trials grouped by scan, two
#: threads: 167 trials/s for ours in ``o2o bench-eval``, docs/PERFORMANCE.md), rounded down.
EVAL_TRIALS_PER_S = 100.0


@dataclass
class SplitCost:
    task: str
    use: str
    split: str
    target_positives: int
    have_positives: int
    positives_per_s: float | None      # None: no record prices this split
    hours: float | None


@dataclass
class TrainCost:
    task: str
    method: str
    steps: int
    cpu_s_per_step: float | None
    cpu_hours: float | None


def _manifest(root: Path, task: str, split: str) -> dict | None:
    return read_manifest(split_dir(root, task, split), missing_ok=True)


def positives_per_second(manifest: dict) -> float | None:
    """Positives a split's generation produced per wall-second, over all of its runs."""
    runs = [r for r in manifest.get("runs", []) if r.get("trials") and r.get("wall_s")]
    trials, wall = sum(r["trials"] for r in runs), sum(r["wall_s"] for r in runs)
    if not trials or not wall or not manifest.get("trials"):
        return None
    return manifest["positives"] / manifest["trials"] * trials / wall


def split_costs(recipe: Recipe, rates: Records) -> list[SplitCost]:
    out = []
    for task in recipe.tasks:
        for use, split, where in SPLITS:
            size = recipe.split_size(use, task)
            have = _manifest(getattr(recipe, where), task, split)
            have_pos = int(have["positives"]) if have else 0
            have_trials = int(have["trials"]) if have else 0
            root = rates.data if where == "data" else rates.eval_data
            record = _manifest(root, task, split) if root is not None else None
            rate = positives_per_second(record) if record else None
            missing = max(0, size.target_positives - have_pos)
            if missing == 0:
                hours = 0.0
            elif rate is None:
                hours = None
            else:
                trials_per_pos = record["trials"] / max(1, record["positives"])
                trials_left = min(missing * trials_per_pos, max(0, size.max_trials - have_trials))
                hours = trials_left / trials_per_pos / rate / 3600.0
            out.append(SplitCost(task, use, split, size.target_positives, have_pos, rate, hours))
    return out


def train_costs(recipe: Recipe, rates: Records, steps: int) -> list[TrainCost]:
    out = []
    for task in recipe.tasks:
        for method in ("ours", *recipe.methods_trained(task)):
            rows = rates.log(task, method)
            threads = rates.threads(task, method) or 1
            last = next((r for r in reversed(rows) if not math.isnan(r["wall_s"]) and r["step"] > 0), None)
            per_step = None if last is None else last["wall_s"] * threads / last["step"]
            out.append(TrainCost(task, method, steps, per_step, None if per_step is None else per_step * steps / 3600))
    return out


def estimate(recipe: Recipe, rates: Records, steps: int, eval_trials_per_s: float = EVAL_TRIALS_PER_S) -> dict:
    """Every cost and the totals (hours of the whole machine); ``unpriced`` lists what no
    record prices."""
    splits = split_costs(recipe, rates)
    trains = train_costs(recipe, rates, steps)
    eval_trials = 0
    for task in recipe.tasks:
        runs = 1 + len(recipe.methods_trained(task))
        for _use, split, where in SPLITS[2:]:
            have = _manifest(getattr(recipe, where), task, split) or _manifest(rates.eval_data, task, split) or {}
            eval_trials += runs * int(have.get("trials", 0))
    unpriced = [f"{c.task} {c.split} ({c.use})" for c in splits if c.hours is None]
    unpriced += [f"{c.task} {c.method} (training)" for c in trains if c.cpu_hours is None]
    datagen_h = sum(c.hours or 0.0 for c in splits)
    train_h = sum(c.cpu_hours or 0.0 for c in trains) / max(1, recipe.parallel * recipe.threads)
    eval_h = eval_trials / eval_trials_per_s / 3600.0
    return {"steps": steps, "splits": [asdict(c) for c in splits], "training": [asdict(c) for c in trains],
            "hours": {"datagen": datagen_h, "training": train_h, "evaluation": eval_h,
                      "total": datagen_h + train_h + eval_h},
            "eval_trials": eval_trials, "unpriced": unpriced}


def render(result: dict, budget_hours: float) -> str:
    lines = ["data generation still to do (hours of the machine):"]
    for c in result["splits"]:
        if c["hours"] == 0.0:
            continue
        rate = "no record" if c["positives_per_s"] is None else f"{3600 * c['positives_per_s']:.0f} positives/h"
        hours = "?" if c["hours"] is None else f"{c['hours']:.1f} h"
        lines.append(f"  {c['task']:<9} {c['split']:<22} {c['have_positives']:>6} of {c['target_positives']:>6} "
                     f"positives, {rate}: {hours}")
    lines.append(f"training, {result['steps']} steps a run (CPU-hours, then on the machine):")
    for c in result["training"]:
        cost = "no record" if c["cpu_hours"] is None else f"{c['cpu_s_per_step']:.2f} CPU-s/step: {c['cpu_hours']:.1f} CPU-h"
        lines.append(f"  {c['task']:<9} {c['method']:<10} {cost}")
    h = result["hours"]
    lines.append(f"total: data {h['datagen']:.1f} h + training {h['training']:.1f} h + evaluation "
                 f"{h['evaluation']:.1f} h ({result['eval_trials']} trials) = {h['total']:.1f} h "
                 f"against a budget of {budget_hours:.0f} h: {'fits' if h['total'] <= budget_hours else 'does not fit'}")
    if result["unpriced"]:
        lines.append("not priced (no record of its rate): " + ", ".join(result["unpriced"]))
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.budget", description=__doc__.split("\n\n")[0])
    p.add_argument("--rates", default="experiments/records", help="records of the run whose rates price this one")
    p.add_argument("--steps", type=int, default=None, help="training steps a run (default: the recipe's min_steps)")
    p.add_argument("--budget-hours", type=float, default=40.0, help="machine-hours available (default 40)")
    p.add_argument("--eval-trials-per-s", type=float, default=EVAL_TRIALS_PER_S)
    p.add_argument("--json", default=None, help="also write every number here")
    args = p.parse_args(argv)
    recipe = Recipe.load()
    result = estimate(recipe, Records.at(args.rates), args.steps or recipe.min_steps, args.eval_trials_per_s)
    print(render(result, args.budget_hours))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
