"""Stacking environment: query points are exact scan points, success is judged on the acting
object (the scene object only has to stay stacked), and positives arise from sampling."""

import numpy as np
import pytest

from sim_datagen.envs import LABEL_GROUND, LABEL_ITEM, SceneInstance, make_env
from sim_datagen.envs.acting import spawn_item
from sim_datagen.envs.base import scan_points_world
from sim_datagen.envs.checks import rigid_component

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
def box_on_mug(env, lib):
    """A box resting on a mug whose box centre lies 5 mm from its origin (root != centre)."""
    scene = env.build_scene(np.random.default_rng(0), SPLIT, acting=lib.get("mug", 1), item=lib.get("box", 2),
                            acting_yaw=0.3, acting_scale=1.0, item_yaw=1.0, item_scale=0.8)
    assert isinstance(scene, SceneInstance), scene
    return scene


@pytest.fixture(scope="module")
def scanned(env, box_on_mug):
    from sim_datagen.camera import Camera
    cam = Camera(fps_pool=2)
    rng = np.random.default_rng(4)
    scan = cam.scan(box_on_mug.meshes(), cam.sample_pose(rng, box_on_mug.center), n_points=6000, rng=rng)
    return scan, env.masks(box_on_mug, scan)


def test_scene_holds_the_scene_object_above_the_ground(box_on_box):
    assert {label for _, label in box_on_box.meshes()} == {LABEL_GROUND, LABEL_ITEM}
    z = box_on_box.extras["scene_entity"].pose.p[2]
    assert z > 0.2                                   # it rested on the 0.22 m box, which is gone now
    assert box_on_box.meta["acting_category"] == "box"


def _start_box_centre_cambase(scene, trial, c2w):
    """Cambase box centre and lowest corner of the acting object's PhysX collision shapes as
    actually spawned at the trial's start pose."""
    probe = spawn_item(scene.scene, trial.acting, trial.meta["acting_root"], trial.meta["orientation_wxyz"],
                       trial.scale, "probe")
    try:
        world = probe.pose.to_transformation_matrix()
        verts = []
        for shape in rigid_component(probe).collision_shapes:
            local = shape.local_pose.to_transformation_matrix()
            v = np.asarray(shape.vertices, float) * np.asarray(shape.scale, float)
            m = world @ local
            verts.append(v @ m[:3, :3].T + m[:3, 3])
        verts = np.concatenate(verts)
    finally:
        scene.scene.remove_entity(probe)
    cb = (verts - c2w[:3, 3]) @ c2w[:3, :3]
    return (cb.min(0) + cb.max(0)) / 2, cb.min(0)


def test_query_point_is_the_scan_point_the_object_was_put_at(env, box_on_mug, scanned):
    scan, (app, pos) = scanned
    assert np.array_equal(app, scan.label == LABEL_GROUND) and np.array_equal(pos, app)
    c2w = np.asarray(scan.cambase2world)
    world = scan_points_world(scan)
    trials = env.sample_trials(box_on_mug, scan, app, pos, np.random.default_rng(5), 30, SPLIT)
    assert len(trials) == 30 and len({t.point_index for t in trials}) == 30     # distinct points
    for t in trials:
        assert pos[t.point_index]
        assert t.point_world == pytest.approx(world[t.point_index], abs=1e-9)
        centre, low = _start_box_centre_cambase(box_on_mug, t, c2w)
        p_cb = c2w[:3, :3].T @ (t.point_world - c2w[:3, 3])
        assert centre[:2] == pytest.approx(p_cb[:2], abs=1e-5)        # box centre over p (float32 pose)
        assert low[2] == pytest.approx(p_cb[2], abs=5e-3)              # standing on the ground at p
    # the box hides the ground under the mug: the Gaussian part's weight goes to the nearest visible points
    weights = env.query_weights(box_on_mug, world[pos], c2w)
    favourites = np.nonzero(pos)[0][np.argsort(weights)[-2:]]
    assert weights.max() > 0.1 and set(favourites) <= {t.point_index for t in trials}


def test_query_weights_mix_uniform_and_a_gaussian_at_the_stack(env, box_on_box):
    centre = env.stacked_centre(box_on_box)
    pts = np.array([[centre[0], centre[1], 0.0], [centre[0] + 0.5, centre[1], 0.0], [centre[0] - 0.5, centre[1], 0.0]])
    w = env.query_weights(box_on_box, pts, np.eye(4))
    frac = env.config["near_fraction"]
    assert w.sum() == pytest.approx(1.0)
    assert w[1] == pytest.approx((1 - frac) / 3, rel=1e-6) and w[0] == pytest.approx((1 - frac) / 3 + frac, rel=1e-4)
    with pytest.raises(ValueError, match="near_sigma"):
        make_env("stacking", env.assets, {"near_sigma": 0.0}).query_weights(box_on_box, pts, np.eye(4))


def test_success_is_judged_on_the_acting_object(env, box_on_box):
    """At the stack: success.  Scene object released 2 mm high: it drops onto the acting object
    (moves far more than 1e-4 m, which the reference's both-body rule would fail), the acting
    object does not move: success.  Far away: the scene object falls off: failure."""
    centre = env.stacked_centre(box_on_box)
    at = env.run_trial(box_on_box, env.trial_at_point(box_on_box, [centre[0], centre[1], 0.0]))
    assert at.label is True and at.reason == "stable", at
    hold = box_on_box.extras["hold_pose"]
    import sapien
    box_on_box.extras["hold_pose"] = sapien.Pose(np.asarray(hold.p) + np.array([0, 0, 2e-3], np.float32), hold.q)
    try:
        dropped = env.run_trial(box_on_box, env.trial_at_point(box_on_box, [centre[0], centre[1], 0.0]))
    finally:
        box_on_box.extras["hold_pose"] = hold
    moved = np.abs(np.subtract(dropped.meta["scene_final_pose"]["p"], dropped.meta["scene_start_pose"]["p"])).max()
    assert moved > 1e-3 and dropped.label is True, (moved, dropped)
    far = env.run_trial(box_on_box, env.trial_at_point(box_on_box, [centre[0] + 0.4, centre[1], 0.0]))
    assert far.label is False and far.reason.startswith("scene_"), far
    # acting object untouched by the fall: the acting-only pose change alone would call it a success
    assert far.meta["final_pose"]["p"] == pytest.approx(far.meta["start_pose"]["p"], abs=1e-4)
    assert box_on_box.extras["scene_body"].kinematic                  # every trial restored the held object


def test_reference_mode_runs_every_step_and_agrees(env, lib, box_on_box):
    ref = make_env("stacking", lib, {"reference_mode": True, "use_sleep": False})
    centre = env.stacked_centre(box_on_box)
    trial = env.trial_at_point(box_on_box, [centre[0], centre[1], 0.0])
    fast, slow = env.run_trial(box_on_box, trial), ref.run_trial(box_on_box, trial)
    assert fast.label is slow.label is True
    assert slow.timings["steps"] == ref.config["max_steps"] + 1 > fast.timings["steps"]


def test_random_scenes_build_or_give_a_reason(env):
    rng = np.random.default_rng(7)
    results = [env.build_scene(rng, SPLIT) for _ in range(4)]
    assert any(isinstance(r, SceneInstance) for r in results)
    for r in results:
        if not r:
            assert r.reason in {"acting_never_settled", "acting_not_upright", "scene_start_collision",
                                "scene_never_settled", "acting_tipped", "no_contact", "scene_stands_alone"}


def test_small_run_yields_positives_and_negatives(env):
    from helpers.env_small_run import small_run
    outcomes, _, discards = small_run(env, SPLIT, seed=1, scenes=4, trials_per_scene=6, n_points=4000)
    labels = [o.label for _, o in outcomes]
    assert True in labels and False in labels, ([(t.meta["stack_offset"], o.label, o.reason)
                                                 for t, o in outcomes], discards)
