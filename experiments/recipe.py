"""The results run's recipe (experiments/recipe.yaml): its one reader.

    from experiments.recipe import Recipe
    recipe = Recipe.load()                       # the file, with the environment's overrides
    recipe.positives["training"]["pushing"]      # 10000
    recipe.split_size("training", "pushing")     # SplitSize(trials=117700, target_positives=10000, max_trials=823900)

    python -m experiments.recipe shell           # bash assignments, eval'd by experiments/pipeline.sh
    python -m experiments.recipe show            # the effective recipe as JSON

Every per-task number of the run lives in the YAML file once; this module applies the
environment overrides that experiments/pipeline.sh documents (``TRAIN_POSITIVES``,
``EVAL_POSITIVES``, ``VAL_POSITIVES``, ``CAP_FACTOR``, each also as ``NAME_<TASK>``;
``MIN_STEPS``, ``MAX_STEPS``, ``EVERY``, ``GROUPS_Q``, ``THREADS``, ``PARALLEL``,
``WORKERS``, ``METHODS_OTHER``, ``METHODS_CUT`` (set but empty: nothing cut); ``DATA``,
``EVAL_DATA``, ``RUNS``, ``O2O_CACHE``) and derives what the stages pass: each split's
``--trials``/``--target-positives``/``--max-trials`` (:meth:`Recipe.split_size`), the
``task=N,...`` targets run_status and results_page take, the methods cut per task.

Split uses: ``training`` (train_cat_train_shape in DATA), ``validation``
(train_cat_test_shape in DATA), ``evaluation`` (train_cat_test_shape and test_cat in
EVAL_DATA).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from o2o_core.methods import METHODS
from o2o_core.tasks import TASK_NAMES, get_task

RECIPE_FILE = Path(__file__).with_name("recipe.yaml")
#: The split uses of a run, and the env prefix of their positives.
USES: dict[str, str] = {"training": "TRAIN_POSITIVES", "evaluation": "EVAL_POSITIVES",
                        "validation": "VAL_POSITIVES"}


@dataclass(frozen=True)
class SplitSize:
    """What ``o2o datagen`` gets for one split: its first wave of trials, the positives it
    stops at, and the trial cap it stops at when short of them."""

    trials: int
    target_positives: int
    max_trials: int

    def flags(self) -> list[str]:
        return ["--trials", str(self.trials), "--target-positives", str(self.target_positives),
                "--max-trials", str(self.max_trials)]


def _per_task(table: dict, what: str) -> dict[str, float]:
    """``{default: x, task: y}`` (either part optional) -> a value for every task."""
    unknown = [k for k in table if k != "default" and k not in TASK_NAMES]
    if unknown:
        raise ValueError(f"recipe {what}: unknown task(s) {', '.join(unknown)}")
    missing = [t for t in TASK_NAMES if t not in table and "default" not in table]
    if missing:
        raise ValueError(f"recipe {what}: no value for {', '.join(missing)}")
    return {t: table.get(t, table.get("default")) for t in TASK_NAMES}


def _env_per_task(values: dict[str, float], name: str, env, cast) -> dict[str, float]:
    """``values`` with ``$NAME`` (every task) and ``$NAME_<TASK>`` (one task) applied."""
    out = {}
    for task, value in values.items():
        raw = env.get(f"{name}_{task.upper()}") or env.get(name)
        out[task] = cast(raw) if raw else value
    return out


def cut_methods(spec: str) -> dict[str, tuple[str, ...]]:
    """``"task=m1+m2,task=m3"`` (``""``: none) -> {task: cut methods} for every task (``()``
    where none is cut); ValueError on an unknown task or method, or on ``ours``, which is never cut."""
    cut = {t: () for t in TASK_NAMES}
    for entry in (e.strip() for e in str(spec).split(",") if e.strip()):
        name, sep, methods = entry.partition("=")
        if not sep:
            raise ValueError(f"bad cut {entry!r} (task=method+method...)")
        task = get_task(name.strip()).name
        named = tuple(m.strip() for m in methods.split("+") if m.strip())
        unknown = [m for m in named if m not in METHODS]
        if unknown or not named:
            raise ValueError(f"cut {entry!r}: unknown method(s) {', '.join(unknown) or '(none named)'}; "
                             f"expected some of {', '.join(METHODS[1:])}")
        if "ours" in named:
            raise ValueError(f"cut {entry!r}: ours is never cut")
        cut[task] = tuple(m for m in METHODS if m in named or m in cut[task])
    return cut


def cut_spec(cut: dict[str, tuple[str, ...]]) -> str:
    """:func:`cut_methods`' inverse: ``"pushing=b-posnor+b-bbox"`` (tasks with a cut, in task order)."""
    return ",".join(f"{t}={'+'.join(cut[t])}" for t in TASK_NAMES if cut.get(t))


def targets_spec(targets: dict[str, int]) -> str:
    """``"placement=20000,stacking=20000,..."``: every task named, as run_status takes it."""
    return ",".join(f"{t}={targets[t]}" for t in TASK_NAMES)


def _recipe_ab(section: dict) -> dict:
    """The ``recipe_ab`` section, checked: its reference is one of its arms, each arm a flag
    list; ``bn_arms`` (optional) each name an arm and a batch count."""
    if not section:
        return {}
    arms = {str(name): [str(flag) for flag in flags] for name, flags in section["arms"].items()}
    if section["reference"] not in arms:
        raise ValueError(f"recipe_ab reference {section['reference']!r} is not one of its arms ({', '.join(arms)})")
    bn_arms = {}
    for name, spec in (section.get("bn_arms") or {}).items():
        if name in arms or spec.get("from") not in arms or int(spec.get("batches", 0)) < 1:
            raise ValueError(f"recipe_ab bn_arms {name!r}: a new name, 'from' one of the arms "
                             f"({', '.join(arms)}) and 'batches' >= 1, got {spec!r}")
        bn_arms[str(name)] = {"from": str(spec["from"]), "batches": int(spec["batches"])}
    return {"steps": int(section["steps"]), "every": int(section["every"]),
            "seeds": [int(s) for s in section["seeds"]], "second_seed_below": float(section["second_seed_below"]),
            "reference": str(section["reference"]), "arms": arms, "bn_arms": bn_arms}


@dataclass(frozen=True)
class Recipe:
    """The effective recipe: the YAML file's values with the environment's overrides.

    Per-task tables (``positives[use]``, ``positive_rate``, ``cap_factor``, ``cut``) name
    every task; ``data``, ``eval_data``, ``runs``: under the cache, or the environment's
    value as given (the pipeline runs from the repository root)."""

    tasks: tuple[str, ...]
    methods: tuple[str, ...]
    other_methods: tuple[str, ...]
    data: Path
    eval_data: Path
    runs: Path
    scene_points: int
    object_points: int
    positives: dict[str, dict[str, int]]
    positive_rate: dict[str, float]
    cap_factor: dict[str, int]
    seeds: dict[str, int]
    trials_per_scene: dict[str, int]
    trials_per_shard: int
    workers: int
    min_steps: int
    max_steps: int
    every: int
    log_every: int
    queries: int
    threads: int
    parallel: int
    eval_threads: int
    figure_count: int
    cut: dict[str, tuple[str, ...]] = field(default_factory=dict)
    #: The training recipe's A/B (experiments/recipe_ab.py): steps, every, seeds,
    #: second_seed_below, reference and arms ({arm: [o2o train flags]}).
    recipe_ab: dict = field(default_factory=dict)

    @classmethod
    def load(cls, path: str | Path = RECIPE_FILE, env=None) -> Recipe:
        """The recipe at ``path`` with the overrides of ``env`` (default ``os.environ``;
        pass ``{}`` for the file alone).  ValueError on an unknown task, method or key."""
        env = os.environ if env is None else env
        raw = yaml.safe_load(Path(path).read_text())
        tasks = tuple(get_task(t).name for t in raw["tasks"])
        methods = tuple(raw["methods"])
        if methods[0] != "ours" or any(m not in METHODS for m in methods):
            raise ValueError(f"recipe methods {methods}: ours first, then some of {', '.join(METHODS[1:])}")
        other = tuple(env["METHODS_OTHER"].split()) if env.get("METHODS_OTHER") else methods[1:]
        cache = Path(os.path.expanduser(env.get("O2O_CACHE") or "~/.cache/o2o-afford"))
        dirs = raw["directories"]

        def where(name: str, key: str) -> Path:
            return Path(env[name]) if env.get(name) else cache / dirs[key]

        positives = {use: {t: int(v) for t, v in _env_per_task(_per_task(raw["positives"][use], f"positives.{use}"),
                                                                 USES[use], env, int).items()}
                     for use in USES}
        cap = {t: int(v) for t, v in _env_per_task(_per_task(raw["cap_factor"], "cap_factor"),
                                                   "CAP_FACTOR", env, int).items()}
        cut = cut_methods(env["METHODS_CUT"]) if "METHODS_CUT" in env else cut_methods(
            ",".join(f"{t}={'+'.join(ms)}" for t, ms in (raw.get("cut") or {}).items()))
        training, datagen, evaluation = raw["training"], raw["datagen"], raw["evaluation"]

        def number(name: str, value) -> int:
            return int(env[name]) if env.get(name) else int(value)

        return cls(
            tasks=tasks, methods=methods, other_methods=other,
            data=where("DATA", "data"), eval_data=where("EVAL_DATA", "eval_data"), runs=where("RUNS", "runs"),
            scene_points=int(raw["points"]["scene"]), object_points=int(raw["points"]["object"]),
            positives=positives, positive_rate={t: float(v) for t, v in
                                                _per_task(raw["expected_positive_rate"], "rate").items()},
            cap_factor=cap, seeds={k: int(v) for k, v in datagen["seeds"].items()},
            trials_per_scene={k: int(v) for k, v in datagen["trials_per_scene"].items()},
            trials_per_shard=int(datagen["trials_per_shard"]), workers=number("WORKERS", datagen["workers"]),
            min_steps=number("MIN_STEPS", training["min_steps"]), max_steps=number("MAX_STEPS", training["max_steps"]),
            every=number("EVERY", training["every"]), log_every=int(training["log_every"]),
            queries=number("GROUPS_Q", training["queries"]), threads=number("THREADS", training["threads"]),
            parallel=number("PARALLEL", training["parallel"]),
            eval_threads=int(evaluation["threads"]), figure_count=int(evaluation["figure_count"]), cut=cut,
            recipe_ab=_recipe_ab(raw.get("recipe_ab") or {}))

    def split_size(self, use: str, task: str) -> SplitSize:
        """``use``'s split of ``task``: a first wave of ceil(positives / rate / 100) * 100
        trials at the task's expected positive rate, capped at ``cap_factor`` waves."""
        positives = self.positives[use][task]
        trials = math.ceil(positives / self.positive_rate[task] / 100) * 100
        return SplitSize(trials, positives, self.cap_factor[task] * trials)

    def targets(self, use: str) -> dict[str, int]:
        """{task: positives} of a split use."""
        return dict(self.positives[use])

    def methods_trained(self, task: str) -> tuple[str, ...]:
        """The other methods (``other_methods``) less those the budget cut for ``task``."""
        return tuple(m for m in self.other_methods if m not in self.cut.get(task, ()))

    def shell(self) -> str:
        """Bash assignments of everything experiments/pipeline.sh reads (one per line)."""
        values = {
            "DATA": self.data, "EVAL_DATA": self.eval_data, "RUNS": self.runs,
            "ALL_TASKS": " ".join(self.tasks), "METHODS_OTHER": " ".join(self.other_methods),
            "METHODS_CUT": cut_spec(self.cut), "WORKERS": self.workers, "PARALLEL": self.parallel,
            "THREADS": self.threads, "MIN_STEPS": self.min_steps, "MAX_STEPS": self.max_steps,
            "EVERY": self.every, "LOG_EVERY": self.log_every, "GROUPS_Q": self.queries,
            "POINTS": f"--points {self.scene_points} --object-points {self.object_points}",
            "TRIALS_PER_SHARD": self.trials_per_shard, "EVAL_THREADS": self.eval_threads,
            "FIGURE_COUNT": self.figure_count,
            **{f"SEED_{use.upper()}": seed for use, seed in self.seeds.items()},
            **{f"PER_SCENE_{use.upper()}": n for use, n in self.trials_per_scene.items()},
            **{f"TARGETS_{use.upper()}": targets_spec(self.positives[use]) for use in USES},
        }
        for use in USES:
            for task in TASK_NAMES:
                values[f"SIZE_{use.upper()}_{task.upper()}"] = " ".join(self.split_size(use, task).flags())
        for task in TASK_NAMES:
            values[f"TRAINED_{task.upper()}"] = " ".join(self.methods_trained(task))
        return "".join(f"{name}={shlex.quote(str(value))}\n" for name, value in values.items())

    def as_dict(self) -> dict:
        """JSON-able: every field, directories as strings, and each split's size."""
        out = {k: (str(v) if isinstance(v, Path) else v) for k, v in self.__dict__.items()}
        out["split_sizes"] = {use: {t: self.split_size(use, t).__dict__ for t in TASK_NAMES} for use in USES}
        return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.recipe", description=__doc__.split("\n\n")[0])
    p.add_argument("what", choices=("shell", "show"), help="bash assignments, or the effective recipe as JSON")
    p.add_argument("--recipe", type=Path, default=RECIPE_FILE)
    args = p.parse_args(argv)
    try:
        recipe = Recipe.load(args.recipe)
    except (ValueError, KeyError) as exc:
        print(f"error: recipe {args.recipe}: {exc}", file=sys.stderr)
        return 2
    sys.stdout.write(recipe.shell() if args.what == "shell" else json.dumps(recipe.as_dict(), indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
