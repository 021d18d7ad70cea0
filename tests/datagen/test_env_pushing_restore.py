"""Pushing and stacking: a trial gives the same result after other trials of its scene as
in a scene rebuilt from its seed (no PhysX history leaks from one trial into the next)."""

import numpy as np
import pytest

from sim_datagen.envs import make_env

SPLIT = "train_cat_train_shape"


@pytest.mark.parametrize("task, scenes, per_scene, min_compared", [("pushing", 4, 7, 16), ("stacking", 2, 12, 16)])
def test_restored_scene_gives_the_rebuilt_scene_s_labels_and_poses(lib, task, scenes, per_scene, min_compared):
    """Trials of a fixed seed, back to back in each scene (as in a shard), against each
    trial alone in a freshly rebuilt scene, in reverse order.  Final poses of both bodies
    must be bit-identical: restoring the snapshot in the settled scene (the old way) left
    ~2/3 of pushing trials at a different final pose and ~5 % with a different label, so
    16 or more exact comparisons catch it with near certainty."""
    from sim_datagen.camera import Camera

    fast = make_env(task, lib)
    slow = make_env(task, lib, {"rebuild_per_trial": True})
    cam = Camera(fps_pool=2)
    rng = np.random.default_rng(11)
    runs, attempts = [], 0
    while len(runs) < scenes and attempts < 3 * scenes:
        attempts += 1
        scene = fast.build_scene(rng, SPLIT)
        if not scene:
            continue
        scan = cam.scan(scene.meshes(), cam.sample_pose(rng, scene.center), n_points=2000, rng=rng)
        app, pos = fast.masks(scene, scan)
        trials = fast.sample_trials(scene, scan, app, pos, rng, per_scene, SPLIT)
        runs.append((scene, trials, [fast.run_trial(scene, t) for t in trials]))
    assert len(runs) == scenes
    compared = 0
    for scene, trials, outcomes in runs:
        for trial, first in reversed(list(zip(trials, outcomes))):
            again = slow.run_trial(scene, trial)
            assert (again.label, again.reason) == (first.label, first.reason)
            if "scene_final_pose" in first.meta:
                assert again.meta["scene_final_pose"] == first.meta["scene_final_pose"]
                assert again.meta["final_pose"] == first.meta["final_pose"]
                compared += 1
    assert compared >= min_compared
