"""Shard planning: what each shard generates, with seeds that are pure functions of the plan.

A run of ``o2o datagen`` is cut into shards of ``trials_per_shard`` labelled trials.
Shard i's random seed depends only on (seed, task, split, i), so a shard regenerated after
a crash is identical to the one that was lost, a resumed run never duplicates a trial, and
a Ray run writes the same shards as a local one.

The plan's *identity* (everything that changes what a shard contains) is stored as
``plan.json`` in the split directory on the first run; a rerun must match it (``--trials``
and ``--workers`` may change: more trials = more shards, names stay fixed).  A run with
``--catalog`` adds one key, ``catalog`` (the spec of
:mod:`sim_datagen.generation.catalog_spec`: digest, procedural fill, usable and skipped
entries, and the path workers load it from, which a resume may change: :func:`comparable`);
a run without one has exactly the identity it always had, so older split directories
resume as before.
"""

from __future__ import annotations

import json
import math
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from o2o_core.categories import SPLITS
from o2o_core.config_flags import option
from o2o_core.data import schema
from o2o_core.tasks import TASK_NAMES

GENERATOR_VERSION = "sim_datagen-gen/1"
PLAN_NAME = "plan.json"
DEFAULT_ENV_FACTORY = "sim_datagen.generation.shard_worker:make_default_env"
DEFAULT_SCAN_POINTS = 10000        # scan points after FPS, n (the paper's 10 000)
DEFAULT_OBJECT_POINTS = 1000       # acting-object cloud size, m (the paper's 1 000)


@dataclass
class GenerationConfig:
    """Everything ``o2o datagen`` needs.  Fields in :data:`IDENTITY_FIELDS` fix shard contents.

    A field declared with ``option`` is also a flag of ``o2o datagen`` (its default and help
    live here; o2o_core/config_flags.py).
    """

    task: str = option(required=True, help="placement | fitting | pushing | stacking")
    split: str = option(required=True, help="train_cat_train_shape | train_cat_test_shape | test_cat")
    trials: int = option(help="labelled trials to generate (discards excluded); required unless --dry-run")
    out: str = option(help="dataset root directory; required unless --dry-run")
    seed: int = option(0, help="master seed; shard seeds derive from it (default %(default)s)")
    workers: int = option(1, help="parallel worker processes / Ray CPUs (default %(default)s)")
    trials_per_shard: int = option(100, help="labelled trials per shard file (default %(default)s); a killed "
                                             "worker loses at most its shard")
    trials_per_scene: int = option(50, help="trials simulated from one built, settled and scanned scene "
                                            "(default %(default)s)")
    n_points: int = option(DEFAULT_SCAN_POINTS, flag="--points", help="scan points after FPS, n (default %(default)s)")
    object_points: int = option(DEFAULT_OBJECT_POINTS, help="acting-object cloud size, m (default %(default)s)")
    camera: dict = field(default_factory=lambda: {"backend": "open3d"})
    env_config: dict = field(default_factory=dict)
    env_factory: str = option(DEFAULT_ENV_FACTORY, help="module:function building a custom environment "
                                                         "(advanced; tests use a fake one)")
    target_positives: int | None = option(
        None, help="keep adding shards until this many positives exist (capped by --max-trials)")
    max_trials: int | None = option(None, help="cap for --target-positives (default 20x --trials)")
    max_scene_attempts: int = 200
    catalog: dict | None = None          # the catalogue spec (catalog_spec.resolve_catalog) or None

    def validate(self) -> GenerationConfig:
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
        if self.catalog is not None and not {"path", "digest", "procedural"} <= set(self.catalog):
            raise ValueError("catalog must be a spec from sim_datagen.generation.catalog_spec.resolve_catalog")
        return self

    def identity(self) -> dict:
        """The JSON-able fields that determine what shard i contains (``catalog`` only when set)."""
        d = asdict(self)
        identity = {k: d[k] for k in IDENTITY_FIELDS} | {"generator_version": GENERATOR_VERSION}
        if self.catalog is not None:
            identity["catalog"] = d["catalog"]
        return identity

    @property
    def split_dir(self) -> Path:
        return schema.split_dir(self.out, self.task, self.split)


IDENTITY_FIELDS = ("task", "split", "seed", "trials_per_shard", "trials_per_scene", "n_points",
                   "object_points", "camera", "env_config", "env_factory", "max_scene_attempts")

def comparable(identity: dict) -> dict:
    """What a resume must repeat of ``identity``: all of it, except, with a catalogue, the
    path it is read from and the wording of the skipped entries' reasons (which entries were
    skipped still counts)."""
    out = dict(identity)
    if isinstance(out.get("catalog"), dict):
        catalog = {k: v for k, v in out["catalog"].items() if k != "path"}
        catalog["skipped"] = [[s.get("path"), s.get("category")] for s in catalog.get("skipped", [])]
        out["catalog"] = catalog
    return out


def identity_differences(old: dict, new: dict) -> str:
    """'' when a resume of ``old`` with ``new`` is allowed, else a description of the differences."""
    old, new = comparable(old), comparable(new)
    diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    parts = []
    for k in diff:
        if k == "catalog":
            parts.append(_catalog_difference(old.get(k), new.get(k)))
        else:
            parts.append(f"{k}: {old.get(k)!r} on disk vs {new.get(k)!r} now")
    return "; ".join(parts)


def _catalog_difference(old, new) -> str:
    if old is None:
        return "catalog: generated without --catalog, this run has one"
    if new is None:
        return f"catalog: generated with --catalog (digest {old['digest'][:12]}), this run has none"
    keys = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    what = ", ".join(f"digest {old['digest'][:12]} on disk vs {new['digest'][:12]} now" if k == "digest"
                     else f"{k} {old.get(k)!r} on disk vs {new.get(k)!r} now" for k in keys)
    return f"catalog: another catalogue ({what})"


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
        details = identity_differences(plan["identity"], identity)
        if details:
            raise ValueError(f"{cfg.split_dir} was generated with other settings ({details}); "
                             f"rerun with the same settings to resume, or use a new --out")
        return {**plan, "identity": identity}       # equal as far as comparable() looks
    plan = {"identity": identity, "name_workers": int(cfg.workers)}
    cfg.split_dir.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(plan, indent=2, sort_keys=True) + "\n")
    tmp.replace(path)
    return plan
