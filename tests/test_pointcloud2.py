"""Unit tests of the numpy PointCloud2 codec (o2o_afford_ros/pointcloud2.py).

Modelled on sensor_msgs_py's test_point_cloud2.py: clouds are built by hand (struct-level
bytes with numpy) so each layout case - padding, organized rows, endianness, float64,
malformed sizes - is checked against an independent encoding, not against our writer.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from o2o_afford_ros import pointcloud2 as pc2


def _field(name, offset, datatype=pc2.FLOAT32, count=1):
    return SimpleNamespace(name=name, offset=offset, datatype=datatype, count=count)


def _cloud(points: np.ndarray, fields, height=1, row_pad=0, bigendian=False):
    """Hand-made cloud: ``points`` structured [N] already laid out per ``fields``."""
    n = points.shape[0]
    width = n // height
    point_step = points.dtype.itemsize
    rows = points.view(np.uint8).reshape(height, width * point_step)
    if row_pad:
        rows = np.concatenate([rows, np.full((height, row_pad), 0xAB, np.uint8)], axis=1)
    return SimpleNamespace(height=height, width=width, fields=fields, is_bigendian=bigendian,
                           point_step=point_step, row_step=width * point_step + row_pad,
                           data=rows.tobytes(), is_dense=False)


def _xyz_points(xyz, order="<", ftype="f4", pad=0, extra=()):
    names = ["x", "y", "z", *extra]
    size = np.dtype(ftype).itemsize
    dtype = np.dtype({"names": names, "formats": [order + ftype] * len(names),
                      "offsets": [i * size for i in range(len(names))],
                      "itemsize": size * len(names) + pad})
    pts = np.zeros(xyz.shape[0], dtype)
    for j, c in enumerate("xyz"):
        pts[c] = xyz[:, j]
    datatype = pc2.FLOAT32 if ftype == "f4" else pc2.FLOAT64
    fields = [_field(nm, i * size, datatype) for i, nm in enumerate(names)]
    return pts, fields


@pytest.fixture
def xyz():
    return np.random.default_rng(0).normal(size=(12, 3)).astype(np.float32)


def test_packed_cloud_is_a_zero_copy_view(xyz):
    pts, fields = _xyz_points(xyz)
    cloud = _cloud(pts, fields)
    view = pc2.read_points(cloud)
    assert np.shares_memory(view, np.frombuffer(cloud.data, np.uint8))
    out, valid = pc2.read_xyz(cloud)
    np.testing.assert_array_equal(out, xyz)
    assert valid.all() and out.dtype == np.float32


@pytest.mark.parametrize("pad", [0, 4, 13])
def test_point_step_padding(xyz, pad):
    pts, fields = _xyz_points(xyz, pad=pad, extra=("intensity",))
    pts["intensity"] = np.arange(len(xyz))
    cloud = _cloud(pts, fields)
    out = pc2.read_points_numpy(cloud, ["x", "y", "z", "intensity"])
    np.testing.assert_array_equal(out[:, :3], xyz)
    np.testing.assert_array_equal(out[:, 3], np.arange(len(xyz)))


def test_organized_cloud_with_row_padding_and_holes(xyz):
    xyz = xyz.copy()
    xyz[[1, 7]] = np.nan  # holes of an organized depth cloud
    pts, fields = _xyz_points(xyz)
    cloud = _cloud(pts, fields, height=3, row_pad=8)
    grid = pc2.read_points(cloud, reshape_organized=True)
    assert grid.shape == (3, 4)
    out, valid = pc2.read_xyz(cloud)
    np.testing.assert_array_equal(out[valid], xyz[np.isfinite(xyz).all(1)])
    assert np.flatnonzero(~valid).tolist() == [1, 7]
    assert pc2.read_points_numpy(cloud, ["x", "y", "z"], skip_nans=True).shape == (10, 3)


@pytest.mark.parametrize("ftype", ["f4", "f8"])
def test_big_endian_and_float64(xyz, ftype):
    pts, fields = _xyz_points(xyz, order=">", ftype=ftype)
    cloud = _cloud(pts, fields, bigendian=True)
    out, valid = pc2.read_xyz(cloud)
    np.testing.assert_allclose(out, xyz, rtol=0, atol=0)
    assert out.dtype == np.float32 and out.dtype.isnative


def test_missing_and_non_float_fields_are_named(xyz):
    pts, fields = _xyz_points(xyz)
    with pytest.raises(pc2.CloudFormatError, match="lacks field.*z"):
        pc2.read_xyz(_cloud(pts, fields[:2]))
    int_fields = [_field(f.name, f.offset, pc2.INT32) for f in fields]
    with pytest.raises(pc2.CloudFormatError, match="float32"):
        pc2.read_xyz(_cloud(pts, int_fields))
    with pytest.raises(pc2.CloudFormatError, match="no field"):
        pc2.read_points(_cloud(pts, fields), ["rgb"])


@pytest.mark.parametrize("change, pattern", [
    (dict(row_step=4), "row_step"),
    (dict(data=b"\0" * 10), "data length"),
    (dict(point_step=8), "runs past point_step"),
    (dict(width=0, height=0), "empty cloud"),
])
def test_inconsistent_layouts_raise(xyz, change, pattern):
    pts, fields = _xyz_points(xyz)
    cloud = _cloud(pts, fields)
    for key, value in change.items():
        setattr(cloud, key, value)
    with pytest.raises(pc2.CloudFormatError, match=pattern):
        pc2.read_points(cloud)


def test_unknown_datatype_and_duplicate_names(xyz):
    pts, fields = _xyz_points(xyz)
    with pytest.raises(pc2.CloudFormatError, match="unknown datatype"):
        pc2.read_points(_cloud(pts, [_field("x", 0, 42)]))
    with pytest.raises(pc2.CloudFormatError, match="twice"):
        pc2.read_points(_cloud(pts, [fields[0], _field("x", 4)]))


def test_empty_cloud_reads_as_zero_points():
    cloud = SimpleNamespace(height=1, width=0, fields=[_field(c, 4 * i) for i, c in enumerate("xyz")],
                            is_bigendian=False, point_step=12, row_step=0, data=b"", is_dense=True)
    out, valid = pc2.read_xyz(cloud)
    assert out.shape == (0, 3) and valid.shape == (0,)


def test_count_greater_than_one_is_a_subarray():
    dtype = np.dtype({"names": ["x", "y", "z", "hist"], "formats": ["<f4"] * 3 + [("<f4", (2,))],
                      "offsets": [0, 4, 8, 12], "itemsize": 20})
    pts = np.zeros(3, dtype)
    pts["hist"] = [[1, 2], [3, 4], [5, 6]]
    fields = [_field(c, 4 * i) for i, c in enumerate("xyz")] + [_field("hist", 12, count=2)]
    cloud = _cloud(pts, fields)
    np.testing.assert_array_equal(pc2.read_points(cloud)["hist"][2], [5, 6])
    with pytest.raises(pc2.CloudFormatError, match="count > 1"):
        pc2.read_points_numpy(cloud, ["hist"])


def test_create_cloud_with_fields_round_trips_through_a_message(xyz):
    header = pytest.importorskip("std_msgs.msg").Header(frame_id="cam")
    heat = np.linspace(0, 1, len(xyz), dtype=np.float32)
    cloud = pc2.create_cloud_with_fields(header, xyz, {"affordance": heat})
    assert [f.name for f in cloud.fields] == ["x", "y", "z", "affordance"]
    assert (cloud.point_step, cloud.row_step, cloud.height, cloud.width) == (16, 16 * 12, 1, 12)
    assert cloud.header.frame_id == "cam" and cloud.is_dense
    out = pc2.read_points_numpy(cloud)
    np.testing.assert_array_equal(out, np.c_[xyz, heat])
    # an independent decode of the raw bytes agrees
    raw = np.frombuffer(bytes(cloud.data), "<f4" if not cloud.is_bigendian else ">f4").reshape(12, 4)
    np.testing.assert_array_equal(raw, np.c_[xyz, heat])


def test_create_cloud_from_structured_array_and_bad_shapes(xyz):
    std_msgs = pytest.importorskip("std_msgs.msg")
    pts, _ = _xyz_points(xyz, pad=4)
    fields, step = pc2.make_fields("xyz")
    cloud = pc2.create_cloud(std_msgs.Header(), fields, pts)
    assert cloud.point_step == step == 12
    np.testing.assert_array_equal(pc2.read_xyz(cloud)[0], xyz)
    with pytest.raises(ValueError, match="shape"):
        pc2.create_cloud_xyz32(std_msgs.Header(), xyz[:, :2])
    with pytest.raises(ValueError, match="values for"):
        pc2.create_cloud_with_fields(std_msgs.Header(), xyz, {"a": np.zeros(3)})
    nan_cloud = pc2.create_cloud_xyz32(std_msgs.Header(), np.full((2, 3), np.nan, np.float32))
    assert not nan_cloud.is_dense
