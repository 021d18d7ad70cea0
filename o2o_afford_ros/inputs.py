"""Turn received PointCloud2 messages into checked network inputs (pure; no rclpy).

Every problem with an input is either fatal - :class:`InputError` (a ``ValueError``) whose
``kind`` is a short key (for throttled warnings and diagnostics) and whose message names
the problem - or a *note*: the input is processed and the note is reported (NaN points
dropped, big-endian data byte-swapped).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from o2o_afford_ros import geometry
from o2o_afford_ros.pointcloud2 import CloudFormatError, read_points_numpy, read_xyz
from o2o_core.geometry.boxes import box_centred

#: Fewest valid points a scene cloud / object cloud must have.
MIN_SCENE_POINTS = 16
MIN_OBJECT_POINTS = 8
NORMAL_FIELDS = ("normal_x", "normal_y", "normal_z")


class InputError(ValueError):
    """An input that cannot be processed.  ``kind``: short key, e.g. ``"empty_cloud"``."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


@dataclass
class SceneInput:
    """A decoded scene cloud.

    Attributes:
        xyz_input: [N, 3] f32 valid points in the input frame, in input order.
        xyz: [N, 3] f32 the same points in the gravity frame (network input).
        normals: [N, 3] f32 unit normals in the gravity frame, or None (the cloud had none).
        valid_index: [N] int64, each point's index in the received cloud (row-major).
        total_points: height*width of the received cloud.
        notes: (kind, message) for problems that did not stop processing.
    """

    xyz_input: np.ndarray
    xyz: np.ndarray
    normals: np.ndarray | None
    valid_index: np.ndarray
    total_points: int
    notes: list[tuple[str, str]] = field(default_factory=list)


def _decode_xyz(cloud, what: str, max_points: int):
    total = int(cloud.height) * int(cloud.width)
    if total == 0:
        raise InputError("empty_cloud", f"{what} cloud is empty (height={cloud.height}, width={cloud.width})")
    if total > max_points:
        raise InputError("too_large", f"{what} cloud has {total} points, more than "
                                      f"max_input_points={max_points}")
    try:
        xyz, valid = read_xyz(cloud)
    except CloudFormatError as exc:
        raise InputError("bad_format", f"{what} cloud: {exc}") from None
    notes = []
    if cloud.is_bigendian:
        notes.append(("big_endian", f"{what} cloud is big-endian; decoded with a byte swap"))
    n_bad = int(total - valid.sum())
    if n_bad == total:
        raise InputError("all_invalid", f"{what} cloud has no finite points (all {total} are NaN/inf)")
    if n_bad:
        kind = "organized_holes" if cloud.height > 1 else "nan_points"
        notes.append((kind, f"{what} cloud: dropped {n_bad} of {total} points with NaN/inf "
                            f"coordinates ({'holes of an organized cloud' if cloud.height > 1 else 'non-finite'})"))
    return xyz, valid, total, notes


def decode_scene(cloud, to_gravity: np.ndarray, max_points: int) -> SceneInput:
    """Check and decode a scene PointCloud2 -> :class:`SceneInput`; raises :class:`InputError`.

    Normals are read when the cloud has float ``normal_x/normal_y/normal_z`` fields; points
    with non-finite normals keep their position but the normals are then ignored as a whole.
    """
    xyz, valid, total, notes = _decode_xyz(cloud, "scene", max_points)
    valid_index = np.flatnonzero(valid)
    xyz_input = xyz[valid] if len(valid_index) < total else xyz
    if len(valid_index) < MIN_SCENE_POINTS:
        raise InputError("too_few_points", f"scene cloud has {len(valid_index)} valid points; "
                                           f"at least {MIN_SCENE_POINTS} are needed")
    normals = None
    if set(NORMAL_FIELDS) <= {f.name for f in cloud.fields}:
        try:
            raw = read_points_numpy(cloud, list(NORMAL_FIELDS))[valid_index]
        except CloudFormatError as exc:
            notes.append(("bad_normals", f"scene cloud normals ignored: {exc}"))
        else:
            if np.isfinite(raw).all():
                norm = np.linalg.norm(raw, axis=1, keepdims=True)
                normals = geometry.rotate(to_gravity, raw / np.maximum(norm, 1e-12))
            else:
                notes.append(("bad_normals", "scene cloud normals ignored: some are NaN/inf"))
    return SceneInput(xyz_input=xyz_input, xyz=geometry.apply_transform(to_gravity, xyz_input),
                      normals=normals, valid_index=valid_index, total_points=total, notes=notes)


def decode_object_points(cloud, max_points: int) -> tuple[np.ndarray, list]:
    """Check and decode an acting-object PointCloud2 -> ([m, 3] f32 valid points in the
    cloud's own frame, notes); :func:`orient_object` turns them into the network's input."""
    xyz, valid, _total, notes = _decode_xyz(cloud, "object", max_points)
    if int(valid.sum()) < MIN_OBJECT_POINTS:
        raise InputError("too_few_points", f"object cloud has {int(valid.sum())} valid points; "
                                           f"at least {MIN_OBJECT_POINTS} are needed")
    return xyz[valid], notes


def decode_object(cloud, to_gravity: np.ndarray, max_points: int) -> tuple[np.ndarray, list]:
    """Check and decode an acting-object PointCloud2 -> ([m, 3] f32 gravity-oriented, notes).

    ``to_gravity`` maps the object cloud's frame to the gravity frame; only its rotation is
    applied (the position is irrelevant: the network centres the object) and the points come
    back centred at their box centre (:func:`orient_object`).
    """
    xyz, notes = decode_object_points(cloud, max_points)
    return orient_object(xyz, to_gravity), notes


def orient_object(xyz: np.ndarray, to_gravity: np.ndarray, what: str = "object cloud") -> np.ndarray:
    """Acting-object points [m, 3] (object frame) -> [m, 3] f32 gravity-oriented, box-centred.

    What both acting-object sources go through: a decoded ``object_cloud`` and the surface
    samples of ``object_mesh``; so the same points give the same network input.
    """
    xyz = geometry.rotate(to_gravity, np.asarray(xyz, dtype=np.float32))
    if len(xyz) < MIN_OBJECT_POINTS:
        raise InputError("too_few_points", f"{what} has {len(xyz)} valid points; "
                                           f"at least {MIN_OBJECT_POINTS} are needed")
    return box_centred(xyz).astype(np.float32)
