"""Shared pieces of the task environments: pose checks, the acting cloud, the start pose, the registry."""

import numpy as np
import pytest

from o2o_core.geometry.boxes import box_center_and_size
from o2o_core.geometry.rotations import quat_wxyz_to_matrix, yaw_of_quat_wxyz, yaw_to_quat_wxyz
from o2o_core.tasks import get_task
from sim_datagen.envs import TASK_ENVS, make_env
from sim_datagen.envs.acting import acting_cloud, cambase_box, start_root_pose
from sim_datagen.envs.checks import rotation_angle_deg, tilt_cos


def _cambase(azimuth: float) -> np.ndarray:
    """A cambase2world with the camera at some place, forward axis at ``azimuth``."""
    m = np.eye(4)
    m[:3, :3] = quat_wxyz_to_matrix(yaw_to_quat_wxyz(azimuth))
    m[:3, 3] = [-3.0, 1.0, 2.5]
    return m


def test_rotation_angle_is_exact_for_small_and_large_angles():
    for deg in (0.0, 0.01, 1.0, 5.0, 90.0, 179.0):
        assert rotation_angle_deg(yaw_to_quat_wxyz(0.3), yaw_to_quat_wxyz(0.3 + np.radians(deg))) == pytest.approx(deg, abs=1e-6)
    q = np.float32([0.70710677, 0.0, 0.0, 0.70710677])
    assert rotation_angle_deg(q, q) < 1e-6            # float32 copies: no spurious 0.04 deg
    assert rotation_angle_deg(q, -q) < 1e-6            # q and -q are the same rotation
    assert yaw_of_quat_wxyz(yaw_to_quat_wxyz(1.2)) == pytest.approx(1.2)
    tipped = np.array([np.cos(0.25), np.sin(0.25), 0.0, 0.0])   # 30 deg about x
    assert tilt_cos(yaw_to_quat_wxyz(0.0), tipped) == pytest.approx(np.cos(0.5))


def test_make_env_names_and_options(lib):
    assert set(TASK_ENVS) == {"placement", "fitting", "pushing", "stacking"}
    for task in TASK_ENVS:
        env = make_env(task, lib)
        assert env.task == task and env.rebuild_per_trial is False
    with pytest.raises(ValueError, match="unknown task"):
        make_env("juggling", lib)
    with pytest.raises(ValueError, match="unknown placement env option"):
        make_env("placement", lib, {"phase_one_steps": 3})
    env = make_env("placement", lib, {"phase1_steps": 7, "object_points": 64})
    assert env.config["phase1_steps"] == 7
    env.rebuild_per_trial = True
    assert env.config["rebuild_per_trial"] is True


def test_acting_cloud_is_cambase_box_centred_and_oriented(lib):
    box = lib.get("box", 2)                           # flat box: clearly not rotation-symmetric
    c2w = _cambase(0.7)
    rng = np.random.default_rng(0)
    cloud = acting_cloud(box, 0.7, 1.3, c2w, 500, rng)
    assert cloud.shape == (500, 3) and cloud.dtype == np.float32
    centre, size = box_center_and_size(cloud)
    assert np.abs(centre).max() < 1e-6
    # yaw equal to the camera's azimuth: in cambase the box is axis-aligned as in the object frame
    assert size == pytest.approx(box.size * 1.3, abs=0.01)
    # every sample lies on a face of the (single convex) box
    on_face = (np.abs(cloud) / (size / 2)).max(axis=1)
    assert on_face == pytest.approx(np.ones(500), abs=1e-5)
    # the same generator state gives the same cloud
    assert np.array_equal(acting_cloud(box, 0.7, 1.3, c2w, 500, np.random.default_rng(3)),
                          acting_cloud(box, 0.7, 1.3, c2w, 500, np.random.default_rng(3)))
    turned = acting_cloud(box, 0.7 + np.pi / 2, 1.0, c2w, 500, rng)
    assert box_center_and_size(turned)[1] == pytest.approx(box.size[[1, 0, 2]], abs=0.01)
    with pytest.raises(ValueError, match="positive"):
        acting_cloud(box, 0.0, 1.0, c2w, 0, rng)


@pytest.mark.parametrize("task", ["placement", "pushing"])
def test_start_pose_puts_the_cambase_box_centre_at_p_plus_offset(lib, task):
    asset, yaw, scale = lib.get("kettle", 0), 2.0, 0.9
    c2w = _cambase(-1.1)
    point = np.array([0.2, -0.1, 0.6])
    pos, quat = start_root_pose(get_task(task), asset, yaw, scale, point, c2w)
    verts = np.concatenate([p.vertices for p in asset.collision_parts]) * scale
    world = verts @ quat_wxyz_to_matrix(quat).T + pos
    cb = (world - c2w[:3, 3]) @ c2w[:3, :3]
    centre, size = box_center_and_size(cb)
    point_cb = c2w[:3, :3].T @ (point - c2w[:3, 3])
    assert centre == pytest.approx(get_task(task).start_center(point_cb, size), abs=1e-6)
    assert size == pytest.approx(cambase_box(asset, yaw, scale, c2w)[1], abs=1e-9)


def test_make_trial_rejects_bad_input(lib):
    env = make_env("placement", lib)
    mug = lib.get("mug", 0)
    with pytest.raises(ValueError, match="point_world"):
        env.make_trial(None, [0.0, 1.0], mug, 0.0, 1.0)
    with pytest.raises(ValueError, match="scale"):
        env.make_trial(None, [0.0, 0.0, 0.5], mug, 0.0, -1.0)
    with pytest.raises(ValueError, match="4x4"):
        env.make_trial(None, [0.0, 0.0, 0.5], mug, 0.0, 1.0, cambase2world=np.eye(3))
    with pytest.raises(ValueError, match="unknown split"):
        env.build_scene(np.random.default_rng(0), "train")
