"""One scene of generation: build and settle it, scan it once, sample its trials.

This is the step every consumer of the generator shares (shards, the label audit, the
``--dry-run`` pilot), so that they all see exactly the trials a shard would hold: the
scene is built once, scanned once, and its trials are later simulated from its physics
snapshot (``env.run_trial`` restores it; nothing is rebuilt).
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass

from sim_datagen.camera import EmptyScanError


@dataclass
class SceneTrials:
    """A built, settled, scanned scene and the trials sampled from its scan.

    Attributes:
        scene: the env's SceneInstance (physics snapshot inside).
        scan: the camera's Scan (points in cambase, ``cambase2world`` [4, 4]).
        applicable, possible: [n] bool masks of the scan's points.
        trials: the sampled TrialSpecs (at least one).
    """

    scene: object
    scan: object
    applicable: object
    possible: object
    trials: list


def next_scene(env, camera, identity: dict, rng, count: int, seconds: Counter,
               scene_discards: Counter) -> SceneTrials | None:
    """Build one scene from ``rng``, scan it once and sample ``count`` trials.

    Returns None when this attempt gave no usable scene (the reason is counted in
    ``scene_discards``); adds ``build_call``/``build``/``settle``/``scan``/``sample``
    (and ``support`` where the scene timed one)
    seconds to ``seconds``.  ``identity`` is a plan identity (``split``, ``n_points``).
    """
    t0 = time.perf_counter()
    scene = env.build_scene(rng, identity["split"])
    seconds["build_call"] += time.perf_counter() - t0   # build + settle as seen from here
    if not scene:
        scene_discards[scene.reason] += 1
        return None
    seconds["build"] += scene.timings.get("build", 0.0)
    seconds["settle"] += scene.timings.get("settle", 0.0)
    if "support" in scene.timings:                     # stacking's support check (kept scenes)
        seconds["support"] += scene.timings["support"]
    t0 = time.perf_counter()
    pose = camera.sample_pose(rng, scene.center)
    try:
        scan = camera.scan(scene.meshes(), pose, identity["n_points"], rng)
    except EmptyScanError:
        scene_discards["empty_scan"] += 1
        return None
    applicable, possible = env.masks(scene, scan)
    seconds["scan"] += time.perf_counter() - t0
    t0 = time.perf_counter()
    trials = env.sample_trials(scene, scan, applicable, possible, rng, int(count), identity["split"])
    seconds["sample"] += time.perf_counter() - t0      # acting objects + their clouds
    if not trials:
        scene_discards["no_trials_sampled"] += 1
        return None
    return SceneTrials(scene, scan, applicable, possible, list(trials))
