"""The label audit: the generator's fast labels against a slow, reference-faithful re-simulation.

    from sim_datagen.generation.audit import AuditConfig, run_audit
    result = run_audit(AuditConfig(task="placement", split="train_cat_train_shape", trials=100))

**Fast path** = exactly what a shard holds: the generator's scene step
(:func:`~sim_datagen.generation.scenes.next_scene`: build + settle once, scan once, sample
``trials_per_scene`` trials) with the default env config (every shortcut on), and each
trial simulated from the scene's physics snapshot (``env.run_trial`` restores it), the
trials of a scene back to back as in a shard.

**Slow path**: every one of those same trials again, in a second env whose config adds
:data:`SLOW_CONFIG`: the scene is rebuilt fresh from its seed for the trial
(``rebuild_per_trial``), with PhysX sleeping disabled, no early exits, every check every
step and the full step counts (``reference_mode``, ``use_sleep=False``).  The trial is the
very same :class:`~sim_datagen.envs.TrialSpec` object (scan point, acting asset, yaw,
scale, start pose, stacking's orientation and root), so only the simulation differs.

Labels are compared as they are, a discard (label None) being a label of its own.
Work is cut into *jobs* of one scene each; job j's random stream depends only on
(seed, task, split, j), so the audit's trials do not depend on ``workers``, and
``only_jobs`` re-runs one disagreement's scene (its record names the job) with the same
trials, to debug it.
"""

from __future__ import annotations

import math
import time
import zlib
from collections import Counter
from dataclasses import asdict, dataclass, field

import numpy as np

from o2o_core.categories import SPLITS
from o2o_core.evaluation.metrics import wilson_interval
from o2o_core.tasks import TASK_NAMES

from .plan import DEFAULT_ENV_FACTORY, DEFAULT_OBJECT_POINTS, DEFAULT_SCAN_POINTS
from .scenes import next_scene

#: Env options of the slow, reference-faithful path (added to the fast path's options).
SLOW_CONFIG = {"rebuild_per_trial": True, "reference_mode": True, "use_sleep": False}


@dataclass
class AuditConfig:
    """Settings of one audit (``o2o audit``)."""

    task: str
    split: str
    trials: int
    seed: int = 0
    workers: int = 1
    trials_per_scene: int = 10
    n_points: int = DEFAULT_SCAN_POINTS
    object_points: int = DEFAULT_OBJECT_POINTS
    camera: dict = field(default_factory=lambda: {"backend": "open3d"})
    env_config: dict = field(default_factory=dict)     # applied to both paths
    env_factory: str = DEFAULT_ENV_FACTORY
    max_scene_attempts: int = 200                      # per job
    max_disagreements: int = 10                        # listed in the result
    only_jobs: list | None = None                      # re-run just these jobs (same trials as in the full plan)
    catalog: dict | None = None                        # the catalogue spec (catalog_spec.resolve_catalog)

    def validate(self) -> AuditConfig:
        if self.task not in TASK_NAMES:
            raise ValueError(f"unknown task {self.task!r}; expected one of {', '.join(TASK_NAMES)}")
        if self.split not in SPLITS:
            raise ValueError(f"unknown split {self.split!r}; expected one of {', '.join(SPLITS)}")
        for name in ("trials", "workers", "trials_per_scene", "n_points", "object_points", "max_scene_attempts"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        if self.max_disagreements < 0:
            raise ValueError(f"--max-disagreements must be >= 0, got {self.max_disagreements}")
        if not isinstance(self.env_config, dict):
            raise ValueError("the env config must be a JSON object")
        clash = sorted(set(self.env_config) & set(SLOW_CONFIG))
        if clash:
            raise ValueError(f"env option(s) {', '.join(clash)} are set by the audit itself (fast path: the "
                             f"defaults; slow path: {SLOW_CONFIG}); leave them out of the env config")
        if ":" not in self.env_factory:
            raise ValueError(f"env factory must be 'module:function', got {self.env_factory!r}")
        if self.only_jobs is not None:
            count = math.ceil(self.trials / self.trials_per_scene)
            bad = [j for j in self.only_jobs if not 0 <= int(j) < count]
            if bad or not self.only_jobs:
                raise ValueError(f"--job must name jobs 0..{count - 1} of this plan ({self.trials} trials, "
                                 f"{self.trials_per_scene} per scene), got {list(self.only_jobs)}")
        return self

    def identity(self, slow: bool) -> dict:
        """The plan-identity-shaped dict that :func:`~.shard_worker.env_and_camera` and
        :func:`~.scenes.next_scene` read, for the fast or the slow path's env."""
        env_config = {**self.env_config, **(SLOW_CONFIG if slow else {})}
        identity = {"task": self.task, "split": self.split, "n_points": int(self.n_points),
                    "object_points": int(self.object_points), "camera": dict(self.camera),
                    "env_config": env_config, "env_factory": self.env_factory,
                    "trials_per_scene": int(self.trials_per_scene)}
        if self.catalog is not None:
            identity["catalog"] = self.catalog
        return identity


@dataclass(frozen=True)
class AuditJob:
    """One scene's worth of audit work (picklable: runs in a worker process)."""

    index: int
    name: str
    seed: int
    quota: int
    config: dict          # asdict(AuditConfig)


def job_seed(seed: int, task: str, split: str, index: int) -> int:
    """Seed of audit job ``index``: a pure function of (seed, task, split, index)."""
    words = [int(seed) & 0xFFFFFFFF, zlib.crc32(task.encode()), zlib.crc32(split.encode()), int(index),
             zlib.crc32(b"o2o-audit")]
    return int(np.random.SeedSequence(words).generate_state(1, dtype=np.uint64)[0] >> 1)


def plan_jobs(cfg: AuditConfig) -> list[AuditJob]:
    """The jobs that together audit ``cfg.trials`` trials, ``trials_per_scene`` per scene."""
    per = int(cfg.trials_per_scene)
    count = math.ceil(cfg.trials / per)
    config = asdict(cfg)
    keep = set(range(count)) if cfg.only_jobs is None else {int(j) for j in cfg.only_jobs}
    return [AuditJob(j, f"audit-job-{j}", job_seed(cfg.seed, cfg.task, cfg.split, j),
                     min(per, cfg.trials - j * per), config) for j in range(count) if j in keep]


def _label(value):
    return None if value is None else bool(value)


def _trial_record(job: AuditJob, scene, trial, fast, slow, fast_s: float, slow_s: float) -> dict:
    acting = trial.acting
    extra = {k: v for k, v in trial.meta.items() if k not in ("cambase2world",)}
    return {
        "job": job.index, "scene_seed": int(scene.seed),
        "scene_category": str(scene.meta.get("scene_category", "unknown")),
        "point_index": int(trial.point_index),
        "point_world": [round(float(v), 6) for v in np.asarray(trial.point_world, float)],
        "acting": {"category": str(acting.category), "index": int(getattr(acting, "index", -1)),
                   "seed": int(getattr(acting, "seed", 0)), "name": str(getattr(acting, "name", ""))},
        "yaw": float(trial.yaw), "scale": float(trial.scale), "trial_meta": extra,
        "fast": {"label": _label(fast.label), "reason": str(fast.reason)},
        "slow": {"label": _label(slow.label), "reason": str(slow.reason)},
        "fast_s": fast_s, "slow_s": slow_s,
    }


def run_audit_job(job: AuditJob, progress=None) -> dict:
    """Audit one scene: its trials the fast way, then each again the slow way.

    ``progress`` (optional) gets ``put((1, 0))`` per simulated trial (fast or slow).
    Returns ``{"records": [...], "scene_discards": {...}, "fast_s": s, "slow_s": s}`` where
    fast_s counts the scene's build, scan and sampling plus the fast trials.
    """
    from .shard_worker import env_and_camera

    cfg = AuditConfig(**job.config)
    fast_id, slow_id = cfg.identity(slow=False), cfg.identity(slow=True)
    fast_env, camera = env_and_camera(fast_id)
    slow_env, _ = env_and_camera(slow_id)
    rng = np.random.default_rng(job.seed)
    seconds, scene_discards = Counter(), Counter()
    records: list = []
    fast_s = slow_s = 0.0
    attempts = 0
    while len(records) < job.quota:
        attempts += 1
        if attempts > cfg.max_scene_attempts:
            raise RuntimeError(f"{job.name}: {cfg.max_scene_attempts} scene attempts gave {len(records)} of "
                               f"{job.quota} trials (scene discards {dict(scene_discards)})")
        t0 = time.perf_counter()
        built = next_scene(fast_env, camera, fast_id, rng, job.quota - len(records), seconds, scene_discards)
        fast_s += time.perf_counter() - t0
        if built is None:
            continue
        fast_out, fast_times = [], []
        for trial in built.trials:              # back to back from the snapshot, as in a shard
            t0 = time.perf_counter()
            fast_out.append(fast_env.run_trial(built.scene, trial))
            fast_times.append(time.perf_counter() - t0)
            if progress is not None:
                progress.put((1, 0))
        fast_s += sum(fast_times)
        for trial, fast, f_s in zip(built.trials, fast_out, fast_times):
            t0 = time.perf_counter()
            slow = slow_env.run_trial(built.scene, trial)       # rebuilds the scene from its seed
            s_s = time.perf_counter() - t0
            slow_s += s_s
            records.append(_trial_record(job, built.scene, trial, fast, slow, f_s, s_s))
            if progress is not None:
                progress.put((1, 0))
    return {"records": records, "scene_discards": dict(scene_discards), "fast_s": fast_s, "slow_s": slow_s}


# ---------------------------------------------------------------------------- summary
def _rate(labels) -> float | None:
    labelled = [v for v in labels if v is not None]
    return (sum(labelled) / len(labelled)) if labelled else None


def _breakdown(records: list, key) -> dict:
    groups: dict = {}
    for r in records:
        groups.setdefault(key(r), []).append(r)
    out = {}
    for name in sorted(groups):
        rows = groups[name]
        out[name] = {"trials": len(rows),
                     "positive_rate": _rate([r["fast"]["label"] for r in rows]),
                     "positive_rate_slow": _rate([r["slow"]["label"] for r in rows]),
                     "agreement": float(np.mean([r["fast"]["label"] == r["slow"]["label"] for r in rows]))}
    return out


def summarise(cfg: AuditConfig, jobs_out: list, wall_s: float) -> dict:
    """The audit's JSON-able result from the jobs' outputs (in job order)."""
    from o2o_core.platform.cpu_features import cpu_features

    records = [r for out in jobs_out for r in out["records"]]
    scene_discards: Counter = Counter()
    for out in jobs_out:
        scene_discards.update(out["scene_discards"])
    fast = [r["fast"]["label"] for r in records]
    slow = [r["slow"]["label"] for r in records]
    same = [a == b for a, b in zip(fast, slow)]
    disagreements = [{k: r[k] for k in ("scene_seed", "scene_category", "point_index", "point_world", "acting",
                                        "yaw", "scale", "trial_meta", "fast", "slow", "job")}
                     for r, ok in zip(records, same) if not ok]
    pairs = Counter(f"{r['fast']['label']}->{r['slow']['label']}" for r, ok in zip(records, same) if not ok)
    return {
        "task": cfg.task, "split": cfg.split, "trials": len(records), "seed": cfg.seed,
        "scenes": len({(r["job"], r["scene_seed"]) for r in records}),
        "trials_per_scene": cfg.trials_per_scene, "workers": cfg.workers, "only_jobs": cfg.only_jobs,
        "agreement": float(np.mean(same)) if records else None,
        # 95 % Wilson interval (trials taken as independent; those of one scene are not quite)
        "agreement_95": list(wilson_interval(int(sum(same)), len(records))) if records else None,
        "disagreeing": int(len(records) - sum(same)), "disagreement_kinds": dict(pairs),
        "positive_rate": _rate(fast), "positive_rate_slow": _rate(slow),
        "discarded_fast": int(sum(v is None for v in fast)), "discarded_slow": int(sum(v is None for v in slow)),
        "reasons_fast": dict(Counter(r["fast"]["reason"] for r in records)),
        "reasons_slow": dict(Counter(r["slow"]["reason"] for r in records)),
        "scene_categories": _breakdown(records, lambda r: r["scene_category"]),
        "acting_categories": _breakdown(records, lambda r: r["acting"]["category"]),
        "scene_discards": dict(scene_discards),
        "disagreements": disagreements[: cfg.max_disagreements],
        "fast_s": float(sum(o["fast_s"] for o in jobs_out)), "slow_s": float(sum(o["slow_s"] for o in jobs_out)),
        "wall_s": float(wall_s), "cpu": cpu_features().model,
        "env_config": cfg.env_config, "slow_config": SLOW_CONFIG,
        **({"catalog": cfg.catalog} if cfg.catalog is not None else {}),
    }


def run_audit(cfg: AuditConfig, show_progress: bool = True) -> tuple[dict, list]:
    """Run the audit -> (result dict, all per-trial records).

    ``workers == 1`` runs in this process; more use the generator's local process pool.
    """
    from tqdm import tqdm

    from .backends import run_local

    cfg.validate()
    jobs = plan_jobs(cfg)
    bar = tqdm(total=2 * sum(j.quota for j in jobs), unit="sim", desc=f"audit {cfg.task}/{cfg.split}",
               disable=not show_progress, dynamic_ncols=True)
    outputs: dict = {}
    t0 = time.perf_counter()
    try:
        if cfg.workers == 1:
            class _Bar:
                def put(self, item):
                    bar.update(item[0])

            for job in jobs:
                outputs[job.index] = run_audit_job(job, _Bar())
        else:
            def on_done(job, out):
                outputs[job.index] = out

            run_local(jobs, cfg.workers, on_done, lambda n, _p: bar.update(n), fn=run_audit_job)
    finally:
        bar.close()
    jobs_out = [outputs[j.index] for j in jobs]
    result = summarise(cfg, jobs_out, time.perf_counter() - t0)
    return result, [r for out in jobs_out for r in out["records"]]


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.1f} %"


def human_summary(result: dict) -> str:
    """A few lines for people; the JSON line is the machine-readable form."""
    lines = [f"audit {result['task']}/{result['split']} seed {result['seed']}: {result['trials']} trials from "
             f"{result['scenes']} scenes",
             f"  agreement {result['agreement']:.3f} ({result['trials'] - result['disagreeing']}/{result['trials']} "
             f"labels identical, 95 % interval {result['agreement_95'][0]:.3f}-{result['agreement_95'][1]:.3f}; "
             f"discard = its own label)" if result["trials"] else "  no trials",
             f"  positive rate fast {_pct(result['positive_rate'])}, slow {_pct(result['positive_rate_slow'])}; "
             f"discarded fast {result['discarded_fast']}, slow {result['discarded_slow']}"]
    for title, key in (("scene category", "scene_categories"), ("acting category", "acting_categories")):
        cells = [f"{name} {_pct(row['positive_rate'])}/{_pct(row['positive_rate_slow'])} (n={row['trials']}, "
                 f"agree {row['agreement']:.2f})" for name, row in result[key].items()]
        lines.append(f"  per {title} (fast/slow positive rate): " + "; ".join(cells))
    for d in result["disagreements"][:5]:
        lines.append(f"  differs: scene seed {d['scene_seed']} ({d['scene_category']}), point {d['point_index']}, "
                     f"acting {d['acting']['category']}#{d['acting']['index']}: fast {d['fast']['label']} "
                     f"({d['fast']['reason']}) vs slow {d['slow']['label']} ({d['slow']['reason']})")
    lines.append(f"  time: fast {result['fast_s']:.1f} s, slow {result['slow_s']:.1f} s (summed over workers), "
                 f"wall {result['wall_s']:.1f} s on {result['workers']} worker(s); CPU {result['cpu']}")
    return "\n".join(lines)
