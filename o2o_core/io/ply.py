"""PLY point clouds: read ASCII / binary (little or big endian) vertex data, write binary.

Only the ``vertex`` element is interpreted (faces and other elements of a mesh PLY are
skipped, so a mesh file gives its vertices).  Known vertex properties:
``x y z`` (required), ``nx ny nz`` (normals), ``red green blue`` (uchar colours); every
other scalar property is kept by name in :attr:`PlyCloud.fields` (e.g. ``affordance``).
List properties on the vertex element are rejected with a ValueError.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: PLY scalar type names -> numpy dtype characters.
_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_NUMPY_TO_PLY = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort",
                 "i4": "int", "u4": "uint", "f4": "float", "f8": "double"}


@dataclass
class PlyCloud:
    """A point cloud read from or written to PLY.

    Attributes:
        xyz: [n, 3] float32 positions (the file's frame; for ``o2o predict`` cambase, z up).
        normals: [n, 3] float32 or None.
        colors: [n, 3] uint8 RGB or None.
        fields: extra per-point scalar arrays [n] by property name.
    """

    xyz: np.ndarray
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    fields: dict[str, np.ndarray] = field(default_factory=dict)


def _parse_header(handle, path) -> tuple[str, list[tuple[str, int, list[tuple[str, str]]]]]:
    first = handle.readline().strip()
    if first != b"ply":
        raise ValueError(f"{path}: not a PLY file (first line {first[:20]!r})")
    fmt, elements = None, []
    while True:
        line = handle.readline()
        if not line:
            raise ValueError(f"{path}: PLY header has no end_header")
        words = line.decode("ascii", errors="replace").split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "end_header":
            break
        if words[0] == "format":
            fmt = words[1]
        elif words[0] == "element":
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property":
            if not elements:
                raise ValueError(f"{path}: PLY property before any element")
            if words[1] == "list":
                elements[-1][2].append((words[4], "list:" + words[2] + ":" + words[3]))
            else:
                if words[1] not in _PLY_TYPES:
                    raise ValueError(f"{path}: unknown PLY type {words[1]!r}")
                elements[-1][2].append((words[2], _PLY_TYPES[words[1]]))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise ValueError(f"{path}: unsupported PLY format {fmt!r}")
    return fmt, elements


def _skip_binary_element(handle, count, props, endian, path):
    if all(not kind.startswith("list:") for _, kind in props):
        handle.seek(count * np.dtype([(n, endian + k) for n, k in props]).itemsize, 1)
        return
    for _ in range(count):  # element with list properties (faces): walk it row by row
        for _, kind in props:
            if kind.startswith("list:"):
                _, count_type, item_type = kind.split(":")
                ctype = np.dtype(endian + _PLY_TYPES[count_type])
                length = int(np.frombuffer(handle.read(ctype.itemsize), ctype)[0])
                handle.seek(length * np.dtype(_PLY_TYPES[item_type]).itemsize, 1)
            else:
                handle.seek(np.dtype(kind).itemsize, 1)


def ply_face_count(path: str | Path) -> int:
    """Number of faces a PLY file declares (0 for a point cloud); reads the header only."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such PLY file: {path}")
    with open(path, "rb") as handle:
        _, elements = _parse_header(handle, path)
    return sum(count for name, count, _ in elements if name == "face")


def read_ply(path: str | Path) -> PlyCloud:
    """Read the vertices of a PLY file -> :class:`PlyCloud` (xyz float32 [n, 3]).

    Raises FileNotFoundError for a missing file and ValueError for a malformed one.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such PLY file: {path}")
    with open(path, "rb") as handle:
        fmt, elements = _parse_header(handle, path)
        endian = "<" if fmt == "binary_little_endian" else ">"
        data = None
        for name, count, props in elements:
            if name != "vertex":
                if fmt != "ascii":
                    _skip_binary_element(handle, count, props, endian, path)
                else:
                    for _ in range(count):
                        handle.readline()
                continue
            if any(kind.startswith("list:") for _, kind in props):
                raise ValueError(f"{path}: list properties on vertices are not supported")
            dtype = np.dtype([(n, (endian if fmt != "ascii" else "") + k) for n, k in props])
            if fmt == "ascii":
                rows = [handle.readline() for _ in range(count)]
                text = b" ".join(rows).decode("ascii", errors="replace")
                values = np.array(re.split(r"\s+", text.strip()) if count else [], dtype=np.float64)
                if values.size != count * len(props):
                    raise ValueError(f"{path}: expected {count} vertices of {len(props)} values")
                table = values.reshape(count, len(props))
                data = np.empty(count, dtype=dtype)
                for j, (prop, _) in enumerate(props):
                    data[prop] = table[:, j]
            else:
                raw = handle.read(count * dtype.itemsize)
                if len(raw) != count * dtype.itemsize:
                    raise ValueError(f"{path}: file ends inside the vertex data")
                data = np.frombuffer(raw, dtype=dtype)
            break
    if data is None:
        raise ValueError(f"{path}: PLY file has no vertex element")
    names = data.dtype.names
    if not all(axis in names for axis in "xyz"):
        raise ValueError(f"{path}: PLY vertices need x, y, z properties (have {', '.join(names)})")
    xyz = np.stack([data[a] for a in "xyz"], axis=1).astype(np.float32)
    used = {"x", "y", "z"}
    normals = colors = None
    if all(a in names for a in ("nx", "ny", "nz")):
        normals = np.stack([data[a] for a in ("nx", "ny", "nz")], axis=1).astype(np.float32)
        used |= {"nx", "ny", "nz"}
    if all(a in names for a in ("red", "green", "blue")):
        colors = np.stack([data[a] for a in ("red", "green", "blue")], axis=1).astype(np.uint8)
        used |= {"red", "green", "blue"}
    extra = {n: np.array(data[n]) for n in names if n not in used and n != "alpha"}
    return PlyCloud(xyz=xyz, normals=normals, colors=colors, fields=extra)


def write_ply(path: str | Path, xyz: np.ndarray, normals: np.ndarray | None = None,
              colors: np.ndarray | None = None, fields: dict[str, np.ndarray] | None = None) -> Path:
    """Write a binary little-endian PLY point cloud.

    Args:
        xyz: [n, 3] positions (written as float32).
        normals: [n, 3] or None.
        colors: [n, 3] uint8 RGB (floats in [0, 1] are scaled to 0..255) or None.
        fields: extra per-point scalars [n] by name (float arrays are written as float32).

    Returns the path written.
    """
    xyz = np.asarray(xyz)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"xyz must have shape [n, 3], got {xyz.shape}")
    n = xyz.shape[0]
    columns: list[tuple[str, np.ndarray]] = [(a, xyz[:, i].astype(np.float32)) for i, a in enumerate("xyz")]
    if normals is not None:
        normals = np.asarray(normals)
        if normals.shape != (n, 3):
            raise ValueError(f"normals must have shape {(n, 3)}, got {normals.shape}")
        columns += [(a, normals[:, i].astype(np.float32)) for i, a in enumerate(("nx", "ny", "nz"))]
    if colors is not None:
        colors = np.asarray(colors)
        if colors.shape != (n, 3):
            raise ValueError(f"colors must have shape {(n, 3)}, got {colors.shape}")
        if colors.dtype.kind == "f":
            colors = np.clip(np.round(colors * 255.0), 0, 255)
        columns += [(a, colors[:, i].astype(np.uint8)) for i, a in enumerate(("red", "green", "blue"))]
    for name, values in (fields or {}).items():
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
            raise ValueError(f"bad PLY property name {name!r}")
        values = np.asarray(values)
        if values.shape != (n,):
            raise ValueError(f"field {name!r} must have shape {(n,)}, got {values.shape}")
        if values.dtype.kind == "f":
            values = values.astype(np.float32)
        elif values.dtype.kind == "b":
            values = values.astype(np.uint8)
        columns.append((name, values))
    dtype = np.dtype([(name, "<" + col.dtype.str[1:]) for name, col in columns])
    table = np.empty(n, dtype=dtype)
    for name, col in columns:
        table[name] = col
    header = ["ply", "format binary_little_endian 1.0", "comment written by o2o_core.io.ply",
              f"element vertex {n}"]
    header += [f"property {_NUMPY_TO_PLY[dtype[name].str[1:]]} {name}" for name, _ in columns]
    header.append("end_header")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as handle:
        handle.write(("\n".join(header) + "\n").encode("ascii"))
        handle.write(table.tobytes())
    return path
