"""Placement environment: hand-built cases with known outcomes and a small scanned run."""

import numpy as np
import pytest

from sim_datagen.envs import LABEL_CLUTTER, LABEL_HEAVY, SceneInstance, make_env
from sim_datagen.physics import entity_world_meshes

from env_small_run import small_run

SPLIT = "train_cat_train_shape"


@pytest.fixture(scope="module")
def env(lib):
    return make_env("placement", lib)


@pytest.fixture(scope="module")
def table_scene(env, lib):
    """Table 0 (no parts), three hand-placed clutter items: a bottle, a bowl and a can."""
    clutter = [{"asset": lib.get("bottle", 0), "xy": [0.0, 0.35]},
               {"asset": lib.get("bowl", 0), "xy": [0.0, -0.35]},
               {"asset": lib.get("can", 0), "xy": [0.1, 0.0]}]
    scene = env.build_scene(np.random.default_rng(0), SPLIT, heavy=lib.get("table", 0), clutter=clutter)
    assert isinstance(scene, SceneInstance), scene
    assert scene.meta["clutter_removed"] == {"start_collision": 0, "fell": 0, "no_surface": 0}
    return scene


def _top_of(entity):
    return max(m.bounds[1][2] for m, _ in entity_world_meshes(entity))


def _clutter(scene, category):
    entities = [b for b, label, _ in scene.bodies if label == LABEL_CLUTTER]
    for entity, info in zip(entities, scene.meta["clutter"]):
        if info["category"] == category:
            return entity
    raise KeyError(category)


def test_scene_meshes_labels_and_snapshot(table_scene):
    labels = {label for _, label in table_scene.meshes()}
    assert labels == {LABEL_HEAVY, LABEL_CLUTTER}
    top = table_scene.extras["top_z"]
    assert top == pytest.approx(0.537, abs=0.01)
    assert table_scene.center[2] == pytest.approx(top / 2, abs=0.01)


def test_mug_in_the_middle_of_the_empty_table_succeeds(env, lib, table_scene):
    top = table_scene.extras["top_z"]
    out = env.run_trial(table_scene, env.make_trial(table_scene, [-0.15, 0.0, top], lib.get("mug", 0), 0.4, 1.0))
    assert out.label is True, out
    assert out.reason == "stable"
    assert set(out.timings) >= {"spawn", "simulate", "trial", "steps"}
    # the acting object was removed and the snapshot restored
    assert all(getattr(b, "name", "") != "acting" for b in table_scene.scene.entities)


def test_mug_at_the_table_edge_fails(env, lib, table_scene):
    """A point on the table's rim (its side face just below the top) starts in collision; a kettle
    whose centre of mass is beyond the edge tips, the same kettle turned round stays."""
    top = table_scene.extras["top_z"]
    hx = lib.get("table", 0).size[0] / 2
    out = env.run_trial(table_scene, env.make_trial(table_scene, [hx, 0.5, top - 0.02], lib.get("mug", 0), 0.0, 1.0))
    assert out.label is False and out.reason == "start_collision"
    kettle = lib.get("kettle", 0)          # its centre of mass sits 3.7 cm behind its box centre (-x)
    outward = env.run_trial(table_scene, env.make_trial(table_scene, [hx - 0.01, -0.6, top], kettle, np.pi, 1.0))
    assert outward.label is False and outward.reason.startswith("phase1_"), outward
    inward = env.run_trial(table_scene, env.make_trial(table_scene, [hx - 0.01, -0.6, top], kettle, 0.0, 1.0))
    assert inward.label is True, inward


def test_mug_on_top_of_clutter_fails(env, lib, table_scene):
    mug = lib.get("mug", 0)
    bowl, bottle = _clutter(table_scene, "bowl"), _clutter(table_scene, "bottle")
    bp = np.asarray(bowl.pose.p)
    rim = env.run_trial(table_scene, env.make_trial(table_scene, [bp[0] + 0.1, bp[1], _top_of(bowl)], mug, 0.0, 1.0))
    assert rim.label is False, rim
    tp = np.asarray(bottle.pose.p)
    off = env.run_trial(table_scene, env.make_trial(table_scene, [tp[0] + 0.02, tp[1], _top_of(bottle)], mug, 0.0, 1.0))
    assert off.label is False, off
    # clutter that is hit by a falling mug is back in place for the next trial
    assert np.asarray(bottle.pose.p) == pytest.approx(tp, abs=1e-6)


def test_rebuild_per_trial_gives_the_same_labels(env, lib, table_scene):
    top = table_scene.extras["top_z"]
    trials = [env.make_trial(table_scene, [-0.15, 0.2, top], lib.get("mug", 0), 0.4, 1.0),
              env.make_trial(table_scene, [0.0, 0.35, _top_of(_clutter(table_scene, "bottle"))],
                             lib.get("box", 1), 0.0, 1.0)]
    amortised = [env.run_trial(table_scene, t).label for t in trials]
    env.rebuild_per_trial = True
    try:
        rebuilt = [env.run_trial(table_scene, t) for t in trials]
    finally:
        env.rebuild_per_trial = False
    assert [o.label for o in rebuilt] == amortised
    assert all("rebuild" in o.timings for o in rebuilt)


def test_small_run_yields_positives_and_negatives(env):
    outcomes, scans, _ = small_run(env, SPLIT, seed=3, scenes=3, trials_per_scene=8)
    labels = [o.label for _, o in outcomes]
    assert True in labels and False in labels, [(o.label, o.reason) for _, o in outcomes]
    scene, scan, app, pos = scans[0]
    assert app.all() and pos.any() and not pos.all()
    for trial, _ in outcomes:
        assert trial.object_xyz.shape == (1000, 3) and trial.object_xyz.dtype == np.float32
        assert trial.point_index >= 0


def test_sleep_shortcut_gives_the_labels_of_the_full_step_count(lib, table_scene):
    """use_sleep=False runs all 2000 + 10000 steps, as the reference code; same labels."""
    full = make_env("placement", lib, {"use_sleep": False})
    top = table_scene.extras["top_z"]
    hx = lib.get("table", 0).size[0] / 2
    for point, asset, yaw in (([-0.15, 0.0, top], lib.get("mug", 0), 0.4),
                              ([hx - 0.01, -0.6, top], lib.get("kettle", 0), np.pi)):
        trial = full.make_trial(table_scene, point, asset, yaw, 1.0)
        fast = make_env("placement", lib).run_trial(table_scene, trial)
        slow = full.run_trial(table_scene, trial)
        assert slow.label == fast.label, (slow, fast)
        if slow.label:
            assert slow.meta["steps"] == 12001 and fast.meta["steps"] < 1000
            assert slow.meta["final_pose"]["p"] == pytest.approx(fast.meta["final_pose"]["p"], abs=1e-6)
