"""Pushing environment: a box pushed low at its centre moves, a tall bottle pushed near its top topples."""

import numpy as np
import pytest
from helpers.env_small_run import small_run

from sim_datagen.envs import LABEL_ITEM, SceneInstance, make_env
from sim_datagen.physics import entity_world_meshes

SPLIT = "train_cat_train_shape"


@pytest.fixture(scope="module")
def env(lib):
    return make_env("pushing", lib)


def _standing(env, item):
    scene = env.build_scene(np.random.default_rng(0), SPLIT, item=item, yaw=0.0, scale=1.0)
    assert isinstance(scene, SceneInstance), scene
    return scene


def _back_point(scene, height_fraction: float):
    """World point on the scene object's -x face (the camera looks along +x here) at a height."""
    meshes = [m for m, _ in entity_world_meshes(scene.extras["scene_entity"])]
    lo = min(m.bounds[0][0] for m in meshes)
    top = max(m.bounds[1][2] for m in meshes)
    return np.array([lo, 0.0, height_fraction * top])


def test_box_pushed_low_at_its_centre_moves_forward(env, lib):
    scene = _standing(env, lib.get("box", 0))
    assert {label for _, label in scene.meshes()} == {LABEL_ITEM}    # the ground is invisible
    out = env.run_trial(scene, env.make_trial(scene, _back_point(scene, 0.15), lib.get("can", 0), 0.0, 1.0))
    assert out.label is True and out.reason == "pushed", out
    assert out.meta["motion"] >= 0.1 and out.meta["direction_cos"] > np.cos(np.radians(30))
    start = np.asarray(out.meta["scene_start_pose"]["p"])
    assert np.asarray(scene.extras["scene_entity"].pose.p) == pytest.approx(start, abs=1e-6)  # restored


def test_tall_bottle_pushed_near_its_top_topples(env, lib):
    scene = _standing(env, lib.get("bottle", 0))
    out = env.run_trial(scene, env.make_trial(scene, _back_point(scene, 0.9), lib.get("can", 0), 0.0, 1.0))
    assert out.label is False and out.reason == "toppled", out
    assert out.meta["up_cos"] < 0.999


def test_push_direction_follows_the_camera_forward_axis(env, lib):
    """With the camera looking along world +y, the pusher starts on the -y side and pushes +y."""
    scene = _standing(env, lib.get("box", 0))
    c2w = np.eye(4)
    c2w[:3, :2] = [[0, -1], [1, 0], [0, 0]]                     # cambase x = world +y
    meshes = [m for m, _ in entity_world_meshes(scene.extras["scene_entity"])]
    lo_y = min(m.bounds[0][1] for m in meshes)
    trial = env.make_trial(scene, [0.0, lo_y, 0.03], lib.get("can", 0), 0.0, 1.0, cambase2world=c2w)
    out = env.run_trial(scene, trial)
    assert out.meta["push_direction_world"] == pytest.approx([0.0, 1.0, 0.0], abs=1e-9)
    assert out.meta["start_pose"]["p"][1] < lo_y - 0.1
    assert out.label is True, out


def test_small_run_yields_positives_and_negatives(env):
    outcomes, _, _ = small_run(env, SPLIT, seed=2, scenes=4, trials_per_scene=8)
    labels = [o.label for _, o in outcomes]
    assert True in labels and False in labels, [(o.label, o.reason) for _, o in outcomes]


def test_rest_after_the_push_follows_the_reference_rule(lib):
    """After the push the generator needs the reference's 5000 still steps unless the item
    sleeps: without the sleep shortcut the rest phase runs at least 5000 steps (a shorter
    rule, such as 500 still steps, labels items that rock back into motion), and with it
    the same trial stops earlier with the label of the reference-faithful path."""
    trials = {}
    for name, config in {"plain": {}, "no_sleep_shortcut": {"use_sleep": False},
                         "reference": {"reference_mode": True}}.items():
        env = make_env("pushing", lib, config)
        scene = _standing(env, lib.get("box", 0))
        trials[name] = env.run_trial(scene, env.make_trial(scene, _back_point(scene, 0.15),
                                                          lib.get("can", 0), 0.0, 1.0))
    env = make_env("pushing", lib)
    scene = _standing(env, lib.get("box", 0))
    dt = scene.scene.physx_system.timestep
    push = 1 + int(round(env.config["push_distance"] / (env.config["push_speed"] * dt)))
    still = env.config["settle_still_steps"]
    assert trials["no_sleep_shortcut"].meta["steps"] - push >= still, trials["no_sleep_shortcut"].meta
    assert trials["reference"].meta["steps"] - push >= still
    assert trials["plain"].meta["steps"] - push < still, "the sleep shortcut never fired"
    assert trials["plain"].label == trials["no_sleep_shortcut"].label == trials["reference"].label is True


def test_an_item_that_never_rests_is_toppled_when_tilted_else_discarded(lib):
    """With no steps left to rest in, a tall bottle pushed near its top is caught falling
    (up axis already tilted) and labelled toppled; a low-pushed box, still sliding and
    upright, is undecided and discards the trial."""
    env = make_env("pushing", lib, {"reference_mode": True, "max_steps": 1})
    bottle = _standing(env, lib.get("bottle", 0))
    out = env.run_trial(bottle, env.make_trial(bottle, _back_point(bottle, 0.9), lib.get("can", 0), 0.0, 1.0))
    assert out.meta["rested"] is False
    assert out.label is False and out.reason == "toppled", (out.reason, out.meta.get("up_cos"))
    box = _standing(env, lib.get("box", 0))
    out = env.run_trial(box, env.make_trial(box, _back_point(box, 0.15), lib.get("can", 0), 0.0, 1.0))
    assert out.meta["rested"] is False and out.meta["up_cos"] >= env.config["min_up_cos"]
    assert out.label is None and out.reason == "scene_object_never_rested", out.reason
