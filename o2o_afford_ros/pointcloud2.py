"""sensor_msgs/PointCloud2 <-> numpy, shaped like ``sensor_msgs_py.point_cloud2``.

``sensor_msgs_py`` is not installable from PyPI, so this is our own codec.  Reading works on
any object with PointCloud2's attributes (``height width fields is_bigendian point_step
row_step data is_dense``), so the pure-numpy parts need no ROS; :func:`create_cloud`
imports ``sensor_msgs`` when it builds a message.

Reading: named fields of any float/int datatype, organized (height > 1) or not, either
endianness, any ``point_step`` padding and any ``row_step`` padding.  When the rows are
packed and the byte order is native, the returned structured array is a zero-copy view of
``msg.data`` (``np.frombuffer``).  Every malformed layout raises :class:`CloudFormatError`
(a ``ValueError``) whose message names the problem.
"""

from __future__ import annotations

import array
import sys
from collections.abc import Iterable, Sequence

import numpy as np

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
_NATIVE_BIG = sys.byteorder == "big"


class CloudFormatError(ValueError):
    """A PointCloud2 whose layout cannot be decoded; the message names the problem."""


def field_dtype(fields, point_step: int, is_bigendian: bool = False) -> np.dtype:
    """Structured dtype of one point: each named field at its offset, itemsize = point_step.

    Fields with ``count > 1`` become sub-arrays.  Raises :class:`CloudFormatError` on an
    unknown datatype, a field that runs past ``point_step``, or duplicate names.
    """
    order = ">" if is_bigendian else "<"
    names, formats, offsets = [], [], []
    for f in fields:
        if f.datatype not in DATATYPES:
            raise CloudFormatError(f"field {f.name!r} has unknown datatype {f.datatype}")
        base = DATATYPES[f.datatype].newbyteorder(order)
        count = max(int(f.count), 1)
        if f.offset < 0 or f.offset + base.itemsize * count > point_step:
            raise CloudFormatError(f"field {f.name!r} (offset {f.offset}, {count}x{base.itemsize} "
                                   f"bytes) runs past point_step {point_step}")
        if f.name in names:
            raise CloudFormatError(f"field name {f.name!r} appears twice")
        names.append(f.name)
        formats.append(base if count == 1 else (base, (count,)))
        offsets.append(int(f.offset))
    try:
        return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                         "itemsize": int(point_step)})
    except ValueError as exc:  # overlapping fields etc.
        raise CloudFormatError(f"fields do not form a valid point layout: {exc}") from None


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


def read_points(cloud, field_names: Sequence[str] | None = None,
                reshape_organized: bool = False) -> np.ndarray:
    """Structured array of the cloud's points.

    Args:
        cloud: a PointCloud2 (or any object with its attributes).
        field_names: fields to keep (default: all).  Missing names raise
            :class:`CloudFormatError`.
        reshape_organized: return [height, width] instead of [height*width].

    Returns:
        Structured array [N] (or [H, W]) in the message's byte order; a zero-copy view of
        ``cloud.data`` when rows are packed (row_step == width*point_step).
    """
    check_layout(cloud)
    dtype = field_dtype(cloud.fields, cloud.point_step, bool(cloud.is_bigendian))
    if field_names is not None:
        missing = [n for n in field_names if n not in dtype.names]
        if missing:
            raise CloudFormatError(f"cloud has no field(s) {', '.join(missing)}; it has "
                                   f"{', '.join(dtype.names) or 'no fields'}")
    h, w, ps, rs = cloud.height, cloud.width, cloud.point_step, cloud.row_step
    buffer = np.frombuffer(memoryview(cloud.data).cast("B"), dtype=np.uint8) if h * w else \
        np.zeros(0, np.uint8)
    if h * w == 0:
        points = np.zeros(0, dtype=dtype)
    elif rs == w * ps:
        points = buffer.view(dtype)
    else:  # padded rows: drop each row's tail, then view (one copy)
        rows = buffer.reshape(h, rs)[:, : w * ps]
        points = np.ascontiguousarray(rows).reshape(-1).view(dtype)
    if field_names is not None:
        points = points[list(field_names)]
    if reshape_organized and h * w:
        points = points.reshape(h, w)
    return points


def read_points_numpy(cloud, field_names: Sequence[str] | None = None,
                      skip_nans: bool = False, dtype=np.float32) -> np.ndarray:
    """Plain [N, F] array of the named scalar fields, cast to ``dtype`` (native byte order).

    Like ``sensor_msgs_py.point_cloud2.read_points_numpy``; ``skip_nans`` drops points with
    a NaN or inf in any requested field.  One copy (the cast); fields must have count 1.
    """
    points = read_points(cloud, field_names)
    names = list(field_names) if field_names is not None else list(points.dtype.names)
    for name in names:
        if points.dtype.fields[name][0].shape:
            raise CloudFormatError(f"field {name!r} has count > 1; read it with read_points")
    out = np.empty((points.shape[0], len(names)), dtype=dtype)
    for j, name in enumerate(names):
        out[:, j] = points[name]
    if skip_nans:
        out = out[np.isfinite(out).all(axis=1)]
    return out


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
        if by_name[c].datatype not in FLOAT_TYPES:
            raise CloudFormatError(f"field {c!r} has datatype {by_name[c].datatype}; "
                                   "x, y, z must be float32 (7) or float64 (8)")
    xyz = read_points_numpy(cloud, ["x", "y", "z"], dtype=dtype)
    return xyz, np.isfinite(xyz).all(axis=1)


def make_fields(names: Iterable[str], datatype: int = FLOAT32):
    """sensor_msgs PointFields for scalar fields ``names`` packed back to back -> (fields, point_step)."""
    from sensor_msgs.msg import PointField

    size = DATATYPES[datatype].itemsize
    fields = [PointField(name=n, offset=i * size, datatype=datatype, count=1)
              for i, n in enumerate(names)]
    return fields, size * len(fields)


def create_cloud(header, fields, points) -> object:
    """A PointCloud2 (height 1) from ``fields`` and ``points``.

    ``points`` is a structured array whose layout matches ``fields`` (its itemsize is the
    point_step) or an [N, F] array, one column per field, cast to each field's type.
    """
    from sensor_msgs.msg import PointCloud2

    point_step = max((f.offset + DATATYPES[f.datatype].itemsize * max(f.count, 1) for f in fields),
                     default=0)
    dtype = field_dtype(fields, point_step, is_bigendian=_NATIVE_BIG)
    points = np.asarray(points)
    if points.dtype.names is None:
        if points.ndim != 2 or points.shape[1] != len(fields):
            raise ValueError(f"points must have shape [N, {len(fields)}], got {points.shape}")
        packed = np.zeros(points.shape[0], dtype=dtype)
        for j, f in enumerate(fields):
            packed[f.name] = points[:, j]
    else:  # copy field by field: the caller's layout may differ from the message's
        packed = np.zeros(points.shape[0], dtype=dtype)
        for f in fields:
            packed[f.name] = points[f.name]
    finite = all(np.isfinite(packed[f.name]).all() for f in fields
                 if f.datatype in FLOAT_TYPES) if len(packed) else True
    cloud = PointCloud2(header=header, height=1, width=int(packed.shape[0]),
                        fields=list(fields), is_bigendian=_NATIVE_BIG,
                        point_step=int(point_step), row_step=int(point_step * packed.shape[0]),
                        is_dense=bool(finite))
    cloud.data = array.array("B", packed.tobytes())  # the fastest form the setter takes
    return cloud


def create_cloud_xyz32(header, xyz: np.ndarray) -> object:
    """PointCloud2 with float32 x, y, z from ``xyz`` [N, 3]."""
    return create_cloud_with_fields(header, xyz, {})


def create_cloud_with_fields(header, xyz: np.ndarray, extra: dict[str, np.ndarray]) -> object:
    """PointCloud2 with float32 x, y, z and one float32 field per ``extra`` entry ([N] each).

    Example: ``create_cloud_with_fields(header, xyz, {"affordance": heat})``.
    """
    xyz = np.asarray(xyz, dtype=np.float32)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"xyz must have shape [N, 3], got {xyz.shape}")
    columns = [xyz]
    for name, values in extra.items():
        values = np.asarray(values, dtype=np.float32).reshape(-1)
        if values.shape[0] != xyz.shape[0]:
            raise ValueError(f"field {name!r} has {values.shape[0]} values for {xyz.shape[0]} points")
        columns.append(values[:, None])
    fields, _ = make_fields(["x", "y", "z", *extra])
    return create_cloud(header, fields, np.concatenate(columns, axis=1))
