"""Pushing's early exit ("the pusher can no longer reach an untouched object") gives the
every-step label: borderline pushers that touch at the last moment, or pass just beside."""

import numpy as np
import pytest

from sim_datagen.envs import SceneInstance, make_env
from sim_datagen.envs.acting import cambase_box
from sim_datagen.physics import entity_world_meshes

SPLIT = "train_cat_train_shape"


@pytest.fixture(scope="module")
def envs(lib):
    """(default env with the early exit, the same env that never exits early, reference mode)."""
    return (make_env("pushing", lib), make_env("pushing", lib, {"reach_margin": 1e9}),
            make_env("pushing", lib, {"reference_mode": True, "use_sleep": False}))


@pytest.fixture(scope="module")
def box_scene(envs, lib):
    scene = envs[0].build_scene(np.random.default_rng(0), SPLIT, item=lib.get("box", 0), yaw=0.0, scale=1.0)
    assert isinstance(scene, SceneInstance), scene
    meshes = [m for m, _ in entity_world_meshes(scene.extras["scene_entity"])]
    lo = np.min([m.bounds[0] for m in meshes], axis=0)
    hi = np.max([m.bounds[1] for m in meshes], axis=0)
    return scene, lo, hi


def _run_all(envs, scene, trial):
    return [env.run_trial(scene, trial) for env in envs]


def test_pusher_that_touches_at_the_last_moment_is_simulated_to_the_end(envs, box_scene, lib):
    scene, lo, hi = box_scene
    # the pusher's front face starts 0.1 m behind p and ends 0.4 m past it: 15 mm into the box's back
    p = np.array([lo[0] - 0.385, 0.0, 0.15 * hi[2]])
    trial = envs[0].make_trial(scene, p, lib.get("can", 0), 0.0, 1.0)
    fast, full, ref = _run_all(envs, scene, trial)
    assert "early_exit" not in fast.meta
    assert (fast.label, fast.reason) == (full.label, full.reason) == (ref.label, ref.reason)
    assert fast.meta["scene_final_pose"] == full.meta["scene_final_pose"]           # bit-identical
    assert 5e-3 < fast.meta["motion"] < 0.1 and ref.meta["motion"] > 5e-3          # it was touched


@pytest.mark.parametrize("gap", [0.03, 0.01])
def test_pusher_passing_beside_the_object(envs, box_scene, lib, gap):
    """3 cm beside (more than ``reach_margin``): decided at the start.  1 cm beside: the
    pusher might still touch, so the exit waits until its back has passed the box."""
    scene, lo, hi = box_scene
    can = lib.get("can", 0)
    size = cambase_box(can, 0.0, 1.0, np.eye(4))[1]
    p = np.array([lo[0], hi[1] + size[1] / 2 + gap, 0.15 * hi[2]])
    trial = envs[0].make_trial(scene, p, can, 0.0, 1.0)
    fast, full, ref = _run_all(envs, scene, trial)
    assert fast.meta["early_exit"] == "pusher_cannot_reach"
    cfg = envs[0].config
    step = cfg["push_speed"] * scene.scene.get_timestep()
    if gap > cfg["reach_margin"]:
        assert fast.timings["steps"] == 1
    else:
        # back face starts 0.1 + s_x behind p (= the box's back), must pass the front + margin
        travel = (hi[0] - lo[0]) + 0.1 + size[0] + cfg["reach_margin"]
        assert (fast.timings["steps"] - 1) * step >= travel - cfg["reach_check_every"] * step
    assert (fast.label, fast.reason) == (full.label, full.reason) == (ref.label, ref.reason) == (False, "too_short")
    assert full.meta["motion"] < 1e-4                                               # never touched
