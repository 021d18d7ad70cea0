"""A small scanned run of a task environment (shared by the tests/test_env_*.py files)."""

from __future__ import annotations

import numpy as np


def small_run(env, split: str, seed: int, scenes: int, trials_per_scene: int, n_points: int = 3000,
              max_attempts: int = 30, stop_when_both: bool = True):
    """Build scenes, scan each with the CPU camera, sample and run trials.

    Returns (outcomes: list of (TrialSpec, TrialOutcome), scans: list of (scene, scan, app, pos),
    discards: list of reasons).  Stops early once positives and negatives were both seen.
    """
    from sim_datagen.camera import Camera

    cam = Camera(fps_pool=2)
    rng = np.random.default_rng(seed)
    outcomes, scans, discards = [], [], []
    built = attempts = 0
    while built < scenes and attempts < max_attempts:
        attempts += 1
        scene = env.build_scene(rng, split)
        if not scene:
            discards.append(scene.reason)
            continue
        built += 1
        scan = cam.scan(scene.meshes(), cam.sample_pose(rng, scene.center), n_points=n_points, rng=rng)
        app, pos = env.masks(scene, scan)
        scans.append((scene, scan, app, pos))
        for trial in env.sample_trials(scene, scan, app, pos, rng, trials_per_scene, split):
            outcomes.append((trial, env.run_trial(scene, trial)))
        labels = {o.label for _, o in outcomes}
        if stop_when_both and {True, False} <= labels:
            break
    return outcomes, scans, discards
