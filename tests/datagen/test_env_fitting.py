"""Fitting environment: a tall item blocks the drawer, a short one fits; a small scanned run."""

import numpy as np
import pytest
from helpers.env_small_run import small_run
from helpers.fitting_cases import drawer_open_scene, on_drawer

from sim_datagen.envs import LABEL_HEAVY, LABEL_PART, SceneInstance, make_env

SPLIT = "train_cat_train_shape"


@pytest.fixture(scope="module")
def env(lib):
    return make_env("fitting", lib)


@pytest.fixture(scope="module")
def drawer_scene(env, lib):
    """Cabinet 0 with only its drawer pulled fully open (its door stays closed)."""
    return drawer_open_scene(env, lib, 1.0)


def test_scene_has_an_open_part_and_labels(drawer_scene):
    assert drawer_scene.meta["open_mask"] == [True, False]
    assert drawer_scene.meta["joint_qpos"][0] > 0.3
    assert {label for _, label in drawer_scene.meshes()} == {LABEL_HEAVY, LABEL_PART}


def test_too_tall_item_blocks_the_drawer_and_a_short_one_fits(env, lib, drawer_scene):
    point, clearance = on_drawer(drawer_scene, lib, -0.15)
    tall, short = lib.get("bottle", 0), lib.get("can", 0)
    assert tall.size[2] > clearance > short.size[2]
    blocked = env.run_trial(drawer_scene, env.make_trial(drawer_scene, point, tall, 0.0, 1.0))
    assert blocked.label is False and blocked.reason == "blocked", blocked
    assert blocked.meta["support_link"] == "drawer_0"
    assert blocked.meta["final_qpos"][0] > 0.05
    fits = env.run_trial(drawer_scene, env.make_trial(drawer_scene, point, short, 0.0, 1.0))
    assert fits.label is True and fits.reason == "closed", fits
    # the snapshot brought the drawer back open for the next trial
    assert drawer_scene.extras["articulation"].qpos[0] == pytest.approx(drawer_scene.meta["joint_qpos"][0], abs=1e-4)


def test_drawer_that_closes_with_the_object_outside_fails(env, lib, drawer_scene):
    """A can resting on the cabinet's top: stable, and the drawer closes freely, but the can
    is not inside the closed cabinet."""
    top = lib.get("cabinet", 0).size[2]
    out = env.run_trial(drawer_scene, env.make_trial(drawer_scene, [-0.1, 0.0, top], lib.get("can", 0), 0.0, 1.0))
    assert out.label is False and out.reason == "outside", out
    assert out.meta["support_link"] == out.meta["surface"] != "drawer_0"


def test_reference_mode_holds_the_closed_parts_for_5000_steps(lib, drawer_scene):
    ref = make_env("fitting", lib, {"reference_mode": True})
    point, _ = on_drawer(drawer_scene, lib, -0.15)
    fits = ref.run_trial(drawer_scene, ref.make_trial(drawer_scene, point, lib.get("can", 0), 0.0, 1.0))
    assert fits.label is True and fits.reason == "closed", fits
    assert fits.meta["close_steps"] >= 5000 and fits.meta["steps"] == 12002


def test_opened_parts_open_to_a_random_degree(env, lib):
    cabinet = lib.get("cabinet", 0)
    scene = env.build_scene(np.random.default_rng(4), SPLIT, heavy=cabinet, open_joints=["drawer_0_joint"])
    assert isinstance(scene, SceneInstance), scene
    fraction = scene.meta["open_fraction"][0]
    assert 0.0 < fraction < 1.0 and scene.meta["open_fraction"][1] == 0.0
    full = next(p for p in cabinet.parts if p.link == "drawer_0").limits[1]
    assert scene.meta["joint_qpos"][0] == pytest.approx(fraction * full, abs=1e-6)


def test_masks_exclude_the_top(env, drawer_scene):
    from sim_datagen.camera import Camera
    cam = Camera(fps_pool=2)
    rng = np.random.default_rng(1)
    scan = cam.scan(drawer_scene.meshes(), cam.sample_pose(rng, drawer_scene.center), n_points=2000, rng=rng)
    app, pos = env.masks(drawer_scene, scan)
    world_z = scan.to_world(scan.xyz)[:, 2]
    top = drawer_scene.extras["top_z"]
    assert not app[world_z > top - 0.05 + 1e-4].any()
    assert app[world_z < top - 0.06].all()
    assert not (pos & ~app).any() and pos.any()


def test_small_run_yields_positives_and_negatives(env):
    outcomes, _, _ = small_run(env, SPLIT, seed=5, scenes=4, trials_per_scene=10)
    labels = [o.label for _, o in outcomes]
    assert True in labels and False in labels, [(o.label, o.reason) for _, o in outcomes]
