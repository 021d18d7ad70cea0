"""PLY read/write round trips (binary and ASCII, meshes) and the heatmap PNG."""

import numpy as np
import pytest

from o2o_core.io import heat_colors, read_ply, render_heatmap_png, write_ply


def test_binary_round_trip_with_fields(tmp_path):
    gen = np.random.default_rng(0)
    xyz = gen.normal(size=(100, 3)).astype(np.float32)
    normals = gen.normal(size=(100, 3)).astype(np.float32)
    heat = gen.random(100).astype(np.float32)
    write_ply(tmp_path / "a.ply", xyz, normals=normals, colors=heat_colors(heat), fields={"affordance": heat})
    cloud = read_ply(tmp_path / "a.ply")
    np.testing.assert_array_equal(cloud.xyz, xyz)
    np.testing.assert_array_equal(cloud.normals, normals)
    np.testing.assert_array_equal(cloud.colors, heat_colors(heat))
    np.testing.assert_array_equal(cloud.fields["affordance"], heat)


def test_ascii_and_mesh_ply(tmp_path):
    text = ("ply\nformat ascii 1.0\ncomment hi\nelement vertex 3\nproperty float x\nproperty float y\n"
            "property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
            "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
            "0 0 0 255 0 0\n1 0 0 0 255 0\n0 1 0.5 0 0 255\n3 0 1 2\n")
    (tmp_path / "m.ply").write_text(text)
    cloud = read_ply(tmp_path / "m.ply")
    np.testing.assert_allclose(cloud.xyz, [[0, 0, 0], [1, 0, 0], [0, 1, 0.5]])
    assert cloud.colors.tolist() == [[255, 0, 0], [0, 255, 0], [0, 0, 255]] and cloud.normals is None


def test_binary_mesh_with_faces_first(tmp_path):
    import struct

    header = ("ply\nformat binary_little_endian 1.0\nelement face 1\nproperty list uchar int vertex_indices\n"
              "element vertex 2\nproperty double x\nproperty double y\nproperty double z\nend_header\n")
    body = struct.pack("<Biii", 3, 0, 1, 1) + struct.pack("<6d", 1, 2, 3, 4, 5, 6)
    (tmp_path / "f.ply").write_bytes(header.encode() + body)
    np.testing.assert_allclose(read_ply(tmp_path / "f.ply").xyz, [[1, 2, 3], [4, 5, 6]])


def test_bad_ply_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_ply(tmp_path / "missing.ply")
    (tmp_path / "x.ply").write_text("hello\n")
    with pytest.raises(ValueError, match="not a PLY"):
        read_ply(tmp_path / "x.ply")
    (tmp_path / "y.ply").write_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n")
    with pytest.raises(ValueError, match="x, y, z"):
        read_ply(tmp_path / "y.ply")
    (tmp_path / "z.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 5\n"
                                     b"property float x\nproperty float y\nproperty float z\nend_header\n\0\0")
    with pytest.raises(ValueError, match="ends inside"):
        read_ply(tmp_path / "z.ply")
    with pytest.raises(ValueError):
        write_ply(tmp_path / "w.ply", np.zeros((3, 2)))
    with pytest.raises(ValueError):
        write_ply(tmp_path / "w.ply", np.zeros((3, 3)), fields={"bad name": np.zeros(3)})


def test_heatmap_png(tmp_path):
    from PIL import Image

    gen = np.random.default_rng(1)
    xyz = gen.random((400, 3)).astype(np.float32)
    path = render_heatmap_png(tmp_path / "h.png", xyz, gen.random(400), marks=xyz[:3], title="t", size_px=600)
    img = Image.open(path)
    assert img.format == "PNG" and img.size == (600, 300)
    assert len(np.unique(np.asarray(img.convert("RGB")).reshape(-1, 3), axis=0)) > 20
    with pytest.raises(ValueError):
        render_heatmap_png(tmp_path / "bad.png", xyz, np.zeros(3))
