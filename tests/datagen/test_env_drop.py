"""The drop test on hand-built scenes: slow creep, the resting surface, sleeping."""

import numpy as np
import pytest
import sapien

from sim_datagen.envs.checks import rigid_component
from sim_datagen.envs.drop import DROP_DEFAULTS, drop_test, trial_sleeping
from sim_datagen.physics import apply_paper_settings, load_item, make_scene

CONFIG = {**DROP_DEFAULTS, "use_sleep": True, "reference_mode": False}


def _slippery_slab_with_mug(lib, speed):
    """A frictionless static slab and a frictionless mug resting on it, sliding at ``speed`` m/s."""
    scene = make_scene(ground=False)
    sapien.physx.set_default_material(0.0, 0.0, 0.0)
    try:
        builder = scene.create_actor_builder()
        builder.add_box_collision(sapien.Pose([0, 0, -0.05]), [1.0, 1.0, 0.05])
        builder.build_static(name="slab")
        mug = load_item(scene, lib.get("mug", 0), sapien.Pose([0.0, 0.0, 1e-4]))
    finally:
        apply_paper_settings()
    mug.set_name("acting")
    for _ in range(50):                    # let it come to rest on the slab
        scene.step()
    rigid_component(mug).set_linear_velocity([speed, 0.0, 0.0])
    return scene, mug


@pytest.mark.parametrize("config, label", [
    ({}, False),                                        # fast path: the creep keeps the mug awake
    ({"reference_mode": True}, False),                  # reference: nothing sleeps
    ({"acting_sleep_threshold": 0.005}, True),          # PhysX's default threshold freezes the creep
])
def test_an_object_creeping_at_two_millimetres_per_second_fails(lib, config, label):
    """A frictionless mug sliding at 2 mm/s passes 5 mm of drift 2.5 s into phase 1: a failure.
    With PhysX's default sleep threshold (0.005, ~0.1 m/s) it falls asleep 200 steps after
    it starts sliding, 0.8 mm on, and the creep stops: the shortcut the fast path must not
    take (its threshold, 1e-6, keeps bodies faster than ~1.4 mm/s awake)."""
    scene, mug = _slippery_slab_with_mug(lib, 2e-3)
    cfg = {**CONFIG, **config}
    with trial_sleeping(scene, mug, cfg):
        ok, reason, info = drop_test(scene, mug, cfg, min_z=-0.5, target="slab")
    assert ok is label, (reason, info)
    if not label:
        assert reason == "phase1_drift"
    # reference mode put every sleep threshold back on exit
    assert rigid_component(mug).get_sleep_threshold() == pytest.approx(cfg["acting_sleep_threshold"]
                                                                      if not cfg["reference_mode"] else 0.005)


def test_a_resting_object_must_touch_the_target_surface(lib):
    scene, mug = _slippery_slab_with_mug(lib, 0.0)
    with trial_sleeping(scene, mug, CONFIG):
        assert drop_test(scene, mug, CONFIG, min_z=-0.5, target="slab")[:2] == (True, "stable")
    scene, mug = _slippery_slab_with_mug(lib, 0.0)
    with trial_sleeping(scene, mug, CONFIG):
        ok, reason, info = drop_test(scene, mug, CONFIG, min_z=-0.5, target="table")
    assert (ok, reason) == (False, "off_surface") and info["resting_on"] == ["slab"]


def test_a_drift_past_the_threshold_between_two_sleep_checks_fails_at_the_same_step(lib):
    """The fast path checks every awake step; the all-asleep test runs every 10 steps.  A mug
    crossing 5 mm of drift fails at the same step as with every shortcut off."""
    steps = {}
    for name, cfg in (("fast", CONFIG), ("every-step", {**CONFIG, "use_sleep": False})):
        scene, mug = _slippery_slab_with_mug(lib, 2.3e-3)
        with trial_sleeping(scene, mug, cfg):
            ok, reason, info = drop_test(scene, mug, cfg, min_z=-0.5, target="slab")
        assert (ok, reason) == (False, "phase1_drift")
        steps[name] = info["steps"]
    assert steps["fast"] == steps["every-step"] and steps["fast"] % 10 != 0, steps


def test_a_scene_asleep_in_phase_1_steps_on_unchecked_to_the_same_end(lib):
    """Everything asleep in phase 1: the rest of phase 1 runs without checks, phase 2 stops at
    its first sleep check; same label and final pose as every step checked to the end."""
    out = {}
    for name, cfg in (("fast", CONFIG), ("every-step", {**CONFIG, "use_sleep": False})):
        scene, mug = _slippery_slab_with_mug(lib, 0.0)
        with trial_sleeping(scene, mug, cfg):
            out[name] = drop_test(scene, mug, cfg, min_z=-0.5, target="slab") + (np.asarray(mug.pose.p),)
    fast, full = out["fast"], out["every-step"]
    assert fast[:2] == full[:2] == (True, "stable")
    assert fast[2]["asleep_in_phase1_at"] < 2001 and fast[2]["asleep_at"] == 2011
    assert full[2]["steps"] == 12002 and fast[2]["steps"] == 2012
    assert fast[3] == pytest.approx(full[3], abs=1e-7)


@pytest.mark.parametrize("config, label", [
    ({}, False),                                        # pose-based sleep: 0.02 mm per 200 steps is motion
    ({"reference_mode": True}, False),
    ({"acting_sleep_threshold": 0.005}, True),          # PhysX's default velocity threshold freezes it
])
def test_a_creep_of_a_tenth_of_a_millimetre_per_second_fails_in_phase_2(lib, config, label):
    """0.4 mm in phase 1 (allowed), 1e-4 m one second into phase 2: a failure.  The pose-based
    sleep sees 20 um per 200 steps as motion and keeps the mug awake."""
    scene, mug = _slippery_slab_with_mug(lib, 1e-4)
    cfg = {**CONFIG, **config}
    with trial_sleeping(scene, mug, cfg):
        ok, reason, info = drop_test(scene, mug, cfg, min_z=-0.5, target="slab")
    assert ok is label, (reason, info)
    if not label:
        assert reason == "phase2_moved"
