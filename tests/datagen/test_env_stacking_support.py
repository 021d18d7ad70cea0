"""Stacking's support rule: a scene counts only when its scene object needs the acting object.

Hand-built borderline scenes (``build_scene(..., item_pose=)`` spawns the scene object at a
fixed pose instead of dropping it): a can leaning on a box with its foot on the ground falls
without the box (kept); a box lying on the ground with one edge on a 3 mm chip, and a can
standing inside a pot on its 4 mm bottom, stay within the scene-object tolerances without the
acting object (rejected: every trial that leaves them alone would succeed).  Each scene is
also built with the rule switched off, where it stands, so the rejections are the rule's.
"""

import numpy as np
import pytest

from o2o_core.geometry.rotations import quat_wxyz_to_matrix
from sim_datagen.envs import SceneInstance, make_env
from sim_datagen.envs.acting import collision_vertices

SPLIT = "train_cat_train_shape"


@pytest.fixture(scope="module")
def env(lib):
    return make_env("stacking", lib)


@pytest.fixture(scope="module")
def env_without_rule(lib):
    return make_env("stacking", lib, {"require_support": False})


def _quat_about_y(angle: float) -> list[float]:
    return [float(np.cos(angle / 2)), 0.0, float(np.sin(angle / 2)), 0.0]


def leaning_can(lib):
    """A can (0.143 m tall) tilted 35 deg, its lowest rim point 3 mm above the ground and its
    top rim 2 mm from the side face of a 0.22 m box: past its tipping angle (tan 35 > 2r/h) it
    comes to rest leaning on the box with its foot on the ground."""
    acting, item = lib.get("box", 0), lib.get("can", 1)
    face = collision_vertices(acting, 1.0)[:, 0].min()
    q = _quat_about_y(np.radians(35.0))
    tilted = collision_vertices(item, 1.0) @ quat_wxyz_to_matrix(q).T
    position = [face - 2e-3 - tilted[:, 0].max(), 0.0, 3e-3 - tilted[:, 2].min()]
    return dict(acting=acting, item=item, acting_scale=1.0, item_pose=(position, q))


def box_on_a_chip(lib):
    """A box (0.20 x 0.17 x 0.10 m) lying flat on the ground with one end on a 3 mm high chip
    (a box scaled to 0.010 x 0.017 x 0.003 m), half of the chip under it: without the chip
    it drops 3 mm and turns under a degree, inside the 5 mm / 5 deg tolerances."""
    acting, item, scale = lib.get("box", 2), lib.get("box", 1), 0.06
    chip, flat = collision_vertices(acting, scale), collision_vertices(item, 1.0)
    edge = (chip[:, 0].max() + chip[:, 0].min()) / 2
    position = [edge - flat[:, 0].min(), 0.0, chip[:, 2].max() + 1e-3]
    return dict(acting=acting, item=item, acting_scale=scale, item_pose=(position, [1.0, 0.0, 0.0, 0.0]))


def can_in_a_pot(lib):
    """A can standing on a pot's 4 mm thick bottom: generated scenes rejected by the rule are
    of this kind (the scene object fell into an open container)."""
    return dict(acting=lib.get("pot", 246), item=lib.get("can", 261), acting_scale=1.0,
                item_pose=([0.0, 0.0, 5.5e-3], [1.0, 0.0, 0.0, 0.0]))


def _build(env, case):
    return env.build_scene(np.random.default_rng(0), SPLIT, acting_yaw=0.0, item_scale=1.0, **case)


def test_a_scene_object_leaning_on_the_acting_object_is_kept(env, lib):
    scene = _build(env, leaning_can(lib))
    assert isinstance(scene, SceneInstance), scene
    tilt = np.degrees(np.arccos(quat_wxyz_to_matrix(scene.meta["scene_pose"]["q"])[2, 2]))
    assert scene.meta["scene_pose"]["p"][2] < 0.03 and tilt > 20        # foot on the ground, leaning
    assert scene.meta["support"]["reason"] in {"scene_moved", "scene_rotated"}
    # far from the stack the released can falls: a negative, as a stack's far trials should be
    centre = env.stacked_centre(scene)
    far = env.run_trial(scene, env.trial_at_point(scene, [centre[0] + 0.4, centre[1], 0.0]))
    assert far.label is False and far.reason.startswith("scene_"), far


@pytest.mark.parametrize("case", [box_on_a_chip, can_in_a_pot])
def test_a_scene_object_standing_by_itself_is_rejected(env, env_without_rule, lib, case):
    rejected = _build(env, case(lib))
    assert not rejected and rejected.reason == "scene_stands_alone", rejected
    # without the rule the same scene builds, and a trial far from the stack succeeds: the
    # free positive the rule keeps out of the data
    kept = _build(env_without_rule, case(lib))
    assert isinstance(kept, SceneInstance), kept
    centre = env_without_rule.stacked_centre(kept)
    far = env_without_rule.run_trial(kept, env_without_rule.trial_at_point(kept, [centre[0] + 0.4, centre[1], 0.0]))
    assert far.label is True, far


def test_support_check_uses_the_trial_tolerances(env, lib):
    """A chip's 3 mm drop passes at the default 5 mm tolerance and fails at 1 mm: the check
    reads the scene-object tolerances of the success criterion, not its own."""
    strict = make_env("stacking", lib, {"scene_max_move": 1e-3})
    scene = _build(strict, box_on_a_chip(lib))
    assert isinstance(scene, SceneInstance), scene
    assert scene.meta["support"]["reason"] == "scene_moved"
    assert not _build(env, box_on_a_chip(lib))
