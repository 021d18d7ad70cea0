"""The training recipe's A/B on the run's own data: each arm against the reference arm, same
data, same steps, same seeds, judged by a paired bootstrap on held-out shapes.

    python -m experiments.recipe_ab train   TASK [--arms A,B] [--seeds 0,1]   # resumable
    python -m experiments.recipe_ab eval    TASK                              # o2o eval, reused
    python -m experiments.recipe_ab compare TASK [--out DIR]                  # the table + JSON
    python -m experiments.recipe_ab status  TASK

The arms, their ``o2o train`` flags, the step budget and the seeds are the ``recipe_ab``
section of experiments/recipe.yaml (read through :class:`experiments.recipe.Recipe`).  Its
``bn_arms`` are made by ``train`` without training, once their source arm's run finished:
that run's final checkpoint with its BatchNorm statistics recomputed, which is exactly the
run trained with ``--bn-recompute N``; ``compare`` also sets each against its source.
Every arm trains ``ours`` on ``DATA/TASK/train_cat_train_shape`` (validation on
``DATA/TASK/train_cat_test_shape``, whole) for the section's fixed step budget, into
``RUNS/recipe-ab/TASK-ARM-sSEED``; a rerun resumes each run from its last checkpoint and
skips finished ones.

Judging uses the held-out shapes of the evaluation data only (``EVAL_DATA/TASK/
train_cat_test_shape``, seeded independently of validation); the held-out categories
(test_cat) are kept for the final table and never read here: ``eval`` hands ``o2o eval`` a
view of EVAL_DATA that holds that one split.  ``compare`` pairs each arm's per-trial scores
with the reference arm's of the same seed on the same trials and reports the AP and ROC-AUC
margins with 95 % paired-bootstrap intervals (o2o_core.evaluation.bootstrap), per seed and
pooled over seeds (scores of one arm's seeds averaged per trial, a seed ensemble: the
question "does the arm help on these data" with the seed noise of both arms reduced).

An arm is *adopted* when its pooled AP margin's interval excludes 0 above it; an arm whose
margin is under ``second_seed_below`` AP points with one seed on record is marked
``needs a second seed`` whatever its interval (a margin that small is within what a seed
changes, and one seed's interval holds only the trials' noise).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from experiments.recipe import Recipe

SPLIT = "train_cat_test_shape"       # the held-out shapes: the only split this module reads


def run_dir(recipe: Recipe, task: str, arm: str, seed: int) -> Path:
    """Where the run of one arm and seed lives."""
    return recipe.runs / "recipe-ab" / f"{task}-{arm}-s{seed}"


def last_step(run: Path) -> int:
    """The last step a run's checkpoint.json records (0 before the first checkpoint)."""
    meta = run / "checkpoint.json"
    if not meta.is_file():
        return 0
    return int((json.loads(meta.read_text()).get("extra") or {}).get("step", 0))


def train_command(recipe: Recipe, task: str, arm: str, seed: int) -> list[str]:
    """The ``o2o train`` command line of one arm and seed (with --resume once it has a state)."""
    ab = recipe.recipe_ab
    run = run_dir(recipe, task, arm, seed)
    cmd = [sys.executable, "-m", "o2o_core.cli", "train", "--task", task, "--method", "ours",
           "--data", str(recipe.data), "--out", str(run), "--steps", str(ab["steps"]),
           "--seed", str(seed), "--threads", "1", "--queries", str(recipe.queries),
           "--checkpoint-every", str(ab["every"]), "--val-every", str(ab["every"]),
           "--log-every", str(recipe.log_every), "--no-progress", "--no-tensorboard",
           *[str(flag) for flag in ab["arms"][arm]]]
    if (run / "train_state.pt").is_file():
        cmd.append("--resume")
    return cmd


def runs_wanted(recipe: Recipe, arms=None, seeds=None) -> list[tuple[str, int]]:
    """(arm, seed) pairs, reference arm first, in the section's order (trained arms, then
    the ``bn_arms`` made from them)."""
    ab = recipe.recipe_ab
    every = [*ab["arms"], *ab.get("bn_arms", {})]
    arms = list(arms or every)
    unknown = [a for a in arms if a not in every]
    if unknown:
        raise SystemExit(f"unknown arm(s) {', '.join(unknown)}; the recipe has {', '.join(every)}")
    seeds = [int(s) for s in (seeds or ab["seeds"])]
    return [(arm, seed) for seed in seeds for arm in arms]


def runs_on_record(recipe: Recipe, task: str) -> list[tuple[str, int]]:
    """:func:`runs_wanted` plus every further seed of an arm that has a run directory (a
    second seed trained with ``train --seeds``), seeds in order."""
    every = [a for a, _ in runs_wanted(recipe, seeds=[0])]
    seeds = {int(s) for s in recipe.recipe_ab["seeds"]}
    root = recipe.runs / "recipe-ab"
    for arm in every:
        prefix = f"{task}-{arm}-s"
        for path in (root.glob(f"{prefix}*") if root.is_dir() else ()):
            if path.name[len(prefix):].isdigit():
                seeds.add(int(path.name[len(prefix):]))
    return [(arm, seed) for seed in sorted(seeds) for arm in every]


def arm_flags(recipe: Recipe, arm: str) -> list[str]:
    """The ``o2o train`` flags an arm stands for (a bn arm: its source's plus --bn-recompute N)."""
    ab = recipe.recipe_ab
    if arm in ab["arms"]:
        return list(ab["arms"][arm])
    spec = ab["bn_arms"][arm]
    return [*ab["arms"][spec["from"]], "--bn-recompute", str(spec["batches"])]


def derive_bn_arm(recipe: Recipe, task: str, arm: str, seed: int) -> bool:
    """Make a bn arm's run from its source's finished run (the final checkpoint, BatchNorm
    recomputed: :func:`o2o_core.training.trainer.recompute_checkpoint_batchnorm`); False
    while the source is unfinished, True once the run exists."""
    steps = int(recipe.recipe_ab["steps"])
    spec = recipe.recipe_ab["bn_arms"][arm]
    target, source = run_dir(recipe, task, arm, seed), run_dir(recipe, task, spec["from"], seed)
    if last_step(target) >= steps:
        return True
    if last_step(source) < steps:
        return False
    from o2o_core.data import TrialDataset
    from o2o_core.data.splits import TRAIN_SPLIT, split_path
    from o2o_core.training.trainer import recompute_checkpoint_batchnorm

    print(f"[{time.strftime('%H:%M:%S', time.gmtime())}] {target.name}: {source.name}'s checkpoint, BatchNorm "
          f"recomputed over {spec['batches']} batches", flush=True)
    train_data = TrialDataset(split_path(recipe.data, task, TRAIN_SPLIT))
    recompute_checkpoint_batchnorm(source / "checkpoint", train_data, spec["batches"], target / "checkpoint")
    return True


def train(recipe: Recipe, task: str, arms=None, seeds=None, parallel: int | None = None) -> int:
    """Train every unfinished (arm, seed) run, ``parallel`` at a time (default the recipe's),
    each with one torch thread, then make the bn arms whose source finished; logs in
    RUNS/recipe-ab/logs/.  Returns the failures."""
    steps = int(recipe.recipe_ab["steps"])
    wanted = runs_wanted(recipe, arms, seeds)
    derived = [(a, s) for a, s in wanted if a not in recipe.recipe_ab["arms"]]
    todo = [(a, s) for a, s in wanted
            if (a, s) not in derived and last_step(run_dir(recipe, task, a, s)) < steps]
    logs = recipe.runs / "recipe-ab" / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    parallel = parallel or recipe.parallel
    running, failures = [], 0
    for arm, seed in todo:
        while len(running) >= parallel:
            failures += _reap(running)
            time.sleep(5)
        run = run_dir(recipe, task, arm, seed)
        log = (logs / f"{task}-{arm}-s{seed}.log").open("a")
        print(f"[{time.strftime('%H:%M:%S', time.gmtime())}] train {run.name} from step {last_step(run)} to {steps}",
              flush=True)
        running.append((run.name, subprocess.Popen(train_command(recipe, task, arm, seed), stdout=log,
                                                   stderr=subprocess.STDOUT)))
    while running:
        failures += _reap(running)
        time.sleep(5)
    for arm, seed in derived:
        if not derive_bn_arm(recipe, task, arm, seed):
            print(f"{task}-{arm}-s{seed}: its source run is not finished", file=sys.stderr)
    return failures


def _reap(running: list) -> int:
    """Drop finished processes from ``running``; the number that failed."""
    failed = 0
    for item in list(running):
        name, proc = item
        if proc.poll() is not None:
            running.remove(item)
            if proc.returncode:
                failed += 1
                print(f"{name}: o2o train exited {proc.returncode} (see its log)", file=sys.stderr)
    return failed


def eval_view(recipe: Recipe, task: str) -> Path:
    """A directory that holds EVAL_DATA's held-out-shape split of ``task`` alone (a symlink)."""
    source = recipe.eval_data / task / SPLIT
    if not (source / "manifest.json").is_file():
        raise SystemExit(f"no held-out-shape evaluation split at {source}: generate it first "
                         f"(experiments/pipeline.sh data-eval {task})")
    view = recipe.runs / "recipe-ab" / "eval-view" / task
    view.mkdir(parents=True, exist_ok=True)
    link = view / SPLIT
    if not link.exists():
        link.symlink_to(source.resolve(), target_is_directory=True)
    return view.parent


def report_path(recipe: Recipe, task: str) -> Path:
    return recipe.runs / "recipe-ab" / f"eval-{task}.json"


def evaluate(recipe: Recipe, task: str) -> Path:
    """``o2o eval`` of every finished run on the held-out shapes, further seeds included
    (:func:`runs_on_record`; runs already in the report with the same weights are reused,
    not scored again)."""
    steps = int(recipe.recipe_ab["steps"])
    runs = [run_dir(recipe, task, a, s) for a, s in runs_on_record(recipe, task)]
    done = [r for r in runs if last_step(r) >= steps]
    if not done:
        raise SystemExit(f"no finished run of {task} under {recipe.runs / 'recipe-ab'} (train first)")
    out = report_path(recipe, task)
    cmd = [sys.executable, "-m", "o2o_core.cli", "eval", "--task", task, "--data", str(eval_view(recipe, task)),
           "--train-data", str(recipe.data), "--runs", *map(str, done), "--out", str(out),
           "--threads", str(recipe.eval_threads), "--no-progress"]
    if out.is_file():
        cmd += ["--reuse", str(out)]
    subprocess.run(cmd, check=True)
    return out


def arm_of(recipe: Recipe, task: str, run_path: str) -> tuple[str, int] | None:
    """(arm, seed) of a report entry's run path, or None for a run of no arm."""
    name = Path(run_path).name
    for arm, seed in runs_on_record(recipe, task):
        if name == run_dir(recipe, task, arm, seed).name:
            return arm, seed
    return None


def compare(recipe: Recipe, report: dict) -> dict:
    """Each arm against the reference arm on the held-out shapes: AP and ROC-AUC of each run,
    the paired margins per seed and pooled over the seeds both arms have."""
    from o2o_core.evaluation.bootstrap import bootstrap_difference
    from o2o_core.evaluation.metrics import average_precision, roc_auc

    ab = recipe.recipe_ab
    task, reference = report["task"], ab["reference"]
    scores: dict[str, dict[int, dict[int, float]]] = {}
    labels: dict[int, int] = {}
    for entry in report["runs"]:
        key = arm_of(recipe, task, entry["run"])
        trials = entry.get("per_trial", {}).get(SPLIT)
        if key is None or not trials:
            continue
        arm, seed = key
        scores.setdefault(arm, {})[seed] = dict(zip(trials["trial"], trials["score"]))
        labels.update(zip(trials["trial"], trials["label"]))
    if reference not in scores:
        raise SystemExit(f"the report has no run of the reference arm {reference!r}")

    def metrics(trials, arm_scores) -> dict:
        y = np.asarray([labels[t] for t in trials])
        s = np.asarray([arm_scores[t] for t in trials])
        return {"ap": 100 * average_precision(s, y), "auc": 100 * roc_auc(s, y)}

    def margin(trials, a, b) -> dict:
        y = np.asarray([labels[t] for t in trials])
        sa = np.asarray([a[t] for t in trials], dtype=np.float64)
        sb = np.asarray([b[t] for t in trials], dtype=np.float64)
        out = {}
        for metric in ("ap", "auc"):
            lo, hi = bootstrap_difference(sa, sb, y, metric)
            point = metrics(trials, a)[metric] - metrics(trials, b)[metric]
            out[metric] = {"margin": point, "interval": [lo, hi]}
        return out

    arms = {}
    for arm, by_seed in scores.items():
        entry = {"flags": arm_flags(recipe, arm), "seeds": {}}
        for seed, s in sorted(by_seed.items()):
            trials = sorted(s)
            entry["seeds"][str(seed)] = {"trials": len(trials), **metrics(trials, s)}
            ref = scores[reference].get(seed)
            if arm != reference and ref is not None:
                common = sorted(set(s) & set(ref))
                entry["seeds"][str(seed)]["vs_reference"] = margin(common, s, ref)
        shared = sorted(set(by_seed) & set(scores[reference]))
        if arm != reference and shared:
            pooled_a = _seed_mean([by_seed[k] for k in shared])
            pooled_b = _seed_mean([scores[reference][k] for k in shared])
            common = sorted(set(pooled_a) & set(pooled_b))
            pooled = margin(common, pooled_a, pooled_b)
            lo = pooled["ap"]["interval"][0]
            small = abs(pooled["ap"]["margin"]) < float(ab["second_seed_below"])
            entry["pooled"] = {"seeds": shared, **pooled,
                               "verdict": ("needs a second seed" if small and len(shared) < 2 else
                                           "adopt" if lo > 0 else "no gain shown")}
        source = ab.get("bn_arms", {}).get(arm, {}).get("from")
        if source in scores:                            # a bn arm: also against the run it came from
            both = sorted(set(by_seed) & set(scores[source]))
            if both:
                pooled_a = _seed_mean([by_seed[k] for k in both])
                pooled_b = _seed_mean([scores[source][k] for k in both])
                entry["vs_source"] = {"source": source, "seeds": both,
                                      **margin(sorted(set(pooled_a) & set(pooled_b)), pooled_a, pooled_b)}
        arms[arm] = entry
    return {"task": task, "split": SPLIT, "reference": reference, "steps": int(ab["steps"]),
            "positives": int(sum(labels.values())), "trials": len(labels), "arms": arms}


def _seed_mean(per_seed: list[dict[int, float]]) -> dict[int, float]:
    """Per trial, the mean score over seeds (trials every seed scored)."""
    common = set.intersection(*(set(s) for s in per_seed))
    return {t: float(np.mean([s[t] for s in per_seed])) for t in common}


def markdown(result: dict) -> str:
    """The comparison as a Markdown table: AP and AUC per arm, margins vs the reference."""
    lines = [f"{result['task']}, held-out shapes ({result['trials']} trials, {result['positives']} positive), "
             f"{result['steps']} steps; margins vs `{result['reference']}`, 95 % paired-bootstrap intervals",
             "", "| arm | seeds | AP | AUC | AP margin | AUC margin | verdict |", "|---|---|---|---|---|---|---|"]
    for arm, entry in result["arms"].items():
        seeds = entry["seeds"]
        ap = " / ".join(f"{v['ap']:.1f}" for v in seeds.values())
        auc = " / ".join(f"{v['auc']:.1f}" for v in seeds.values())
        pooled = entry.get("pooled")
        if pooled is None:
            lines.append(f"| {arm} | {','.join(seeds)} | {ap} | {auc} | reference | | |")
            continue
        lines.append(f"| {arm} | {','.join(seeds)} | {ap} | {auc} | {_margin_cell(pooled['ap'])} | "
                     f"{_margin_cell(pooled['auc'])} | {pooled['verdict']} |")
    notes = [f"`{arm}` against `{e['vs_source']['source']}` (the run it was made from, BatchNorm recomputed): "
             f"AP {_margin_cell(e['vs_source']['ap'])}, AUC {_margin_cell(e['vs_source']['auc'])}"
             for arm, e in result["arms"].items() if "vs_source" in e]
    return "\n".join(lines + ([""] + notes if notes else [])) + "\n"


def _margin_cell(m: dict) -> str:
    lo, hi = m["interval"]
    return f"{m['margin']:+.1f} [{lo:+.1f}, {hi:+.1f}]"


def status(recipe: Recipe, task: str) -> str:
    steps = int(recipe.recipe_ab["steps"])
    rows = [f"recipe A/B of {task}: {steps} steps per run, runs under {recipe.runs / 'recipe-ab'}"]
    for arm, seed in runs_on_record(recipe, task):
        rows.append(f"  {arm:<12} seed {seed}: step {last_step(run_dir(recipe, task, arm, seed))}/{steps}")
    out = report_path(recipe, task)
    rows.append(f"  report: {out if out.is_file() else 'none yet'}")
    return "\n".join(rows)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.recipe_ab", description=__doc__.split("\n\n")[0])
    p.add_argument("stage", choices=("train", "eval", "compare", "status"))
    p.add_argument("task")
    p.add_argument("--arms", help="comma-separated arms (default: every arm of the recipe)")
    p.add_argument("--seeds", help="comma-separated seeds (default: the recipe's)")
    p.add_argument("--parallel", type=int, default=None, help="trainings at a time (default: the recipe's)")
    p.add_argument("--out", type=Path, default=Path(__file__).with_name("records") / "recipe_ab",
                   help="where compare writes TASK.json and TASK.md")
    args = p.parse_args(argv)
    recipe = Recipe.load()
    if args.stage == "status":
        print(status(recipe, args.task))
        return 0
    if args.stage == "train":
        return 1 if train(recipe, args.task, args.arms and args.arms.split(","),
                          args.seeds and args.seeds.split(","), args.parallel) else 0
    if args.stage == "eval":
        print(evaluate(recipe, args.task))
        return 0
    from o2o_core.evaluation.report import read_report

    result = compare(recipe, read_report(report_path(recipe, args.task)))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{args.task}.json").write_text(json.dumps(result, indent=1) + "\n")
    (args.out / f"{args.task}.md").write_text(markdown(result))
    print(markdown(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
