"""Measure what the physics snapshot saves: amortised trials vs rebuilding the scene per trial.

The same K trials (spread over scenes of ``trials_per_scene`` trials each, as in generation)
run twice in the same process:
  * amortised: each scene is built, settled and scanned once; each trial restores the snapshot;
  * rebuilt: each trial rebuilds and re-settles its scene from the seed (``rebuild_per_trial``)
    and pays one more scan (what a pipeline without snapshots does per trial).
The speed-up is (time per rebuilt trial) / (time per amortised trial incl. its share of the
scenes' build + settle + scan).  Both runs use the same trials, so their labels must agree
(``labels_agree`` is the fraction that does: a determinism check of the environment).
The camera is warmed up (one untimed scan) first: open3d's first ray cast costs seconds.
"""

from __future__ import annotations

import time
from collections import Counter

import numpy as np

from .scenes import next_scene
from .shard_worker import env_and_camera


def _scene_with_trials(env, camera, identity, rng, count, max_attempts):
    """The generator's scene step until it gives a scene -> (scene, trials, build_s, scan_s)."""
    for _ in range(max_attempts):
        seconds = Counter()
        built = next_scene(env, camera, identity, rng, count, seconds, Counter())
        if built is not None:
            return built.scene, built.trials, seconds["build_call"], seconds["scan"]
    raise RuntimeError(f"no usable scene in {max_attempts} attempts for the amortisation measurement")


def measure_amortisation(identity: dict, trials: int, seed: int, max_attempts: int = 50) -> dict:
    """Time ``trials`` trials both ways (see module doc); returns a JSON-able dict."""
    if trials < 1:
        raise ValueError(f"amortisation measurement needs >= 1 trial, got {trials}")
    env, camera = env_and_camera(identity)
    rng = np.random.default_rng([int(seed), 0xA307])
    per_scene = int(identity["trials_per_scene"])
    was = env.rebuild_per_trial
    totals = {"scene_s": 0.0, "scan_s": 0.0, "amortised_sim_s": 0.0, "rebuilt_s": 0.0}
    labels, scenes, done = [], 0, 0
    warmed = False
    _scene_with_trials(env, camera, identity, np.random.default_rng([int(seed), 0xA308]), 1, max_attempts)
    # ^ untimed warm-up scene: lazy imports and first-use caches would otherwise count as build cost
    try:
        while done < trials:
            scene, specs, build_s, scan_s = _scene_with_trials(env, camera, identity, rng,
                                                               min(per_scene, trials - done), max_attempts)
            if not warmed:     # the first scan of a process is slow: time a second one instead
                pose = camera.sample_pose(np.random.default_rng(0), scene.center)
                camera.scan(scene.meshes(), pose, identity["n_points"], np.random.default_rng(0))
                t0 = time.perf_counter()
                camera.scan(scene.meshes(), pose, identity["n_points"], np.random.default_rng(0))
                scan_s, warmed = time.perf_counter() - t0, True
            env.rebuild_per_trial = False
            t0 = time.perf_counter()
            amortised = [env.run_trial(scene, t).label for t in specs]
            totals["amortised_sim_s"] += time.perf_counter() - t0
            env.rebuild_per_trial = True
            t0 = time.perf_counter()
            rebuilt = [env.run_trial(scene, t).label for t in specs]
            totals["rebuilt_s"] += time.perf_counter() - t0 + scan_s * len(specs)
            totals["scene_s"] += build_s
            totals["scan_s"] += scan_s
            labels += list(zip(amortised, rebuilt))
            scenes += 1
            done += len(specs)
    finally:
        env.rebuild_per_trial = was
    per_amortised = (totals["scene_s"] + totals["scan_s"] + totals["amortised_sim_s"]) / done
    per_rebuilt = totals["rebuilt_s"] / done
    return {"trials": done, "scenes": scenes, "trials_per_scene": per_scene,
            "scene_build_settle_s": totals["scene_s"], "scan_s": totals["scan_s"],
            "amortised_s_per_trial": per_amortised, "rebuilt_s_per_trial": per_rebuilt,
            "speedup": per_rebuilt / per_amortised,
            "labels_agree": float(np.mean([a == b for a, b in labels])),
            "positives": int(sum(bool(a) for a, _ in labels if a is not None))}
