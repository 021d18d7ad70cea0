"""Placement environment: hand-built cases with known outcomes and a small scanned run."""

import numpy as np
import pytest
from helpers.env_small_run import small_run

from sim_datagen.envs import LABEL_CLUTTER, LABEL_HEAVY, SceneInstance, make_env
from sim_datagen.envs.heavy import hold_joints
from sim_datagen.physics import entity_world_meshes

SPLIT = "train_cat_train_shape"


@pytest.fixture(scope="module")
def env(lib):
    return make_env("placement", lib)


@pytest.fixture(scope="module")
def table_scene(env, lib):
    """Table 0 (no parts), four hand-placed clutter items: a bottle, a bowl, a can and a flat box."""
    clutter = [{"asset": lib.get("bottle", 0), "xy": [0.0, 0.35]},
               {"asset": lib.get("bowl", 0), "xy": [0.0, -0.35]},
               {"asset": lib.get("can", 0), "xy": [0.1, 0.0]},
               {"asset": lib.get("box", 2), "xy": [-0.12, -0.6], "yaw": np.pi / 2}]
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


def test_skipping_the_steps_of_a_sleeping_drop_changes_no_pose(env, lib, table_scene):
    """Placement's drop test skips phase 1's steps once every body sleeps: a resting mug and a
    box on the bottle (off the surface) end bit-identical to stepping those steps."""
    step = make_env("placement", lib, {"skip_asleep_steps": False})
    top = table_scene.extras["top_z"]
    trials = [env.make_trial(table_scene, [-0.15, 0.0, top], lib.get("mug", 0), 0.4, 1.0),
              env.make_trial(table_scene, [0.0, 0.35, _top_of(_clutter(table_scene, "bottle"))],
                             lib.get("box", 1), 0.0, 1.0)]
    skipped = 0
    for trial in trials:
        a, b = env.run_trial(table_scene, trial), step.run_trial(table_scene, trial)
        skipped += "asleep_in_phase1_at" in a.meta
        assert (a.label, a.reason) == (b.label, b.reason)
        assert a.meta["final_pose"] == b.meta["final_pose"]          # bit-identical
        assert a.meta["steps"] == b.meta["steps"]
    assert skipped >= 1, "no trial slept in phase 1: the skip was not exercised"


def test_small_run_yields_positives_and_negatives(env):
    outcomes, scans, _ = small_run(env, SPLIT, seed=3, scenes=3, trials_per_scene=8)
    labels = [o.label for _, o in outcomes]
    assert True in labels and False in labels, [(o.label, o.reason) for _, o in outcomes]
    scene, scan, app, pos = scans[0]
    assert app.all() and pos.any() and not pos.all()
    for trial, _ in outcomes:
        assert trial.object_xyz.shape == (1000, 3) and trial.object_xyz.dtype == np.float32
        assert trial.point_index >= 0


def test_clutter_count_is_zero_to_fifteen(env):
    assert env.config["max_clutter"] == 15


def test_object_resting_on_a_clutter_item_is_off_the_surface(env, lib, table_scene):
    """Criterion "finally stays on the countertop": a mug that ends resting stably on a flat
    box fails when it was dropped for the table (it slid onto clutter), and succeeds when
    the box itself was the surface under p."""
    box = _clutter(table_scene, "box")
    bp = np.asarray(box.pose.p)
    point = [bp[0], bp[1], _top_of(box)]
    mug = lib.get("mug", 0)
    on_box = env.run_trial(table_scene, env.make_trial(table_scene, point, mug, 0.0, 1.0))
    assert on_box.label is True, on_box
    assert on_box.meta["surface"] == box.name and box.name in on_box.meta["resting_on"]
    table = lib.get("table", 0).name
    slid = env.run_trial(table_scene, env.make_trial(table_scene, point, mug, 0.0, 1.0, surface=table))
    assert slid.label is False and slid.reason == "off_surface", slid
    assert table not in slid.meta["resting_on"]


@pytest.fixture(scope="module")
def drawer_scene(env, lib):
    """Cabinet 0 in placement: its drawer fully open, the door closed, no clutter."""
    scene = env.build_scene(np.random.default_rng(0), SPLIT, heavy=lib.get("cabinet", 0), clutter=0,
                            joint_fractions=[1.0, 0.0])
    assert isinstance(scene, SceneInstance), scene
    return scene


def _creeping_drawer(scene, speed):
    """A restore hook that drives drawer 0 at ``speed`` m/s (a stiff velocity drive; the
    drawer's friction keeps it somewhat slower)."""
    art = scene.extras["heavy"]
    joint = next(j for j in art.active_joints if j.name == "drawer_0_joint")

    def creep():
        joint.set_drive_properties(0.0, 1e5)
        joint.set_drive_velocity_target(float(speed))
    return creep


def test_object_on_a_slowly_creeping_drawer_fails(lib, drawer_scene):
    """A drawer creeping shut at ~0.15 mm/s moves the mug < 1 mm in phase 1 (allowed) and
    > 1e-4 m early in phase 2: a failure, in the fast path and in reference mode; the same
    mug on the same drawer held still is stable."""
    import sapien
    art = drawer_scene.extras["heavy"]
    link = next(l for l in art.links if l.name == "drawer_0")
    point = np.asarray((link.entity_pose * sapien.Pose([-0.2, 0.0, 0.016])).p)
    hooks = drawer_scene.extras.setdefault("restore_hooks", [])
    hooks.append(_creeping_drawer(drawer_scene, -2e-4))
    try:
        labels = {}
        for name, cfg in (("fast", {}), ("reference", {"reference_mode": True})):
            env = make_env("placement", lib, cfg)
            labels[name] = env.run_trial(drawer_scene, env.make_trial(drawer_scene, point, lib.get("mug", 0), 0.0, 1.0))
    finally:
        hooks.pop()
        hold_joints(art, drawer_scene.meta["joint_qpos"], set_qpos=False)
    drawer_scene.restore()
    for name in ("fast", "reference"):
        assert labels[name].label is False and labels[name].reason == "phase2_moved", (name, labels[name])
    env = make_env("placement", lib)
    still = env.run_trial(drawer_scene, env.make_trial(drawer_scene, point, lib.get("mug", 0), 0.0, 1.0))
    assert still.label is True and still.meta["surface"] == "drawer_0", still


def test_reference_mode_runs_every_step(lib, table_scene):
    """reference_mode: a stable trial runs 1 + 2000 + 10000 steps (+1 for the resting-contact
    check); the fast path stops phase 2 once the scene sleeps, never in phase 1."""
    top = table_scene.extras["top_z"]
    ref = make_env("placement", lib, {"reference_mode": True})
    trial = ref.make_trial(table_scene, [-0.15, 0.0, top], lib.get("mug", 0), 0.4, 1.0)
    slow = ref.run_trial(table_scene, trial)
    fast = make_env("placement", lib).run_trial(table_scene, trial)
    assert slow.label is True and fast.label is True, (slow, fast)
    assert slow.meta["steps"] == 12002 and "asleep_at" not in slow.meta
    assert 2001 < fast.meta["asleep_at"] < 3000
    assert slow.meta["final_pose"]["p"] == pytest.approx(fast.meta["final_pose"]["p"], abs=1e-4)
