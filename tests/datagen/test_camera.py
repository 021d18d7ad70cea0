"""Camera geometry on a known box scene (sim_datagen.camera), and the two-backend agreement."""

import numpy as np
import pytest
import trimesh

from sim_datagen.camera import Camera, cambase_from_cam2world, pose_from_spherical
from sim_datagen.camera.downsample import farthest_point_indices
from sim_datagen.camera.render_sapien import vulkan_unavailable_reason

BOX = 0.4   # cube edge, bottom on the ground, centred at the origin in x/y


def _scene():
    ground = trimesh.creation.box((6.0, 6.0, 0.02))
    ground.apply_translation((0, 0, -0.01))            # top face at z = 0
    box = trimesh.creation.box((BOX, BOX, BOX))
    box.apply_translation((0, 0, BOX / 2))
    return [(ground, 0), (box, 1)]


def test_front_view_depth_normals_and_cambase():
    cam = Camera(width=64, height=64)
    pose = pose_from_spherical((0, 0, BOX / 2), 4.0, azimuth=0.0, altitude=0.0)
    image = cam.render(_scene(), pose)
    centre = image.depth[31:33, 31:33]
    np.testing.assert_allclose(centre, 4.0 - BOX / 2, atol=1e-5)   # front face at x = 0.2
    assert (image.label[31:33, 31:33] == 1).all()
    np.testing.assert_allclose(image.normals[31, 31], (1, 0, 0), atol=1e-6)  # world +x, towards camera
    assert image.depth[0, 0] == 0 and image.label[0, 0] == -1               # sky above the horizon
    scan = cam.scan(_scene(), pose, n_points=500, rng=np.random.default_rng(0))
    # cambase: the camera looks along world -x, so cambase x = world -x and y = z × x = world -y
    np.testing.assert_allclose(scan.cambase2world[:3, :3], np.diag([-1, -1, 1]), atol=1e-9)
    on_front = (scan.label == 1) & (np.abs(scan.xyz[:, 0] - 3.8) < 1e-4)
    assert on_front.sum() > 50
    np.testing.assert_allclose(scan.normals[on_front], np.tile([-1, 0, 0], (on_front.sum(), 1)), atol=1e-5)
    assert scan.xyz.dtype == np.float32 and scan.xyz.shape == (500, 3) and scan.pixel.shape == (500, 2)


def test_random_view_points_lie_on_the_surfaces_with_labels():
    cam = Camera(width=160, height=160)
    rng = np.random.default_rng(3)
    pose = cam.sample_pose(rng, look_at=(0, 0, 0))
    assert np.deg2rad(30) <= pose.altitude <= np.deg2rad(60)
    np.testing.assert_allclose(np.linalg.norm(pose.cam2world[:3, 3]), 4.0)
    scan = cam.scan(_scene(), pose, n_points=2000, rng=rng)
    world = scan.to_world(scan.xyz)
    np.testing.assert_allclose(scan.from_world(world), scan.xyz, atol=1e-5)
    box_pts, ground_pts = world[scan.label == 1], world[scan.label == 0]
    assert len(box_pts) > 30 and len(ground_pts) > 300
    np.testing.assert_allclose(ground_pts[:, 2], 0.0, atol=1e-5)
    inside = (np.abs(box_pts[:, :2]) <= BOX / 2 + 1e-4).all(1) & (box_pts[:, 2] >= -1e-5) & (box_pts[:, 2] <= BOX + 1e-4)
    assert inside.all()
    # normals are unit, face the camera (cambase origin) and are up on the ground and the box top
    np.testing.assert_allclose(np.linalg.norm(scan.normals, axis=1), 1.0, atol=1e-5)
    assert (np.einsum("ij,ij->i", scan.normals, -scan.xyz) > 0).all()
    top = (scan.label == 1) & (np.abs(world[:, 2] - BOX) < 1e-4)
    assert top.sum() > 10 and (scan.normals[top][:, 2] > 0.999).all()
    assert (scan.normals[scan.label == 0][:, 2] > 0.999).all()
    # cambase: z up, x the horizontal projection of the optical axis
    forward = pose.cam2world[:3, 0]
    x = scan.cambase2world[:3, 0]
    np.testing.assert_allclose(x, forward * [1, 1, 0] / np.linalg.norm(forward[:2]), atol=1e-9)
    np.testing.assert_allclose(scan.cambase2world[:3, 2], (0, 0, 1))
    np.testing.assert_allclose(cambase_from_cam2world(pose.cam2world), scan.cambase2world)


def test_farthest_point_sampling_is_spread_seeded_and_exact_size():
    rng = np.random.default_rng(0)
    xyz = rng.random((5000, 3))
    a = farthest_point_indices(xyz, 200, np.random.default_rng(1))
    b = farthest_point_indices(xyz, 200, np.random.default_rng(1))
    np.testing.assert_array_equal(a, b)
    assert len(np.unique(a)) == 200
    rand = rng.choice(5000, 200, replace=False)
    def min_gap(idx):
        d = np.linalg.norm(xyz[idx, None] - xyz[None, idx], axis=-1) + np.eye(len(idx)) * 9
        return d.min()
    assert min_gap(a) > 2 * min_gap(rand)
    for method in ("open3d", "ops"):
        other = farthest_point_indices(xyz, 200, np.random.default_rng(1), method=method)
        assert len(np.unique(other)) == 200 and min_gap(other) > 2 * min_gap(rand)
    with pytest.raises(ValueError, match="FPS method"):
        farthest_point_indices(xyz, 200, rng, method="random")
    small = farthest_point_indices(xyz[:10], 25, rng)
    assert small.shape == (25,) and set(small[:10]) == set(range(10))


def test_bad_input():
    with pytest.raises(ValueError, match="backend"):
        Camera(backend="blender")
    with pytest.raises(ValueError, match="near"):
        Camera(near=5, far=1)
    cam = Camera(width=32, height=32)
    pose = pose_from_spherical((0, 0, 0), 4.0, 0.0, np.deg2rad(45))
    with pytest.raises(ValueError, match="sees no mesh"):
        cam.scan([], pose, n_points=10)


def _project_lavapipe() -> bool:
    """`make setup-vulkan` installed the software Vulkan driver into this checkout."""
    from sim_datagen.camera.lavapipe import vulkan_dir

    return (vulkan_dir() / "env.json").is_file()


def _require_vulkan():
    """Skip without any Vulkan device; fail when the project's lavapipe is installed but broken."""
    reason = vulkan_unavailable_reason()
    if reason is not None:
        if _project_lavapipe():
            pytest.fail(f"make setup-vulkan installed lavapipe, but SAPIEN cannot use it: {reason}")
        pytest.skip(reason)


def test_project_lavapipe_works_without_the_shell_environment():
    """`o2o datagen --camera sapien` from a plain shell: sim_datagen finds .vulkan/ itself."""
    import os
    import subprocess
    import sys

    if not _project_lavapipe():
        pytest.skip("no project lavapipe (`make setup-vulkan` installs it where no GPU driver exists)")
    env = {k: v for k, v in os.environ.items() if k not in ("VK_ICD_FILENAMES", "LD_LIBRARY_PATH")}
    code = ("from sim_datagen.camera.render_sapien import vulkan_unavailable_reason as r; "
            "import os; print(r(), os.environ['VK_ICD_FILENAMES'])")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr
    reason, icd = out.stdout.split()
    assert reason == "None" and icd.endswith("lvp_icd.json")


def test_sapien_and_open3d_backends_agree():
    _require_vulkan()
    rng = np.random.default_rng(5)
    meshes = _scene() + [(trimesh.creation.icosphere(subdivisions=3, radius=0.15).apply_translation((0.4, 0.3, 0.15)), 3)]
    for _ in range(3):
        cam_o3d, cam_sapien = Camera("open3d"), Camera("sapien")
        pose = cam_o3d.sample_pose(rng, (0, 0, 0.2))
        a, b = cam_o3d.render(meshes, pose), cam_sapien.render(meshes, pose)
        both = a.valid & b.valid
        assert abs(int(a.valid.sum()) - int(b.valid.sum())) <= 0.01 * a.valid.sum()
        assert (a.valid != b.valid).sum() <= 0.01 * a.valid.sum()
        assert np.median(np.abs(a.depth[both] - b.depth[both])) < 1e-3
