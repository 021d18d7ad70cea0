"""Stacking environment: the positive lies under the scene object, the other ground points are real negatives."""

import numpy as np
import pytest

from sim_datagen.envs import LABEL_GROUND, LABEL_ITEM, SceneInstance, make_env

SPLIT = "train_cat_train_shape"


@pytest.fixture(scope="module")
def env(lib):
    return make_env("stacking", lib)


@pytest.fixture(scope="module")
def box_on_box(env, lib):
    """A flat box (scene object) resting on a wide box (acting object)."""
    scene = env.build_scene(np.random.default_rng(0), SPLIT, acting=lib.get("box", 0), item=lib.get("box", 2),
                            acting_yaw=0.3, acting_scale=1.0, item_yaw=1.0, item_scale=0.8)
    assert isinstance(scene, SceneInstance), scene
    return scene


@pytest.fixture(scope="module")
def scanned(env, box_on_box):
    from sim_datagen.camera import Camera
    cam = Camera(fps_pool=2)
    rng = np.random.default_rng(4)
    scan = cam.scan(box_on_box.meshes(), cam.sample_pose(rng, box_on_box.center), n_points=6000, rng=rng)
    return scan, env.masks(box_on_box, scan)


def test_scene_holds_the_scene_object_above_the_ground(box_on_box):
    assert {label for _, label in box_on_box.meshes()} == {LABEL_GROUND, LABEL_ITEM}
    z = box_on_box.extras["scene_entity"].pose.p[2]
    assert z > 0.2                                   # it rested on the 0.22 m box, which is gone now
    assert box_on_box.meta["acting_category"] == "box"


def test_stacking_finds_its_positive_under_the_scene_object(env, box_on_box, scanned):
    scan, (app, pos) = scanned
    assert np.array_equal(app, scan.label == LABEL_GROUND) and np.array_equal(pos, app)
    trials = env.sample_trials(box_on_box, scan, app, pos, np.random.default_rng(5), 5, SPLIT)
    assert len(trials) == 5 and trials[0].meta["role"] == "positive"
    settled = np.asarray(box_on_box.meta["acting_pose"]["p"])
    assert np.linalg.norm(trials[0].point_world[:2] - settled[:2]) < 0.03
    outcomes = [env.run_trial(box_on_box, t) for t in trials]
    assert outcomes[0].label is True, outcomes[0]
    assert [o.label for o in outcomes[1:]] == [False] * 4, [(o.label, o.reason) for o in outcomes]
    # every trial restored the held scene object
    assert box_on_box.extras["scene_body"].kinematic


def test_acting_object_moved_away_is_a_negative(env, box_on_box):
    settled = np.asarray(box_on_box.meta["acting_pose"]["p"])
    near = env.run_trial(box_on_box, env.trial_at_root(box_on_box, settled[:2]))
    assert near.label is True, near
    far = env.run_trial(box_on_box, env.trial_at_root(box_on_box, settled[:2] + [0.4, 0.0]))
    assert far.label is False and far.reason == "moved", far


def test_random_scenes_build_or_give_a_reason(env):
    rng = np.random.default_rng(7)
    results = [env.build_scene(rng, SPLIT) for _ in range(4)]
    assert any(isinstance(r, SceneInstance) for r in results)
    for r in results:
        if not r:
            assert r.reason in {"acting_never_settled", "acting_not_upright", "scene_start_collision",
                                "scene_never_settled", "acting_tipped", "no_contact"}


def test_small_run_yields_positives_and_negatives(env):
    from env_small_run import small_run
    outcomes, _, discards = small_run(env, SPLIT, seed=1, scenes=4, trials_per_scene=4, n_points=4000)
    labels = [o.label for _, o in outcomes]
    assert True in labels and False in labels, ([(t.meta["role"], o.label, o.reason) for t, o in outcomes], discards)
