"""Mesh files -> the acting object's cloud: area-weighted sampling, pose convention, errors."""

import numpy as np
import pytest

from o2o_core.geometry.frames import transform_from_xyz_rpy
from o2o_core.geometry.surface import SurfaceSampler
from o2o_core.io.mesh import MeshSurface, mesh_cloud, read_mesh_triangles


def test_samples_follow_the_area_and_lie_on_the_triangles():
    # two triangles in z = 0: the second has 3x the area of the first
    tris = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[2, 0, 0], [5, 0, 0], [2, 1, 0]]], float)
    pts = SurfaceSampler(tris).sample(40000, np.random.default_rng(0))
    in_second = pts[:, 0] >= 2
    assert in_second.mean() == pytest.approx(0.75, abs=0.01)
    first, second = pts[~in_second], pts[in_second]
    assert (first[:, 0] + first[:, 1] <= 1 + 1e-9).all()                  # inside triangle 1
    assert ((second[:, 0] - 2) / 3 + second[:, 1] <= 1 + 1e-9).all()      # inside triangle 2
    assert np.allclose(pts[:, 2], 0)
    # uniform within a triangle: the centroid of the samples is the triangle's centroid
    assert first[:, :2].mean(0) == pytest.approx([1 / 3, 1 / 3], abs=0.01)


def test_sampler_rejects_bad_triangles():
    with pytest.raises(ValueError, match="shape"):
        SurfaceSampler(np.zeros((0, 3, 3)))
    with pytest.raises(ValueError, match="zero area"):
        SurfaceSampler(np.zeros((2, 3, 3)))
    with pytest.raises(ValueError, match="positive"):
        SurfaceSampler(np.eye(3)[None]).sample(0, np.random.default_rng(0))


def test_mesh_scale_pose_and_seed(tmp_path):
    import trimesh

    path = tmp_path / "bar.stl"
    trimesh.creation.box(extents=(0.4, 0.1, 0.02)).export(path)
    raw = read_mesh_triangles(path)
    assert raw.shape[1:] == (3, 3) and np.ptp(raw.reshape(-1, 3), axis=0) == pytest.approx([0.4, 0.1, 0.02])
    # yaw 90 deg turns the long side from x to y; the scale applies before the pose
    frame = [1.0, 2.0, 3.0, 0.0, 0.0, np.pi / 2]
    surface = MeshSurface(path, scale=0.5, frame=frame)
    assert surface.size == pytest.approx([0.05, 0.2, 0.01])
    cloud = surface.cloud(500)
    assert cloud.dtype == np.float32 and cloud.shape == (500, 3)
    assert ((cloud.max(0) + cloud.min(0)) / 2) == pytest.approx([1.0, 2.0, 3.0], abs=1e-3)
    # the convention: a vertex v becomes R (s v) + t, the same as transform_from_xyz_rpy
    pose = transform_from_xyz_rpy(frame)
    unposed = MeshSurface(path, scale=0.5).cloud(500)
    np.testing.assert_allclose(cloud, unposed @ pose[:3, :3].T + pose[:3, 3], atol=1e-5)
    assert np.array_equal(cloud, mesh_cloud(path, 500, 0.5, frame))          # seeded: same points
    assert not np.array_equal(cloud, surface.cloud(500, seed=1))


@pytest.mark.parametrize("make, fragment", [
    (lambda p: None, "no such mesh file"),
    (lambda p: p.with_suffix(".obj").write_text("garbage\n"), "no triangles"),
    (lambda p: p.with_suffix(".txt").write_text("v 0 0 0\n"), "unsupported mesh file ending"),
])
def test_bad_files_name_the_problem(tmp_path, make, fragment):
    base = tmp_path / "m"
    make(base)
    path = next(iter(tmp_path.iterdir()), base.with_suffix(".obj"))
    with pytest.raises((ValueError, FileNotFoundError), match=fragment):
        MeshSurface(path)


def test_bad_scale_and_frame():
    with pytest.raises(ValueError, match="positive"):
        MeshSurface("unused.obj", scale=0.0)
    with pytest.raises(ValueError, match="6 finite numbers"):
        MeshSurface("unused.obj", frame=[0, 0, 0])
