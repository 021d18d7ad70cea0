"""Pushing's "cannot stand up again" exit (sim_datagen/envs/upright.py): the geometric bound
holds for every upright pose, an item tilted past the tolerance with its centre of mass
high (on an edge) is never cut short and falls back upright, and a toppled bottle stops
early with the reference path's label."""

import math

import numpy as np
import pytest
import sapien

from o2o_core.geometry.rotations import quat_wxyz_to_matrix
from sim_datagen.envs import SceneInstance, make_env
from sim_datagen.envs.checks import rigid_component, tilt_cos
from sim_datagen.envs.pushing import _entity_collision_vertices
from sim_datagen.envs.upright import UprightBound
from sim_datagen.physics import entity_world_meshes

SPLIT = "train_cat_train_shape"


def _standing(env, item):
    scene = env.build_scene(np.random.default_rng(0), SPLIT, item=item, yaw=0.0, scale=1.0)
    assert isinstance(scene, SceneInstance), scene
    return scene


def _random_rotations(rng, count: int, max_tilt: float) -> list[np.ndarray]:
    """[3, 3] rotations whose z axis is within ``max_tilt`` radians of world z (any yaw)."""
    out = []
    for _ in range(count):
        yaw, azimuth, tilt = rng.uniform(0, 2 * np.pi), rng.uniform(0, 2 * np.pi), rng.uniform(0, max_tilt)
        axis = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        tilt_m = np.eye(3) + math.sin(tilt) * k + (1 - math.cos(tilt)) * k @ k
        yaw_m = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
        out.append(tilt_m @ yaw_m)
    return out


@pytest.mark.parametrize("category", ["bottle", "bowl", "mug"])
def test_no_upright_pose_puts_the_centre_of_mass_below_the_bound(lib, category):
    """Every pose in the upright cone has its centre of mass at least floor + penetration +
    margin above its lowest point; the bound is tight (some pose comes within 1 cm)."""
    env = make_env("pushing", lib)
    scene = _standing(env, lib.get(category, 0))
    entity = scene.extras["scene_entity"]
    vertices = _entity_collision_vertices(entity)
    q0 = np.asarray(entity.pose.q, dtype=np.float64)
    bound = UprightBound(entity, vertices, q0, env.config["min_up_cos"], penetration=0.0, margin=0.0)
    com = np.asarray(rigid_component(entity).cmass_local_pose.p, dtype=np.float64)
    start_tilt = math.acos(min(1.0, quat_wxyz_to_matrix(q0)[2, 2]))
    heights = []
    for rot in _random_rotations(np.random.default_rng(1), 3000, math.acos(env.config["min_up_cos"]) + start_tilt):
        heights.append(float(rot[2] @ com - (vertices @ rot.T)[:, 2].min()))
    assert min(heights) >= bound.floor - 1e-9
    assert min(heights) - bound.floor < 0.01


def test_an_item_on_its_edge_past_the_tolerance_falls_back_and_is_never_cut_short(lib):
    """A box tipped 10 deg onto its bottom edge (past the 2.56 deg tolerance, centre of mass
    higher than standing) falls back upright; the exit must not fire on the way, as one
    that looked at the tilt alone would."""
    env = make_env("pushing", lib)
    scene = _standing(env, lib.get("box", 0))
    sim, target = env.trial_scene(scene)
    q0 = np.asarray(target.pose.q, dtype=np.float64)
    vertices = _entity_collision_vertices(target)
    tip = sapien.Pose(q=[math.cos(math.radians(5)), 0.0, math.sin(math.radians(5)), 0.0])   # 10 deg about y
    pose = target.pose * tip
    lowest = float((vertices @ quat_wxyz_to_matrix(pose.q).T)[:, 2].min() + pose.p[2])
    target.set_pose(sapien.Pose(np.asarray(pose.p) - [0.0, 0.0, lowest - 1e-3], pose.q))   # on its edge, 1 mm up
    bound = UprightBound(target, vertices, q0, env.config["min_up_cos"])
    assert tilt_cos(q0, target.pose.q) < env.config["min_up_cos"]
    fired = []
    for _ in range(1500):
        sim.step()
        fired.append(bound.cannot_return())
    assert not any(fired)
    assert tilt_cos(q0, target.pose.q) >= env.config["min_up_cos"], "the box did not fall back upright"


def test_a_toppled_bottle_stops_early_with_the_reference_label(lib):
    """Pushed near its top, a tall bottle falls over: the generator stops once it lies too
    low to stand up again, with the label of the reference path (which runs the full rest
    rule) and of the path without the exit."""
    outs = {}
    for name, config in {"fast": {}, "no_exit": {"upright_exit": False},
                         "reference": {"reference_mode": True, "use_sleep": False}}.items():
        env = make_env("pushing", lib, config)
        scene = _standing(env, lib.get("bottle", 0))
        meshes = [m for m, _ in entity_world_meshes(scene.extras["scene_entity"])]
        point = [min(m.bounds[0][0] for m in meshes), 0.0, 0.9 * max(m.bounds[1][2] for m in meshes)]
        outs[name] = env.run_trial(scene, env.make_trial(scene, point, lib.get("can", 0), 0.0, 1.0))
    assert outs["fast"].meta.get("early_exit") == "cannot_return_upright", outs["fast"].meta
    assert outs["fast"].meta["steps"] < outs["no_exit"].meta["steps"]
    assert outs["fast"].label is outs["no_exit"].label is outs["reference"].label is False
    assert outs["fast"].reason == outs["no_exit"].reason == outs["reference"].reason == "toppled"
