"""Shard planning: what each shard generates, with seeds that are pure functions of the plan.

A run of ``o2o datagen`` is cut into shards of ``trials_per_shard`` labelled trials.
Shard i's random seed depends only on (seed, task, split, i), so a shard regenerated after
a crash is identical to the one that was lost, a resumed run never duplicates a trial, and
a Ray run writes the same shards as a local one.

The plan's *identity* (everything that changes what a shard contains) is stored as
``plan.json`` in the split directory on the first run; a rerun must match it (``--trials``
and ``--workers`` may change: more trials = more shards, names stay fixed).
"""

from __future__ import annotations

import json
import math
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from o2o_core.categories import SPLITS
from o2o_core.data import schema
from o2o_core.tasks import TASK_NAMES

GENERATOR_VERSION = "sim_datagen-gen/1"
PLAN_NAME = "plan.json"
DEFAULT_ENV_FACTORY = "sim_datagen.generation.shard_worker:make_default_env"


@dataclass
class GenerationConfig:
    """Everything ``o2o datagen`` needs.  Fields in :data:`IDENTITY_FIELDS` fix shard contents."""

    task: str
    split: str
    trials: int
    out: str
    seed: int = 0
    workers: int = 1
    trials_per_shard: int = 100
    trials_per_scene: int = 50
    n_points: int = 10000
    object_points: int = 1000
    camera: dict = field(default_factory=lambda: {"backend": "open3d"})
    env_config: dict = field(default_factory=dict)
    env_factory: str = DEFAULT_ENV_FACTORY
    target_positives: int | None = None
    max_trials: int | None = None
    max_scene_attempts: int = 200

    def validate(self) -> "GenerationConfig":
        if self.task not in TASK_NAMES:
            raise ValueError(f"unknown task {self.task!r}; expected one of {', '.join(TASK_NAMES)}")
        if self.split not in SPLITS:
            raise ValueError(f"unknown split {self.split!r}; expected one of {', '.join(SPLITS)}")
        for name in ("trials", "workers", "trials_per_shard", "trials_per_scene", "n_points",
                     "object_points", "max_scene_attempts"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        if self.target_positives is not None and self.target_positives < 1:
            raise ValueError(f"--target-positives must be >= 1, got {self.target_positives}")
        if self.max_trials is not None and self.max_trials < self.trials:
            raise ValueError(f"--max-trials ({self.max_trials}) must be >= --trials ({self.trials})")
        if ":" not in self.env_factory:
            raise ValueError(f"env factory must be 'module:function', got {self.env_factory!r}")
        return self

    def identity(self) -> dict:
        """The JSON-able fields that determine what shard i contains."""
        d = asdict(self)
        return {k: d[k] for k in IDENTITY_FIELDS} | {"generator_version": GENERATOR_VERSION}

    @property
    def split_dir(self) -> Path:
        return schema.split_dir(self.out, self.task, self.split)


IDENTITY_FIELDS = ("task", "split", "seed", "trials_per_shard", "trials_per_scene", "n_points",
                   "object_points", "camera", "env_config", "env_factory", "max_scene_attempts")


@dataclass(frozen=True)
class ShardTask:
    """One unit of work for a worker (picklable; the same object goes to a process or a Ray task)."""

    index: int
    name: str
    path: str
    seed: int
    quota: int
    identity: dict


def shard_seed(seed: int, task: str, split: str, index: int) -> int:
    """Seed of shard ``index``: a pure function of (seed, task, split, index)."""
    words = [int(seed) & 0xFFFFFFFF, zlib.crc32(task.encode()), zlib.crc32(split.encode()), int(index)]
    return int(np.random.SeedSequence(words).generate_state(1, dtype=np.uint64)[0] >> 1)


def shard_quotas(trials: int, per_shard: int) -> list[int]:
    """Labelled trials per shard: full shards, the last one holding the remainder."""
    count = math.ceil(trials / per_shard)
    return [min(per_shard, trials - i * per_shard) for i in range(count)]


def plan_shards(cfg: GenerationConfig, trials: int, name_workers: int) -> list[ShardTask]:
    """The shards that together hold ``trials`` labelled trials (names use ``name_workers`` slots)."""
    identity = cfg.identity()
    tasks = []
    for i, quota in enumerate(shard_quotas(trials, cfg.trials_per_shard)):
        name = schema.shard_name(i % name_workers, i // name_workers)
        tasks.append(ShardTask(i, name, str(cfg.split_dir / name), shard_seed(cfg.seed, cfg.task, cfg.split, i),
                               quota, identity))
    return tasks


def load_or_create_plan(cfg: GenerationConfig) -> dict:
    """``plan.json`` of the split dir: created on the first run, checked against ``cfg`` after.

    Returns ``{"identity": ..., "name_workers": int}``.  ValueError when the directory was
    generated with different settings (the message names the fields).
    """
    path = cfg.split_dir / PLAN_NAME
    identity = json.loads(json.dumps(cfg.identity()))       # normalise tuples -> lists
    if path.exists():
        with open(path) as fh:
            plan = json.load(fh)
        old = plan["identity"]
        diff = sorted(k for k in set(old) | set(identity) if old.get(k) != identity.get(k))
        if diff:
            details = "; ".join(f"{k}: {old.get(k)!r} on disk vs {identity.get(k)!r} now" for k in diff)
            raise ValueError(f"{cfg.split_dir} was generated with other settings ({details}); "
                             f"rerun with the same settings to resume, or use a new --out")
        return plan
    plan = {"identity": identity, "name_workers": int(cfg.workers)}
    cfg.split_dir.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(plan, indent=2, sort_keys=True) + "\n")
    tmp.replace(path)
    return plan
