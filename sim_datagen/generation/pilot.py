"""``o2o datagen --dry-run``: a short pilot run and the wall-clock estimate to P positives.

The pilot is the generator itself: :func:`~.shard_worker.run_shard` on the plan's first
shard seed (so its trials are the first trials the real run would make), with a quota of
``pilot_scenes * trials_per_scene``, written into a temporary directory that is deleted
afterwards (nothing goes to ``--out``).  An untimed one-trial warm-up shard runs first, so
the once-per-process costs (imports, env and camera creation, open3d's first ray cast) do
not count as per-trial cost; they are reported apart as ``setup_s``.

Estimate: trials needed = P / q (q = the pilot's positive rate over labelled trials),
time = trials needed / (r * W) + setup_s, with r the pilot's steady trials/s of one
worker.  Scaling assumption: throughput grows linearly with workers as long as each
worker has a CPU core of its own (shards share nothing; this is what the generator's
local and Ray backends do), so local workers count only up to this machine's core count,
and a Ray cluster's N workers count as N cores as fast as this one.  The 95 % interval of
the time comes from the Wilson interval of q alone.  On a busy machine the wall-clock rate
is what this worker got, not what a core gives; the estimate is therefore also made with
the pilot's trials per CPU-second (``*_idle``: what idle cores would give, as long as a
worker uses one thread; ``cpu_share`` > 1 would say it does not).  That interval treats the pilot's
trials as independent; trials of one scene are not (positive rates differ a lot between
scenes), so a pilot of few scenes is optimistic about its own precision: give it more
scenes (``--pilot-scenes``) where the estimate matters.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from pathlib import Path

from o2o_core.evaluation.metrics import wilson_interval

from .plan import GenerationConfig, ShardTask, shard_seed


def _seconds_to(trials_needed: float, rate: float, workers: int, setup_s: float) -> float:
    return trials_needed / (rate * workers) + setup_s


def run_pilot(cfg: GenerationConfig, pilot_scenes: int = 3) -> dict:
    """Run the pilot (see module doc) -> the pilot's shard summary plus its steady rate."""
    from .shard_worker import run_shard

    if pilot_scenes < 1:
        raise ValueError(f"--pilot-scenes must be >= 1, got {pilot_scenes}")
    identity = json.loads(json.dumps(cfg.identity()))        # as stored in plan.json
    quota = int(pilot_scenes) * int(cfg.trials_per_scene)
    with tempfile.TemporaryDirectory(prefix="o2o-pilot-") as tmp:
        warm = ShardTask(-1, "warmup.h5", str(Path(tmp) / "warmup.h5"),
                         shard_seed(cfg.seed, cfg.task, cfg.split, 2**31 - 1), 1, identity)
        warm_summary = run_shard(warm)
        pilot = ShardTask(0, "pilot.h5", str(Path(tmp) / "pilot.h5"),
                          shard_seed(cfg.seed, cfg.task, cfg.split, 0), quota, identity)
        cpu0 = time.process_time()
        summary = run_shard(pilot)
        cpu_s = time.process_time() - cpu0
    seconds = summary["seconds"]
    steady = seconds["total"] - seconds.get("setup", 0.0)
    return {"scenes": summary["scenes"], "trials": summary["trials"], "positives": summary["positives"],
            "positive_rate": summary["positives"] / summary["trials"], "discards": summary["discards"],
            "scene_discards": summary["scene_discards"], "steps": summary["steps"],
            "trials_per_s_per_worker": summary["trials"] / steady if steady > 0 else None,
            # CPU time of this process (all its threads): on a busy machine the wall-clock rate
            # above is what a worker got; trials per CPU-second is what an idle core would give
            "cpu_s": cpu_s, "cpu_share": cpu_s / seconds["total"] if seconds["total"] > 0 else None,
            "trials_per_cpu_s": summary["trials"] / cpu_s if cpu_s > 0 else None,
            "cost_per_trial_s": {k: v / summary["trials"] for k, v in seconds.items() if k != "setup"},
            "setup_s": warm_summary["seconds"]["total"], "seconds": seconds}


def estimate(pilot: dict, target_positives: int, workers: int, ray_workers: int,
             cores: int | None = None) -> dict:
    """Wall-clock estimates to ``target_positives`` from a pilot (see module doc for the model)."""
    if target_positives < 1:
        raise ValueError(f"--target-positives must be >= 1, got {target_positives}")
    if workers < 1 or ray_workers < 1:
        raise ValueError("worker counts must be >= 1")
    cores = int(cores or os.cpu_count() or 1)
    rate, n, k = pilot["trials_per_s_per_worker"], pilot["trials"], pilot["positives"]
    lo_q, hi_q = wilson_interval(k, n)
    local = min(workers, cores)
    out = {"target_positives": int(target_positives), "workers": int(workers), "effective_local_workers": local,
           "cores": cores, "ray_workers": int(ray_workers),
           "scaling": "linear in workers, one core per worker (local workers capped at this machine's cores; "
                      "Ray workers as fast as this machine's)",
           "positive_rate_95": [lo_q, hi_q]}
    if not rate or k == 0:
        out.update(trials_needed=None, local_s=None, ray_s=None,
                   note="no positive trial in the pilot: run a larger pilot (--pilot-scenes)")
        return out
    q = k / n
    needed = target_positives / q
    band = [target_positives / hi_q, target_positives / lo_q]      # k >= 1, so lo_q > 0
    setup = pilot["setup_s"]
    out.update(trials_needed=math.ceil(needed),
               local_s=_seconds_to(needed, rate, local, setup),
               local_s_95=[_seconds_to(t, rate, local, setup) for t in band],
               ray_s=_seconds_to(needed, rate, ray_workers, setup),
               ray_s_95=[_seconds_to(t, rate, ray_workers, setup) for t in band])
    idle = pilot.get("trials_per_cpu_s")
    if idle:     # the same model with the CPU-time rate: what idle cores would give
        out.update(local_s_idle=_seconds_to(needed, idle, local, setup),
                   ray_s_idle=_seconds_to(needed, idle, ray_workers, setup))
    return out


def _duration(s) -> str:
    if s is None:
        return "-"
    if s < 120:
        return f"{s:.0f} s"
    if s < 2 * 3600:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


def human_estimate(cfg: GenerationConfig, pilot: dict, est: dict) -> str:
    """A few lines for people (the JSON line that follows holds the same numbers)."""
    lines = [f"dry run {cfg.task}/{cfg.split}: pilot of {pilot['scenes']} scene{'s' * (pilot['scenes'] != 1)}, "
             f"{pilot['trials']} labelled "
             f"trials, {pilot['positives']} positive ({100 * pilot['positive_rate']:.1f} %, 95 % interval "
             f"{100 * est['positive_rate_95'][0]:.1f}-{100 * est['positive_rate_95'][1]:.1f} %); "
             f"{pilot['trials_per_s_per_worker']:.2f} trials/s per worker (steady, wall clock; "
             f"{pilot['trials_per_cpu_s']:.2f} per CPU-second, the pilot got {pilot['cpu_share']:.2f} of a core), "
             f"setup {pilot['setup_s']:.1f} s",
             "nothing was written to --out"]
    if est["trials_needed"] is None:
        lines.append(est["note"])
        return "\n".join(lines)
    lines.append(f"to {est['target_positives']} positives: ~{est['trials_needed']} trials; "
                 f"{est['effective_local_workers']} local worker(s): {_duration(est['local_s'])} "
                 f"({_duration(est['local_s_95'][0])}-{_duration(est['local_s_95'][1])}); "
                 f"{est['ray_workers']} Ray workers: {_duration(est['ray_s'])} "
                 f"({_duration(est['ray_s_95'][0])}-{_duration(est['ray_s_95'][1])})")
    if "local_s_idle" in est:
        lines.append(f"on idle cores (CPU-time rate): {est['effective_local_workers']} local worker(s): "
                     f"{_duration(est['local_s_idle'])}; {est['ray_workers']} Ray workers: "
                     f"{_duration(est['ray_s_idle'])}")
    lines.append(f"assumption: {est['scaling']}")
    if est["workers"] > est["effective_local_workers"]:
        lines.append(f"note: --workers {est['workers']} > {est['cores']} cores here; counted as {est['cores']}")
    return "\n".join(lines)
