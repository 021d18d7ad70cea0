"""Unit tests of the numpy PointCloud2 codec (o2o_afford_ros/pointcloud2.py).

Two parts.  The layout cases (padding, organized rows, endianness, float64, malformed
sizes) build clouds by hand, byte by byte with numpy, so each is checked against an
independent encoding.  The drop-in cases state the behaviour of
``sensor_msgs_py.point_cloud2`` (ROS 2 Jazzy) that code written against it relies on:
same function signatures, dtype names (``x_0`` for count > 1, ``unnamed_field_<i>``),
``skip_nans`` / ``uvs`` / ``reshape_organized_cloud``, and messages equal to the ones
upstream creates (``is_dense=False``, native byte order, ``[width, height]`` organized).
"""

from __future__ import annotations

import inspect
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from numpy.lib.recfunctions import structured_to_unstructured

from o2o_afford_ros import pointcloud2 as pc2


def _field(name, offset, datatype=pc2.FLOAT32, count=1):
    return SimpleNamespace(name=name, offset=offset, datatype=datatype, count=count)


def _cloud(points: np.ndarray, fields, height=1, row_pad=0, bigendian=False, dense=False):
    """Hand-made cloud: ``points`` structured [N] already laid out per ``fields``."""
    n = points.shape[0]
    width = n // height
    point_step = points.dtype.itemsize
    rows = points.view(np.uint8).reshape(height, width * point_step)
    if row_pad:
        rows = np.concatenate([rows, np.full((height, row_pad), 0xAB, np.uint8)], axis=1)
    return SimpleNamespace(height=height, width=width, fields=fields, is_bigendian=bigendian,
                           point_step=point_step, row_step=width * point_step + row_pad,
                           data=rows.tobytes(), is_dense=dense)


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


# ---------------------------------------------------------------- layout cases (ours)

def test_packed_cloud_is_a_zero_copy_view(xyz):
    pts, fields = _xyz_points(xyz)
    cloud = _cloud(pts, fields)
    raw = np.frombuffer(cloud.data, np.uint8)
    assert np.shares_memory(pc2.read_points(cloud), raw)
    assert np.shares_memory(pc2.read_points_numpy(cloud), raw)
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
    flat = pc2.read_points(cloud)
    np.testing.assert_array_equal(structured_to_unstructured(flat), xyz)  # row tails dropped
    out, valid = pc2.read_xyz(cloud)
    np.testing.assert_array_equal(out[valid], xyz[np.isfinite(xyz).all(1)])
    assert np.flatnonzero(~valid).tolist() == [1, 7]
    assert pc2.read_points_numpy(cloud, ["x", "y", "z"], skip_nans=True).shape == (10, 3)


@pytest.mark.parametrize("ftype", ["f4", "f8"])
def test_big_endian_and_float64(xyz, ftype):
    pts, fields = _xyz_points(xyz, order=">", ftype=ftype)
    cloud = _cloud(pts, fields, bigendian=True)
    before = bytes(cloud.data)
    out, valid = pc2.read_xyz(cloud)
    np.testing.assert_array_equal(out, xyz)
    assert out.dtype == np.float32 and out.dtype.isnative
    plain = pc2.read_points_numpy(cloud)
    assert plain.dtype == np.dtype(ftype) and plain.dtype.isnative
    np.testing.assert_array_equal(plain, xyz.astype(ftype))
    view = pc2.read_points(cloud)  # zero-copy, carries the message's byte order
    assert view.dtype["x"].byteorder in (">", "=" if sys.byteorder == "big" else ">")
    np.testing.assert_array_equal(view["y"], xyz[:, 1])
    assert bytes(cloud.data) == before  # the message is not byte-swapped in place


def test_missing_and_non_float_fields_are_named(xyz):
    pts, fields = _xyz_points(xyz)
    with pytest.raises(pc2.CloudFormatError, match="lacks field.*z"):
        pc2.read_xyz(_cloud(pts, fields[:2]))
    int_fields = [_field(f.name, f.offset, pc2.INT32) for f in fields]
    with pytest.raises(pc2.CloudFormatError, match="float32"):
        pc2.read_xyz(_cloud(pts, int_fields))
    with pytest.raises(pc2.CloudFormatError, match="no field.*rgb"):
        pc2.read_points(_cloud(pts, fields), ["rgb"])
    with pytest.raises(pc2.CloudFormatError, match="no field.*rgb"):
        pc2.read_points_numpy(_cloud(pts, fields), ["x", "rgb"])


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


def test_bad_fields_raise_cloud_format_error(xyz):
    pts, fields = _xyz_points(xyz)
    with pytest.raises(pc2.CloudFormatError, match="unknown datatype"):
        pc2.read_points(_cloud(pts, [_field("x", 0, 42)]))
    with pytest.raises(pc2.CloudFormatError, match="twice"):
        pc2.read_points(_cloud(pts, [fields[0], _field("x", 4)]))
    with pytest.raises(pc2.CloudFormatError, match="count 0"):
        pc2.read_points(_cloud(pts, [_field("x", 0, count=0)]))
    with pytest.raises(pc2.CloudFormatError, match="negative offset"):
        pc2.read_points(_cloud(pts, [_field("x", -4)]))
    # overlapping fields are legal (as upstream): e.g. one uint32 rgb read as four uint8s too
    overlap = [fields[0], _field("x_bits", 0, pc2.UINT32)]
    assert pc2.read_points(_cloud(pts, overlap))["x_bits"][0] == pts["x"][:1].view(np.uint32)[0]
    assert issubclass(pc2.CloudFormatError, ValueError)


def test_empty_cloud_reads_as_zero_points():
    cloud = SimpleNamespace(height=1, width=0, fields=[_field(c, 4 * i) for i, c in enumerate("xyz")],
                            is_bigendian=False, point_step=12, row_step=0, data=b"", is_dense=True)
    out, valid = pc2.read_xyz(cloud)
    assert out.shape == (0, 3) and valid.shape == (0,)
    assert pc2.read_points_numpy(cloud).shape == (0, 3)
    assert pc2.read_points_list(cloud) == []


# ------------------------------------------------- drop-in behaviour of sensor_msgs_py

# Six points, the fifth with a NaN y (the upstream tests' data).
ROWS = np.array([[0.0, 0.1, 0.2], [1.0, 1.1, 1.2], [2.0, 2.1, 2.2],
                 [3.0, 3.1, 3.2], [4.0, np.nan, 4.2], [5.0, 5.1, 5.2]], np.float32)


def _native_cloud(arr: np.ndarray, fields, height=1, width=None, dense=False):
    """Cloud over ``arr``'s bytes (native order, packed rows), in upstream's width/height sense."""
    step = arr.dtype.itemsize if arr.dtype.names else arr.shape[-1] * arr.itemsize
    width = width if width is not None else (arr.size * arr.itemsize // step) // height
    return SimpleNamespace(height=height, width=width, fields=fields, is_bigendian=sys.byteorder != "little",
                           point_step=step, row_step=step * width, data=arr.tobytes(), is_dense=dense)


XYZ_FIELDS = [_field(c, 4 * i) for i, c in enumerate("xyz")]


def test_signatures_match_upstream():
    expected = {
        "read_points": ["cloud", "field_names", "skip_nans", "uvs", "reshape_organized_cloud"],
        "read_points_numpy": ["cloud", "field_names", "skip_nans", "uvs", "reshape_organized_cloud"],
        "read_points_list": ["cloud", "field_names", "skip_nans", "uvs"],
        "dtype_from_fields": ["fields", "point_step"],
        "create_cloud": ["header", "fields", "points", "point_step"],
        "create_cloud_xyz32": ["header", "points"],
    }
    for name, params in expected.items():
        sig = inspect.signature(getattr(pc2, name))
        assert list(sig.parameters) == params, name
        defaults = [p.default for p in sig.parameters.values() if p.default is not inspect.Parameter.empty]
        assert defaults == {"read_points_list": [None, False, None], "dtype_from_fields": [None],
                            "create_cloud": [None], "create_cloud_xyz32": []}.get(
            name, [None, False, None, False]), name
    assert pc2.DUMMY_FIELD_PREFIX == "unnamed_field"


def test_read_points_all_and_selected_fields():
    cloud = _native_cloud(ROWS, XYZ_FIELDS)
    np.testing.assert_array_equal(structured_to_unstructured(pc2.read_points(cloud)), ROWS)
    picked = pc2.read_points(cloud, field_names=["x", "z"])
    assert picked.dtype.names == ("x", "z")
    np.testing.assert_array_equal(structured_to_unstructured(picked), ROWS[:, [0, 2]])
    np.testing.assert_array_equal(pc2.read_points_numpy(cloud), ROWS)


def test_skip_nans_drops_nan_rows_unless_the_cloud_says_dense():
    cloud = _native_cloud(ROWS, XYZ_FIELDS)
    kept = pc2.read_points_numpy(cloud, skip_nans=True)
    np.testing.assert_array_equal(kept, ROWS[[0, 1, 2, 3, 5]])
    # only the requested fields count: x and z have no NaN
    assert len(pc2.read_points(cloud, ["x", "z"], skip_nans=True)) == 6
    # upstream trusts is_dense: a dense cloud is not filtered
    assert len(pc2.read_points(_native_cloud(ROWS, XYZ_FIELDS, dense=True), skip_nans=True)) == 6
    inf_rows = ROWS.copy()
    inf_rows[0, 0] = np.inf  # inf is not NaN: kept, as upstream
    assert len(pc2.read_points(_native_cloud(inf_rows, XYZ_FIELDS), skip_nans=True)) == 5


def test_uvs_index_points_after_skip_nans():
    cloud = _native_cloud(ROWS, XYZ_FIELDS)
    np.testing.assert_array_equal(pc2.read_points_numpy(cloud, uvs=[5, 0]), ROWS[[5, 0]])
    np.testing.assert_array_equal(pc2.read_points_numpy(cloud, uvs=iter([1])), ROWS[[1]])
    np.testing.assert_array_equal(pc2.read_points_numpy(cloud, uvs=np.array([2, 3])), ROWS[[2, 3]])
    # after dropping the NaN point, index 4 is the last point
    np.testing.assert_array_equal(pc2.read_points_numpy(cloud, skip_nans=True, uvs=[4]), ROWS[[5]])


def test_read_points_list_gives_namedtuples():
    cloud = _native_cloud(ROWS, XYZ_FIELDS)
    pts = pc2.read_points_list(cloud)
    assert len(pts) == 6 and type(pts[0]).__name__ == "Point" and pts[0]._fields == ("x", "y", "z")
    np.testing.assert_array_equal(np.array(pts), ROWS)
    assert pts[3].z == pytest.approx(3.2)
    only = pc2.read_points_list(cloud, ["y"], skip_nans=True)
    assert [p.y for p in only] == pytest.approx(ROWS[[0, 1, 2, 3, 5], 1])


def test_organized_reshape_is_width_by_height():
    grid = ROWS.reshape(2, 3, 3)  # upstream's organized layout: [width=2, height=3, fields]
    cloud = _native_cloud(grid, XYZ_FIELDS, height=3, width=2)
    np.testing.assert_array_equal(pc2.read_points_numpy(cloud), ROWS)  # flat by default
    shaped = pc2.read_points(cloud, reshape_organized_cloud=True)
    assert shaped.shape == (2, 3)
    np.testing.assert_array_equal(structured_to_unstructured(shaped), grid)
    assert pc2.read_points_numpy(cloud, reshape_organized_cloud=True).shape == (2, 3, 3)
    flat_cloud = _native_cloud(ROWS, XYZ_FIELDS)  # height 1: never reshaped
    assert pc2.read_points(flat_cloud, reshape_organized_cloud=True).shape == (6,)


MIXED = np.array([tuple(r) for r in ROWS], dtype=[("a", np.float32), ("b", np.float64), ("c", np.uint8)])
MIXED_FIELDS = [_field("a", 0, pc2.FLOAT32), _field("b", 4, pc2.FLOAT64), _field("c", 12, pc2.UINT8)]


def test_mixed_types_read_structured_with_the_same_dtype():
    cloud = _native_cloud(MIXED, MIXED_FIELDS)
    out = pc2.read_points(cloud)
    assert out.dtype == MIXED.dtype
    for name in MIXED.dtype.names:
        np.testing.assert_array_equal(out[name], MIXED[name])


def test_read_points_numpy_refuses_mixed_types_but_takes_a_uniform_subset():
    with pytest.raises(pc2.CloudFormatError, match="one datatype"):  # upstream: AssertionError
        pc2.read_points_numpy(_native_cloud(MIXED, MIXED_FIELDS))
    same = np.array([tuple(r) for r in ROWS], dtype=[("a", np.float32), ("b", np.float32), ("c", np.uint8)])
    fields = [_field("a", 0), _field("b", 4), _field("c", 8, pc2.UINT8)]
    cloud = _native_cloud(same, fields)
    assert pc2.read_points_numpy(cloud, field_names=("a", "b")).shape == (6, 2)
    np.testing.assert_array_equal(pc2.read_points_numpy(cloud, ["c"])[:, 0], same["c"])


def test_count_above_one_expands_to_suffixed_fields():
    cloud = _native_cloud(ROWS, [_field("x", 0, count=3)])
    out = pc2.read_points(cloud)
    assert out.dtype.names == ("x_0", "x_1", "x_2")
    np.testing.assert_array_equal(structured_to_unstructured(out), ROWS)
    np.testing.assert_array_equal(pc2.read_points_numpy(cloud), ROWS)
    np.testing.assert_array_equal(pc2.read_points_numpy(cloud, ["x_1"])[:, 0], ROWS[:, 1])


def test_dtype_from_fields_names_offsets_and_point_step():
    dt = pc2.dtype_from_fields([_field("", 0), _field("n", 4, count=2), _field("i", 12, pc2.UINT8)])
    assert dt.names == ("unnamed_field_0", "n_0", "n_1", "i")
    assert [dt.fields[n][1] for n in dt.names] == [0, 4, 8, 12]
    assert dt.itemsize == 13 and dt.isnative
    assert pc2.dtype_from_fields(XYZ_FIELDS, point_step=32).itemsize == 32
    with pytest.raises(pc2.CloudFormatError, match="runs past point_step 8"):
        pc2.dtype_from_fields(XYZ_FIELDS, point_step=8)


def test_non_standard_point_step():
    padded = np.zeros(6, np.dtype({"names": list("xyz"), "formats": ["<f4"] * 3,
                                   "offsets": [0, 4, 8], "itemsize": 123}))
    for j, c in enumerate("xyz"):
        padded[c] = ROWS[:, j]
    np.testing.assert_array_equal(pc2.read_points_numpy(_native_cloud(padded, XYZ_FIELDS)), ROWS)


# ------------------------------------------ created messages equal upstream's (needs ROS)

@pytest.fixture(scope="module")
def msgs():
    sensor = pytest.importorskip("sensor_msgs.msg")
    std = pytest.importorskip("std_msgs.msg")
    return SimpleNamespace(PointCloud2=sensor.PointCloud2, PointField=sensor.PointField, Header=std.Header)


def _ros_fields(msgs, specs):
    return [msgs.PointField(name=n, offset=o, datatype=d, count=c) for n, o, d, c in specs]


def _expected(msgs, arr, fields, height=1, width=None, frame="frame"):
    """The PointCloud2 upstream's create_cloud builds for ``arr`` (written out by hand)."""
    c = _native_cloud(arr, fields, height=height, width=width)
    return msgs.PointCloud2(header=msgs.Header(frame_id=frame), height=c.height, width=c.width,
                            is_dense=False, is_bigendian=c.is_bigendian, fields=fields,
                            point_step=c.point_step, row_step=c.row_step, data=c.data)


def test_create_cloud_from_lists_and_arrays_equals_upstream(msgs):
    fields = _ros_fields(msgs, [(c, 4 * i, pc2.FLOAT32, 1) for i, c in enumerate("xyz")])
    expected = _expected(msgs, ROWS, fields)
    header = msgs.Header(frame_id="frame")
    assert pc2.create_cloud(header, fields, ROWS.tolist()) == expected
    assert pc2.create_cloud(header, fields, ROWS) == expected  # plain [N, 3] array
    assert pc2.create_cloud_xyz32(header, ROWS.tolist()) == expected
    assert pc2.create_cloud(msgs.Header(frame_id="frame2"), fields, ROWS) != expected
    yz_fields = _ros_fields(msgs, [("y", 0, pc2.FLOAT32, 1), ("z", 4, pc2.FLOAT32, 1)])
    assert pc2.create_cloud(header, yz_fields, ROWS[:, 1:]) != expected


def test_create_cloud_xyz32_organized_equals_upstream(msgs):
    grid = ROWS.reshape(2, 3, 3)
    fields = _ros_fields(msgs, [(c, 4 * i, pc2.FLOAT32, 1) for i, c in enumerate("xyz")])
    made = pc2.create_cloud_xyz32(msgs.Header(frame_id="frame"), grid)
    assert made == _expected(msgs, grid, fields, height=3, width=2)
    assert (made.width, made.height, made.row_step) == (2, 3, 24)
    np.testing.assert_array_equal(pc2.read_points_numpy(made, reshape_organized_cloud=True), grid)


def test_create_cloud_mixed_types_and_count_above_one(msgs):
    mixed_fields = _ros_fields(msgs, [("a", 0, pc2.FLOAT32, 1), ("b", 4, pc2.FLOAT64, 1),
                                      ("c", 12, pc2.UINT8, 1)])
    header = msgs.Header(frame_id="frame")
    assert pc2.create_cloud(header, mixed_fields, MIXED) == _expected(msgs, MIXED, mixed_fields)
    with pytest.raises(pc2.CloudFormatError, match="one datatype"):
        pc2.create_cloud(header, mixed_fields, ROWS)  # plain array needs one datatype
    count_fields = _ros_fields(msgs, [("x", 0, pc2.FLOAT32, 3)])
    assert pc2.create_cloud(header, count_fields, ROWS) == _expected(msgs, ROWS, count_fields)


def test_create_cloud_end_padding_needs_point_step(msgs):
    fields = _ros_fields(msgs, [(c, 4 * i, pc2.FLOAT32, 1) for i, c in enumerate("xyz")])
    padded = np.array([tuple(r) for r in ROWS], np.dtype({"names": list("xyz"), "formats": ["f4"] * 3,
                                                          "offsets": [0, 4, 8], "itemsize": 20}))
    with pytest.raises(pc2.CloudFormatError, match="point_step=20"):  # upstream: AssertionError
        pc2.create_cloud(msgs.Header(), fields, padded)
    made = pc2.create_cloud(msgs.Header(), fields, padded, padded.dtype.itemsize)
    assert (made.point_step, made.row_step) == (20, 120)
    np.testing.assert_array_equal(pc2.read_points_numpy(made), ROWS)


def test_create_cloud_rejects_bad_shapes_with_the_problem_named(msgs):
    header = msgs.Header()
    with pytest.raises(pc2.CloudFormatError, match=r"shape \(12, 2\)"):
        pc2.create_cloud_xyz32(header, np.zeros((12, 2), np.float32))
    with pytest.raises(pc2.CloudFormatError, match="3 dimensions"):
        pc2.create_cloud_xyz32(header, np.zeros((2, 2, 2, 3), np.float32))


def test_create_cloud_with_fields_round_trips_through_a_message(msgs, xyz):
    heat = np.linspace(0, 1, len(xyz), dtype=np.float32)
    cloud = pc2.create_cloud_with_fields(msgs.Header(frame_id="cam"), xyz, {"affordance": heat})
    assert [f.name for f in cloud.fields] == ["x", "y", "z", "affordance"]
    assert (cloud.point_step, cloud.row_step, cloud.height, cloud.width) == (16, 16 * 12, 1, 12)
    assert cloud.header.frame_id == "cam" and cloud.is_dense
    np.testing.assert_array_equal(pc2.read_points_numpy(cloud), np.c_[xyz, heat])
    # an independent decode of the raw bytes agrees
    raw = np.frombuffer(bytes(cloud.data), "<f4" if not cloud.is_bigendian else ">f4").reshape(12, 4)
    np.testing.assert_array_equal(raw, np.c_[xyz, heat])
    with pytest.raises(ValueError, match="shape"):
        pc2.create_cloud_with_fields(msgs.Header(), xyz[:, :2], {})
    with pytest.raises(ValueError, match="values for"):
        pc2.create_cloud_with_fields(msgs.Header(), xyz, {"a": np.zeros(3)})
    nan_cloud = pc2.create_cloud_with_fields(msgs.Header(), np.full((2, 3), np.nan, np.float32), {})
    assert not nan_cloud.is_dense
