"""Measure what the physics snapshot saves: amortised trials vs rebuilding the scene per trial.

On one scene, K trials run twice in the same process:
  * amortised: the scene is built, settled and scanned once; each trial restores the snapshot;
  * rebuilt: each trial rebuilds and re-settles the scene from its seed (``rebuild_per_trial``)
    and pays one more scan (what a pipeline without snapshots does per trial).
The speed-up is (time per rebuilt trial) / (time per amortised trial incl. its share of the
scene's build + settle + scan).  The camera is warmed up (one untimed scan) first: open3d's
first ray cast in a process costs seconds.  Both runs use the same trials, so their labels must agree.
"""

from __future__ import annotations

import time

import numpy as np

from .shard_worker import env_and_camera


def measure_amortisation(identity: dict, trials: int, seed: int, max_attempts: int = 50) -> dict:
    """Run the measurement with ``trials`` trials on the first usable scene; returns a JSON-able dict."""
    env, camera = env_and_camera(identity)
    rng = np.random.default_rng([int(seed), 0xA307])
    for _ in range(max_attempts):
        t0 = time.perf_counter()
        scene = env.build_scene(rng, identity["split"])
        if not scene:
            continue
        scene_s = time.perf_counter() - t0
        pose = camera.sample_pose(rng, scene.center)
        camera.scan(scene.meshes(), pose, identity["n_points"], np.random.default_rng(0))  # warm-up, untimed
        t0 = time.perf_counter()
        scan = camera.scan(scene.meshes(), pose, identity["n_points"], rng)
        applicable, possible = env.masks(scene, scan)
        scan_s = time.perf_counter() - t0
        specs = env.sample_trials(scene, scan, applicable, possible, rng, trials, identity["split"])
        if specs:
            break
    else:
        raise RuntimeError(f"no usable scene in {max_attempts} attempts for the amortisation measurement")
    was = env.rebuild_per_trial
    try:
        env.rebuild_per_trial = False
        t0 = time.perf_counter()
        amortised = [env.run_trial(scene, t).label for t in specs]
        sim_s = time.perf_counter() - t0
        env.rebuild_per_trial = True
        t0 = time.perf_counter()
        rebuilt = [env.run_trial(scene, t).label for t in specs]
        rebuild_s = time.perf_counter() - t0 + scan_s * len(specs)
    finally:
        env.rebuild_per_trial = was
    k = len(specs)
    per_amortised = (scene_s + scan_s + sim_s) / k
    per_rebuilt = rebuild_s / k
    return {"trials": k, "scene_build_settle_s": scene_s, "scan_s": scan_s,
            "amortised_s_per_trial": per_amortised, "rebuilt_s_per_trial": per_rebuilt,
            "speedup": per_rebuilt / per_amortised,
            "labels_agree": float(np.mean([a == b for a, b in zip(amortised, rebuilt)])),
            "positives": int(sum(bool(a) for a in amortised if a is not None))}
