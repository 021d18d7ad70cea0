"""The on-disk layout of the trial dataset (the dataset format; docs/architecture.md).

One dataset directory holds ``<out>/<task>/<split>/shard-<worker>-<k>.h5`` plus
``<out>/<task>/<split>/manifest.json``.  Each shard is written by one worker, in full,
under a temporary name and renamed into place when complete, so a file whose name
matches :data:`SHARD_GLOB` is always a finished shard.

Storage is compact: a scan (the partial scene cloud and its masks) is stored once and
shared by every trial that was simulated from it; a trial stores only the index of its
scan, the interaction point, the acting object's complete cloud and the label.

Shard contents (all clouds in the **cambase** frame, metres):

=========================  ===============  ==============================================
dataset                    shape, dtype     meaning
=========================  ===============  ==============================================
scans/xyz                  [S, n, 3] f4     partial scene scan (FPS-downsampled)
scans/normals              [S, n, 3] f2     unit normals, facing the camera
scans/applicable           [S, n] u1        task's applicable mask (o2o_core.tasks)
scans/possible             [S, n] u1        task's possible mask
scans/category             [S] str          scene (heavy/root) object category
scans/meta                 [S] str          JSON: scene category/index, cambase2world, camera
trials/scan                [T] i4           row of scans/* the trial was run on
trials/point_index         [T] i4           interaction point, index into that scan
trials/point               [T, 3] f4        interaction point (= scans/xyz[scan, point_index])
trials/object_xyz          [T, m, 3] f4     acting object's complete cloud, box-centred
trials/label               [T] u1           1 success, 0 failure (discards are not stored)
trials/object_category     [T] str          acting object category
trials/meta                [T] str          JSON: yaw, scale, object index, poses, reason
=========================  ===============  ==============================================

File attributes: :data:`REQUIRED_ATTRS` (``complete`` is True only in a finished shard)
plus ``summary_json``: the shard's counts and timings, from which ``manifest.json`` is
(re)built, so the manifest always agrees with the shards on disk.
"""

from __future__ import annotations

import re

import numpy as np

#: Bump when a reader could misread older files.
FORMAT_VERSION = 1

SCAN_GROUP = "scans"
TRIAL_GROUP = "trials"

#: name -> (dtype on disk, trailing shape after the leading row axis; "n"/"m" are per-shard sizes)
SCAN_FIELDS: dict[str, tuple[str, tuple]] = {
    "xyz": ("f4", ("n", 3)),
    "normals": ("f2", ("n", 3)),
    "applicable": ("u1", ("n",)),
    "possible": ("u1", ("n",)),
    "category": ("str", ()),
    "meta": ("str", ()),
}
TRIAL_FIELDS: dict[str, tuple[str, tuple]] = {
    "scan": ("i4", ()),
    "point_index": ("i4", ()),
    "point": ("f4", (3,)),
    "object_xyz": ("f4", ("m", 3)),
    "label": ("u1", ()),
    "object_category": ("str", ()),
    "meta": ("str", ()),
}

REQUIRED_ATTRS = ("format_version", "task", "split", "shard_id", "generator_version",
                  "config_json", "complete")

SHARD_GLOB = "shard-*.h5"
SHARD_NAME_RE = re.compile(r"^shard-(?P<worker>\d+)-(?P<k>\d+)\.h5$")
MANIFEST_NAME = "manifest.json"
#: Suffix of a shard being written; such files are never read and are removed on resume.
PARTIAL_SUFFIX = ".partial"


def shard_name(worker: int, k: int) -> str:
    """File name of shard ``k`` of worker slot ``worker``: ``shard-0003-00017.h5``."""
    if worker < 0 or k < 0:
        raise ValueError(f"shard worker and index must be >= 0, got {worker}, {k}")
    return f"shard-{worker:04d}-{k:05d}.h5"


def split_dir(out_dir, task: str, split: str):
    """``<out>/<task>/<split>`` as a :class:`pathlib.Path`: the one place of the dataset layout."""
    from pathlib import Path

    return Path(out_dir) / task / split


def _resolve_shape(trailing: tuple, n: int, m: int) -> tuple[int, ...]:
    return tuple({"n": n, "m": m}.get(d, d) for d in trailing)


def check_scan_arrays(xyz, normals, applicable, possible) -> int:
    """Validate one scan's arrays ([n,3], [n,3], [n], [n]); returns n or raises ValueError."""
    xyz = np.asarray(xyz)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or xyz.shape[0] == 0:
        raise ValueError(f"scan xyz must have shape [n, 3] with n > 0, got {xyz.shape}")
    n = xyz.shape[0]
    if np.asarray(normals).shape != (n, 3):
        raise ValueError(f"scan normals must have shape [{n}, 3], got {np.asarray(normals).shape}")
    for name, mask in (("applicable", applicable), ("possible", possible)):
        if np.asarray(mask).shape != (n,):
            raise ValueError(f"scan {name} must have shape [{n}], got {np.asarray(mask).shape}")
    if not np.isfinite(xyz).all():
        raise ValueError("scan xyz contains NaN or inf")
    return n


def check_object_cloud(object_xyz) -> int:
    """Validate an acting object's cloud [m, 3]; returns m or raises ValueError."""
    object_xyz = np.asarray(object_xyz)
    if object_xyz.ndim != 2 or object_xyz.shape[1] != 3 or object_xyz.shape[0] == 0:
        raise ValueError(f"object_xyz must have shape [m, 3] with m > 0, got {object_xyz.shape}")
    if not np.isfinite(object_xyz).all():
        raise ValueError("object_xyz contains NaN or inf")
    return object_xyz.shape[0]
