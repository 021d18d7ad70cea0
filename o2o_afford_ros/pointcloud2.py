"""sensor_msgs/PointCloud2 <-> numpy: a drop-in for ``sensor_msgs_py.point_cloud2`` (Jazzy).

``sensor_msgs_py`` is not installable from PyPI, so this is our own codec.  Every public
function of the upstream module exists here with the same name, arguments, defaults and
results: :func:`read_points`, :func:`read_points_numpy`, :func:`read_points_list`,
:func:`dtype_from_fields`, :func:`create_cloud`, :func:`create_cloud_xyz32` (and the
constant :data:`DUMMY_FIELD_PREFIX`).  Conventions shared with upstream:

- a field with ``count > 1`` becomes scalar fields ``name_0 .. name_{count-1}``; a field
  with an empty name becomes ``unnamed_field_<index>``;
- ``reshape_organized_cloud=True`` on a cloud with height > 1 reshapes to
  ``[width, height]``, and :func:`create_cloud` reads a 2-D array as ``[width, height]``
  (``width = shape[0]``, ``height = shape[1]``, ``row_step = point_step * width``);
- created clouds have ``is_dense=False`` and the machine's byte order.

Where this module differs (on purpose):

- malformed input raises :class:`CloudFormatError` (a ``ValueError`` whose message names
  the problem) where upstream raises ``AssertionError``, ``KeyError`` or reads garbage;
- reading checks height/width/point_step/row_step/data against each other and handles
  padded rows (``row_step > width * point_step``), which upstream misreads;
- a cloud in the other byte order is returned as a zero-copy view whose dtype carries that
  byte order (upstream byte-swaps ``cloud.data`` in place, changing the message);
  :func:`read_points_numpy` and :func:`read_xyz` always return native byte order;
- messages are duck-typed (any object with PointCloud2's attributes): the reading side
  needs no ROS; only :func:`create_cloud` imports ``sensor_msgs``.

When the rows are packed, :func:`read_points` is a zero-copy view of ``cloud.data``, and so
is :func:`read_points_numpy` for native-order fields of one type at a regular stride.
"""

from __future__ import annotations

import array
import sys
from collections import namedtuple
from collections.abc import Iterable, Sequence

import numpy as np
from numpy.lib.recfunctions import structured_to_unstructured, unstructured_to_structured

# sensor_msgs/PointField datatype constants.
INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64 = range(1, 9)

#: PointField datatype -> numpy scalar type (native byte order).
DATATYPES: dict[int, np.dtype] = {
    INT8: np.dtype(np.int8), UINT8: np.dtype(np.uint8),
    INT16: np.dtype(np.int16), UINT16: np.dtype(np.uint16),
    INT32: np.dtype(np.int32), UINT32: np.dtype(np.uint32),
    FLOAT32: np.dtype(np.float32), FLOAT64: np.dtype(np.float64),
}
FLOAT_TYPES = (FLOAT32, FLOAT64)
#: Name prefix of fields whose PointField name is empty (as upstream).
DUMMY_FIELD_PREFIX = "unnamed_field"
_NATIVE_BIG = sys.byteorder == "big"


class CloudFormatError(ValueError):
    """A PointCloud2 (or points for one) whose layout cannot be used; the message names the problem."""


def _layout_dtype(fields, point_step: int | None, byteorder: str) -> np.dtype:
    """Structured dtype of one point in ``byteorder`` ('<', '>' or '=') -> see dtype_from_fields."""
    names, formats, offsets = [], [], []
    for i, f in enumerate(fields):
        if f.datatype not in DATATYPES:
            raise CloudFormatError(f"field {f.name!r} has unknown datatype {f.datatype} "
                                   "(PointField datatypes are 1..8)")
        base = DATATYPES[f.datatype].newbyteorder(byteorder)
        count = int(f.count)
        if count <= 0:
            raise CloudFormatError(f"field {f.name!r} has count {count}; it must be at least 1")
        if f.offset < 0:
            raise CloudFormatError(f"field {f.name!r} has negative offset {f.offset}")
        if point_step is not None and f.offset + base.itemsize * count > point_step:
            raise CloudFormatError(f"field {f.name!r} (offset {f.offset}, {count}x{base.itemsize} "
                                   f"bytes) runs past point_step {point_step}")
        name = f.name if f.name != "" else f"{DUMMY_FIELD_PREFIX}_{i}"
        for a in range(count):
            sub = f"{name}_{a}" if count > 1 else name
            if sub in names:
                raise CloudFormatError(f"field name {sub!r} appears twice")
            names.append(sub)
            formats.append(base)
            offsets.append(int(f.offset) + a * base.itemsize)
    spec = {"names": names, "formats": formats, "offsets": offsets}
    if point_step is not None:
        spec["itemsize"] = int(point_step)
    try:
        return np.dtype(spec)
    except ValueError as exc:  # overlapping fields etc.
        raise CloudFormatError(f"fields do not form a valid point layout: {exc}") from None


def dtype_from_fields(fields: Iterable, point_step: int | None = None) -> np.dtype:
    """Structured numpy dtype (native byte order) of one point described by ``fields``.

    Args:
        fields: sensor_msgs/PointField-like objects (name, offset, datatype, count).
        point_step: bytes per point (the dtype's itemsize); default: just past the last field.

    A field with ``count > 1`` becomes ``name_0 .. name_{count-1}``; an empty name becomes
    ``unnamed_field_<index>``.  Raises :class:`CloudFormatError` on an unknown datatype,
    a count < 1, a duplicate name, a field past ``point_step`` or overlapping fields.
    """
    return _layout_dtype(list(fields), point_step, "=")


def check_layout(cloud) -> None:
    """Raise :class:`CloudFormatError` unless height/width/point_step/row_step/data agree."""
    h, w, ps, rs = int(cloud.height), int(cloud.width), int(cloud.point_step), int(cloud.row_step)
    n_bytes = len(cloud.data)
    if h < 0 or w < 0:
        raise CloudFormatError(f"negative size height={h} width={w}")
    if h * w == 0:
        if n_bytes:
            raise CloudFormatError(f"empty cloud (height={h}, width={w}) carries {n_bytes} data bytes")
        return
    if ps <= 0:
        raise CloudFormatError(f"point_step must be positive, got {ps}")
    if rs < w * ps:
        raise CloudFormatError(f"row_step {rs} is smaller than width*point_step = {w}*{ps} = {w * ps}")
    if n_bytes != h * rs:
        raise CloudFormatError(f"data length {n_bytes} does not match height*row_step = {h}*{rs} = {h * rs}")


def _check_names(dtype: np.dtype, field_names) -> None:
    missing = [n for n in field_names if n not in dtype.names]
    if missing:
        raise CloudFormatError(f"cloud has no field(s) {', '.join(map(str, missing))}; it has "
                               f"{', '.join(dtype.names) or 'no fields'}")


def read_points(cloud, field_names: Sequence[str] | None = None, skip_nans: bool = False,
                uvs: Iterable | None = None, reshape_organized_cloud: bool = False) -> np.ndarray:
    """Structured array of the cloud's points (as ``sensor_msgs_py.point_cloud2.read_points``).

    Args:
        cloud: a PointCloud2 (or any object with its attributes).
        field_names: fields to keep (default: all); a missing name raises
            :class:`CloudFormatError`.
        skip_nans: drop points with a NaN in any kept field (only when ``cloud.is_dense`` is
            false, as upstream; inf is kept).
        uvs: flat point indices (row-major) to return, applied after ``skip_nans``.
        reshape_organized_cloud: a cloud with height > 1 comes back as ``[width, height]``.

    Returns:
        Structured array [N] (N = height*width) in the message's byte order: a zero-copy
        view of ``cloud.data`` when the rows are packed (row_step == width*point_step).
    """
    check_layout(cloud)
    order = ">" if cloud.is_bigendian else "<"
    dtype = _layout_dtype(cloud.fields, int(cloud.point_step), order)
    if field_names is not None:
        _check_names(dtype, field_names)
    h, w, ps, rs = int(cloud.height), int(cloud.width), int(cloud.point_step), int(cloud.row_step)
    if h * w == 0:
        points = np.zeros(0, dtype=dtype)
    else:
        buffer = np.frombuffer(memoryview(cloud.data).cast("B"), dtype=np.uint8)
        if rs == w * ps:
            points = buffer.view(dtype)
        else:  # padded rows: drop each row's tail, then view (one copy)
            points = np.ascontiguousarray(buffer.reshape(h, rs)[:, : w * ps]).reshape(-1).view(dtype)
    if field_names is not None:
        points = points[list(field_names)]
    if skip_nans and not cloud.is_dense:
        keep = np.ones(len(points), dtype=bool)
        for name in points.dtype.names:
            keep &= ~np.isnan(points[name])
        points = points[keep]
    if uvs is not None:
        points = points[uvs if isinstance(uvs, np.ndarray) else np.fromiter(uvs, int)]
    if reshape_organized_cloud and h > 1:
        points = points.reshape(w, h)
    return points


def _common_datatype(dtype: np.dtype, field_names) -> None:
    """Raise :class:`CloudFormatError` unless the selected fields of ``dtype`` share one type."""
    names = dtype.names if field_names is None else list(field_names)
    kinds = {dtype.fields[n][0] for n in names}
    if len(kinds) > 1:
        listing = ", ".join(f"{n}: {dtype.fields[n][0]}" for n in names)
        raise CloudFormatError(f"read_points_numpy needs fields of one datatype, got {listing}; "
                               "use read_points for mixed types")


def read_points_numpy(cloud, field_names: Sequence[str] | None = None, skip_nans: bool = False,
                      uvs: Iterable | None = None, reshape_organized_cloud: bool = False) -> np.ndarray:
    """Plain array [N, F] (or [width, height, F]) of fields that share one datatype.

    Arguments as :func:`read_points`.  The result has the fields' own type (float32 for
    FLOAT32 fields, ...) in native byte order; it is a view of ``cloud.data`` when the
    fields are native, packed and evenly spaced.  Raises :class:`CloudFormatError` when the
    selected fields have different datatypes (upstream: ``AssertionError``).
    """
    check_layout(cloud)
    dtype = _layout_dtype(cloud.fields, int(cloud.point_step), "=")
    if field_names is not None:
        _check_names(dtype, field_names)
    _common_datatype(dtype, field_names)
    out = structured_to_unstructured(read_points(cloud, field_names, skip_nans, uvs,
                                                 reshape_organized_cloud))
    return out if out.dtype.isnative else out.astype(out.dtype.newbyteorder("="))


def read_points_list(cloud, field_names: Sequence[str] | None = None, skip_nans: bool = False,
                     uvs: Iterable | None = None) -> list:
    """The points as a list of ``Point`` namedtuples (one attribute per field); slow, use read_points."""
    points = read_points(cloud, field_names, skip_nans, uvs)
    Point = namedtuple("Point", points.dtype.names)
    return [Point._make(p) for p in points]


def read_xyz(cloud, dtype=np.float32) -> tuple[np.ndarray, np.ndarray]:
    """The cloud's x, y, z as [N, 3] ``dtype`` plus the [N] bool mask of finite points.

    Requires float32 or float64 x/y/z fields (ints are rejected: a depth image in mm is not
    a cloud in metres).  N = height*width in row-major order, invalid points included, so
    the mask keeps the input order for one-value-per-point outputs.
    """
    by_name = {f.name: f for f in cloud.fields}
    missing = [c for c in "xyz" if c not in by_name]
    if missing:
        names = ", ".join(sorted(by_name)) or "no fields"
        raise CloudFormatError(f"cloud lacks field(s) {', '.join(missing)} (has {names})")
    for c in "xyz":
        if by_name[c].datatype not in FLOAT_TYPES or by_name[c].count != 1:
            raise CloudFormatError(f"field {c!r} has datatype {by_name[c].datatype} (count "
                                   f"{by_name[c].count}); x, y, z must be float32 (7) or float64 (8), count 1")
    points = read_points(cloud, ["x", "y", "z"])
    xyz = np.empty((len(points), 3), dtype=dtype)
    for j, c in enumerate("xyz"):
        xyz[:, j] = points[c]
    return xyz, np.isfinite(xyz).all(axis=1)


def make_fields(names: Iterable[str], datatype: int = FLOAT32):
    """sensor_msgs PointFields for scalar fields ``names`` packed back to back -> (fields, point_step)."""
    from sensor_msgs.msg import PointField

    size = DATATYPES[datatype].itemsize
    fields = [PointField(name=n, offset=i * size, datatype=datatype, count=1)
              for i, n in enumerate(names)]
    return fields, size * len(fields)


def _as_structured(fields, points, point_step: int | None) -> np.ndarray:
    """``points`` (structured / plain ndarray, or an iterable of per-point tuples) -> structured."""
    dtype = dtype_from_fields(fields, point_step)
    if isinstance(points, np.ndarray):
        if points.dtype.names is None:
            kinds = {f.datatype for f in fields}
            if len(kinds) > 1:
                raise CloudFormatError("a plain (unstructured) array needs fields of one datatype, got "
                                       + ", ".join(f"{f.name}: {f.datatype}" for f in fields)
                                       + "; pass a structured array for mixed types")
            if points.ndim < 2 or points.shape[-1] != len(dtype.names):
                raise CloudFormatError(f"points of shape {points.shape} do not fit {len(dtype.names)} "
                                       f"values per point ({', '.join(dtype.names)}); expected "
                                       f"[N, {len(dtype.names)}] or [W, H, {len(dtype.names)}]")
            return unstructured_to_structured(points, dtype=dtype)
        if points.dtype != dtype:
            raise CloudFormatError(f"structured points dtype {points.dtype} does not match the fields' "
                                   f"layout {dtype} (check field order, names, types, and pass "
                                   f"point_step={points.dtype.itemsize} for end padding)")
        return points
    return np.array([tuple(p) for p in points], dtype=dtype)


def create_cloud(header, fields, points, point_step: int | None = None):
    """A PointCloud2 from ``fields`` and ``points`` (as ``sensor_msgs_py.point_cloud2.create_cloud``).

    Args:
        header: std_msgs/Header.
        fields: sensor_msgs/PointField list describing one point.
        points: a structured array whose dtype equals ``dtype_from_fields(fields,
            point_step)``, a plain array [N, F] / [W, H, F] when all fields share a
            datatype (F = number of values per point, count > 1 fields expanded), or an
            iterable of per-point sequences.  A 2-D result is an organized cloud with
            width = shape[0], height = shape[1].
        point_step: bytes per point; default: just past the last field.

    Returns:
        sensor_msgs/PointCloud2, native byte order, ``is_dense=False``.  Raises
        :class:`CloudFormatError` (upstream: ``AssertionError``) on a mismatched layout.
    """
    from sensor_msgs.msg import PointCloud2

    fields = list(fields)
    points = _as_structured(fields, points, point_step)
    if points.ndim > 2:
        raise CloudFormatError(f"points have {points.ndim} dimensions; a cloud is [N] or organized [W, H]")
    width = int(points.shape[0]) if points.ndim else 1
    height = int(points.shape[1]) if points.ndim == 2 else 1
    data = array.array("B")
    data.frombytes(np.ascontiguousarray(points).reshape(-1).view(np.uint8))
    cloud = PointCloud2(header=header, height=height, width=width, is_dense=False,
                        is_bigendian=_NATIVE_BIG, fields=fields,
                        point_step=int(points.dtype.itemsize),
                        row_step=int(points.dtype.itemsize * width))
    cloud.data = data  # set after construction: the constructor is slow with large data
    return cloud


def create_cloud_xyz32(header, points):
    """PointCloud2 with float32 x, y, z (offsets 0, 4, 8) from ``points`` [N, 3] or [W, H, 3]."""
    fields, _ = make_fields("xyz")
    return create_cloud(header, fields, points)


def create_cloud_with_fields(header, xyz: np.ndarray, extra: dict[str, np.ndarray]):
    """PointCloud2 with float32 x, y, z and one float32 field per ``extra`` entry ([N] each).

    Unlike :func:`create_cloud`, ``is_dense`` is set when every value is finite.
    Example: ``create_cloud_with_fields(header, xyz, {"affordance": heat})``.
    """
    xyz = np.asarray(xyz, dtype=np.float32)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise CloudFormatError(f"xyz must have shape [N, 3], got {xyz.shape}")
    columns = [xyz]
    for name, values in extra.items():
        values = np.asarray(values, dtype=np.float32).reshape(-1)
        if values.shape[0] != xyz.shape[0]:
            raise CloudFormatError(f"field {name!r} has {values.shape[0]} values for {xyz.shape[0]} points")
        columns.append(values[:, None])
    table = np.concatenate(columns, axis=1)
    fields, _ = make_fields(["x", "y", "z", *extra])
    cloud = create_cloud(header, fields, table)
    cloud.is_dense = bool(np.isfinite(table).all())
    return cloud
