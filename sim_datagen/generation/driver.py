"""``generate``: plan shards, skip finished ones, run the rest on a backend, keep the manifest current.

Resumable by construction: a shard is one atomically renamed file whose content is a pure
function of the plan; rerunning keeps finished shards, deletes ``.partial`` leftovers and
regenerates only what is missing.  Only the parent process writes ``manifest.json``.
"""

from __future__ import annotations

import fcntl
import json
import math
import time
from contextlib import contextmanager
from datetime import UTC, datetime

from o2o_core.data import schema, write_manifest
from o2o_core.data.manifest import merge_counts, shard_summaries
from o2o_core.platform.provenance import source_revision

from .backends import ray_isolation_problem, run_local, run_ray
from .plan import (
    GENERATOR_VERSION,
    GenerationConfig,
    ShardTask,
    load_or_create_plan,
    plan_shards,
    shard_seed,
)

BACKENDS = ("local", "ray")


@contextmanager
def _split_lock(split_dir):
    """One generator per split directory at a time (ValueError if another holds it)."""
    split_dir.mkdir(parents=True, exist_ok=True)
    with open(split_dir / ".lock", "w") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ValueError(f"another o2o datagen is writing to {split_dir}") from None
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _is_finished(task: ShardTask) -> bool:
    """True if ``task.path`` is a complete shard made from this very task (seed and quota)."""
    import h5py

    try:
        with h5py.File(task.path, "r") as h5:
            cfg = json.loads(h5.attrs["config_json"])["shard"]
            return bool(h5.attrs["complete"]) and cfg["seed"] == task.seed and cfg["quota"] == task.quota
    except (OSError, KeyError, ValueError):
        return False


def _build_manifest(cfg: GenerationConfig, plan: dict, summaries: dict, runs: list, amortisation) -> dict:
    total: dict = {}
    for summary in summaries.values():
        merge_counts(total, summary)
    trials = int(total.get("trials", 0))
    seconds = total.get("seconds", {})
    w = plan["name_workers"]

    def index_of(name):
        m = schema.SHARD_NAME_RE.match(name)
        return int(m["k"]) * w + int(m["worker"])

    manifest = {
        "format_version": schema.FORMAT_VERSION, "task": cfg.task, "split": cfg.split,
        "generator_version": GENERATOR_VERSION, "config": plan["identity"], "name_workers": w,
        "seeds": {"seed": cfg.seed, "shards": {n: shard_seed(cfg.seed, cfg.task, cfg.split, index_of(n))
                                               for n in sorted(summaries)}},
        "shards": sorted(summaries), "num_shards": len(summaries),
        "trials": trials, "positives": int(total.get("positives", 0)),
        "negatives": int(total.get("negatives", 0)),
        "positive_rate": (total.get("positives", 0) / trials) if trials else None,
        "discards": total.get("discards", {}), "scene_discards": total.get("scene_discards", {}),
        "scenes": total.get("scenes", 0), "scans": total.get("scans", 0),
        "scene_attempts": total.get("scene_attempts", 0), "steps": total.get("steps", 0),
        "scene_categories": total.get("scene_categories", {}),
        "object_categories": total.get("object_categories", {}),
        "seconds": seconds,
        "cost_per_trial_s": {k: v / trials for k, v in seconds.items()} if trials else {},
        "trials_per_s_per_worker": trials / seconds["total"] if trials and seconds.get("total") else None,
        # steady state: without the once-per-process imports and env/camera creation
        "trials_per_s_per_worker_excl_setup": (trials / (seconds["total"] - seconds.get("setup", 0.0))
                                               if trials and seconds.get("total") else None),
        "runs": runs,
        # False while a run is generating (or was interrupted): the split may still grow
        "complete": bool(runs) and runs[-1].get("complete", True),
        # machine rate of the latest run that generated anything (a resume with nothing to do has none)
        "trials_per_s": next((r["trials_per_s"] for r in reversed(runs) if r["trials"]), None),
    }
    if amortisation is not None:
        manifest["amortisation"] = amortisation
    return manifest


def generate(cfg: GenerationConfig, backend: str = "local", ray_address: str | None = None,
             measure_amortisation: int = 0, show_progress: bool = True) -> dict:
    """Generate (or resume) ``cfg``'s dataset; returns the final manifest (also on disk).

    ValueError for bad settings; :class:`~sim_datagen.generation.backends.WorkerDied` when a
    worker process is killed (finished shards are kept; rerun to resume).
    """
    from tqdm import tqdm

    cfg.validate()
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {', '.join(BACKENDS)}")
    if backend == "ray" and (problem := ray_isolation_problem(ray_address)):
        raise ValueError(problem)
    if measure_amortisation < 0:
        raise ValueError(f"--measure-amortisation must be >= 0, got {measure_amortisation}")
    split_dir = cfg.split_dir
    with _split_lock(split_dir):
        plan = load_or_create_plan(cfg)
        for leftover in split_dir.glob("*" + schema.PARTIAL_SUFFIX):
            leftover.unlink()                      # an interrupted shard: regenerated below
        old = _read_old_manifest(split_dir)
        runs, amortisation = old.get("runs", []), old.get("amortisation")
        summaries = shard_summaries(split_dir)
        run = {"started_utc": datetime.now(UTC).isoformat(timespec="seconds"), "backend": backend,
               "workers": cfg.workers, "trials": 0, "positives": 0, "shards_written": 0, "shards_kept": 0,
               "wall_s": 0.0, "trials_per_s": None, "source": source_revision(), "complete": False}
        runs = runs + [run]
        t0 = time.perf_counter()
        target = cfg.trials
        max_trials = cfg.max_trials or (20 * cfg.trials if cfg.target_positives else cfg.trials)
        # where this run goes: the current wave's end and the cap (a status reader gives the
        # hours left from them while the split is generated)
        run["max_trials"] = max_trials
        bar = tqdm(total=target, unit="trial", desc=f"{cfg.task}/{cfg.split}", disable=not show_progress,
                   dynamic_ncols=True, smoothing=0.1)
        stats = {"labelled": 0, "positive": 0}

        def on_progress(labelled, positive):
            stats["labelled"] += labelled
            stats["positive"] += positive
            bar.update(labelled)
            done = stats["labelled"] + bar.initial
            bar.set_postfix(pos=f"{(stats['positive'] + base_pos) / max(done, 1):.1%}", refresh=False)

        def on_done(task, summary):
            summaries[task.name] = summary
            run["shards_written"] += 1
            run["trials"] += summary["trials"]
            run["positives"] += summary["positives"]
            _finish_run(run, t0)
            write_manifest(split_dir, _build_manifest(cfg, plan, summaries, runs, amortisation))

        base_pos = 0
        try:
            while True:
                run["wave_trials"] = target         # on disk before the wave's first shard, "complete": false
                write_manifest(split_dir, _build_manifest(cfg, plan, summaries, runs, amortisation))
                tasks = plan_shards(cfg, target, plan["name_workers"])
                todo = [t for t in tasks if not _is_finished(t)]
                kept = [t for t in tasks if t not in todo]
                run["shards_kept"] = len(kept)
                bar.total = target
                bar.initial = bar.n = sum(t.quota for t in kept)
                base_pos = sum(summaries.get(t.name, {}).get("positives", 0) for t in kept)
                bar.refresh()
                if backend == "local":
                    run_local(todo, cfg.workers, on_done, on_progress)
                else:
                    run_ray(todo, cfg.workers, on_done, on_progress, address=ray_address)
                positives = sum(summaries.get(t.name, {}).get("positives", 0) for t in tasks)
                if not cfg.target_positives or positives >= cfg.target_positives or target >= max_trials:
                    break
                rate = max(positives / max(target, 1), 0.01)      # 20% margin: fewer extra waves
                extra = math.ceil(1.2 * (cfg.target_positives - positives) / rate)
                # whole shards only: a partial last shard would be regenerated by the next wave
                target = min(max_trials, math.ceil((target + extra) / cfg.trials_per_shard) * cfg.trials_per_shard)
            run["complete"] = True              # the target (or the trial cap) reached: nothing more to add
        finally:
            bar.close()
            _finish_run(run, t0)
            write_manifest(split_dir, _build_manifest(cfg, plan, summaries, runs, amortisation))
        if measure_amortisation:
            from .amortisation import measure_amortisation as measure

            amortisation = measure(plan["identity"], measure_amortisation, cfg.seed)
        manifest = _build_manifest(cfg, plan, summaries, runs, amortisation)
        write_manifest(split_dir, manifest)
        return manifest


def _finish_run(run: dict, t0: float) -> None:
    run["wall_s"] = time.perf_counter() - t0
    run["trials_per_s"] = run["trials"] / run["wall_s"] if run["wall_s"] > 0 else None


def _read_old_manifest(split_dir) -> dict:
    from o2o_core.data import read_manifest

    try:
        return read_manifest(split_dir, missing_ok=True) or {}
    except (json.JSONDecodeError, OSError):
        return {}
