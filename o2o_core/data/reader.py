"""Lazy reader of trial shards (layout: :mod:`o2o_core.data.schema`).

    ds = TrialDataset("data/placement/train_cat_train_shape")   # a split dir, a shard, or a list
    len(ds); ds.labels; ds[i] -> dict (see :meth:`TrialDataset.__getitem__`)

At construction only the small per-trial columns (scan row, label, categories) are read;
clouds are read row by row on access, from HDF5 files opened lazily in the process that
reads them (so a ``torch.utils.data.DataLoader`` with worker processes works: handles are
never shared across a fork, and the dataset pickles without them).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from . import schema
from .manifest import read_manifest

#: Scans kept decoded per process by :meth:`TrialDataset.read_scan`.
SCAN_CACHE_SIZE = 16


def _str_array(values) -> np.ndarray:
    return np.array([v.decode("utf-8") if isinstance(v, bytes) else str(v) for v in values], dtype=str)


def resolve_shards(path_or_dir) -> list[Path]:
    """Shard files named by a shard path, a split dir, a dir of split dirs, or a list of those.

    A directory contributes its finished shards (``shard-*.h5``) directly inside it, or, if it
    has none, those anywhere below it.  Sorted, without duplicates.  FileNotFoundError if a
    path does not exist; ValueError if no shard is found.
    """
    items = path_or_dir if isinstance(path_or_dir, (list, tuple)) else [path_or_dir]
    if not items:
        raise ValueError("no dataset path given")
    found: list[Path] = []
    for item in items:
        path = Path(item)
        if not path.exists():
            raise FileNotFoundError(f"dataset path {path} does not exist")
        if path.is_file():
            found.append(path)
            continue
        shards = sorted(path.glob(schema.SHARD_GLOB)) or sorted(path.rglob(schema.SHARD_GLOB))
        if not shards:
            raise ValueError(f"no finished shards ({schema.SHARD_GLOB}) under {path}")
        found.extend(shards)
    unique = sorted({p.resolve() for p in found})
    return unique


class TrialDataset:
    """All trials of one or more shards, indexed 0..len-1 in (shard, trial) order.

    Attributes (all [T] arrays over trials):
        labels: u1;  scene_categories, object_categories: str;
        shard_index: i8 (into :attr:`shards`);  scan_index: i8 (scan row within its shard).
    """

    def __init__(self, path_or_dir):
        self.shards: list[Path] = resolve_shards(path_or_dir)
        self.attrs: list[dict] = []
        labels, scene_cats, object_cats, shard_index, scan_index, row = [], [], [], [], [], []
        for k, path in enumerate(self.shards):
            attrs, scan_rows, lab, obj_cat, scan_cat = self._read_index(path)
            self.attrs.append(attrs)
            labels.append(lab)
            object_cats.append(obj_cat)
            scene_cats.append(scan_cat[scan_rows] if len(scan_rows) else np.array([], dtype=str))
            shard_index.append(np.full(len(lab), k, dtype=np.int64))
            scan_index.append(scan_rows.astype(np.int64))
            row.append(np.arange(len(lab), dtype=np.int64))
        self.labels = np.concatenate(labels).astype(np.uint8)
        self.scene_categories = np.concatenate(scene_cats).astype(str)
        self.object_categories = np.concatenate(object_cats).astype(str)
        self.shard_index = np.concatenate(shard_index)
        self.scan_index = np.concatenate(scan_index)
        self._row = np.concatenate(row)
        self._files: dict[int, object] = {}
        self._scan_cache: dict = {}
        self._pid = os.getpid()

    @staticmethod
    def _read_index(path: Path):
        import h5py

        try:
            h5 = h5py.File(path, "r")
        except OSError as exc:
            raise ValueError(f"{path} is not a readable HDF5 shard ({exc})") from None
        with h5:
            missing = [a for a in schema.REQUIRED_ATTRS if a not in h5.attrs]
            if missing:
                raise ValueError(f"{path} is not a trial shard: missing attributes {missing}")
            if int(h5.attrs["format_version"]) != schema.FORMAT_VERSION:
                raise ValueError(f"{path} has format_version {h5.attrs['format_version']}, "
                                 f"this reader reads {schema.FORMAT_VERSION}")
            if not bool(h5.attrs["complete"]):
                raise ValueError(f"{path} is an unfinished shard (complete=False)")
            attrs = {k: (v.item() if hasattr(v, "item") else v) for k, v in h5.attrs.items()}
            trials = h5[schema.TRIAL_GROUP]
            scan_rows = trials["scan"][()]
            labels = trials["label"][()]
            object_cats = _str_array(trials["object_category"][()])
            scan_cats = _str_array(h5[schema.SCAN_GROUP]["category"][()])
        return attrs, scan_rows, labels, object_cats, scan_cats

    # -- sizes and metadata -------------------------------------------------------------
    def __len__(self) -> int:
        return int(self.labels.shape[0])

    @property
    def tasks(self) -> list[str]:
        """Distinct task names over the shards, sorted."""
        return sorted({str(a["task"]) for a in self.attrs})

    @property
    def task(self) -> str:
        """The one task of all shards; ValueError if they mix tasks."""
        tasks = self.tasks
        if len(tasks) != 1:
            raise ValueError(f"the dataset mixes tasks {tasks}")
        return tasks[0]

    @property
    def manifests(self) -> list[dict]:
        """``manifest.json`` of each distinct shard folder that has one."""
        dirs = sorted({p.parent for p in self.shards})
        return [m for m in (read_manifest(d, missing_ok=True) for d in dirs) if m is not None]

    def manifest(self) -> dict:
        """The manifest when all shards come from one split dir (ValueError otherwise;
        FileNotFoundError if that dir has no manifest)."""
        dirs = sorted({p.parent for p in self.shards})
        if len(dirs) != 1:
            raise ValueError(f"shards come from {len(dirs)} folders, expected one manifest; use .manifests")
        return read_manifest(dirs[0])

    # -- samples ------------------------------------------------------------------------
    def _file(self, k: int):
        import h5py

        if os.getpid() != self._pid:   # forked into a DataLoader worker: never reuse parent handles
            self._files, self._scan_cache, self._pid = {}, {}, os.getpid()
        if k not in self._files:
            self._files[k] = h5py.File(self.shards[k], "r")
        return self._files[k]

    def read_scan(self, shard: int, scan: int) -> dict:
        """One stored scan: xyz/normals [n,3] f32, applicable/possible [n] bool, category, meta.

        The last :data:`SCAN_CACHE_SIZE` scans read are cached (trials share scans); callers get
        fresh copies, so modifying a returned array never changes the cache.
        """
        key = (int(shard), int(scan))
        cached = self._scan_cache.pop(key, None)
        if cached is None:
            g = self._file(shard)[schema.SCAN_GROUP]
            cached = dict(xyz=g["xyz"][scan].astype(np.float32), normals=g["normals"][scan].astype(np.float32),
                          applicable=g["applicable"][scan].astype(bool), possible=g["possible"][scan].astype(bool),
                          category=_str_array([g["category"][scan]])[0], meta=g["meta"][scan])
        self._scan_cache[key] = cached
        while len(self._scan_cache) > SCAN_CACHE_SIZE:
            self._scan_cache.pop(next(iter(self._scan_cache)))
        out = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in cached.items()}
        out["meta"] = json.loads(out["meta"])
        return out

    def trial_meta(self, i: int) -> dict:
        """The JSON meta of trial ``i`` (yaw, scale, object index, poses, reason)."""
        k, row = self._locate(i)
        return json.loads(self._file(k)[schema.TRIAL_GROUP]["meta"][row])

    def _locate(self, i: int) -> tuple[int, int]:
        if not -len(self) <= int(i) < len(self):
            raise IndexError(f"trial index {i} out of range for {len(self)} trials")
        i = int(i) % len(self)
        return int(self.shard_index[i]), int(self._row[i])

    def __getitem__(self, i: int) -> dict:
        """Trial ``i`` as a dict (clouds in cambase, float32):

        scene_xyz [n,3], scene_normals [n,3], applicable [n] bool, possible [n] bool,
        object_xyz [m,3], point_index int, point [3], label float (0./1.),
        scene_category str, object_category str, scan_key (shard index, scan row).
        """
        k, row = self._locate(i)
        scan = int(self.scan_index[i])
        trials = self._file(k)[schema.TRIAL_GROUP]
        sample = self.read_scan(k, scan)
        return dict(scene_xyz=sample["xyz"], scene_normals=sample["normals"],
                    applicable=sample["applicable"], possible=sample["possible"],
                    object_xyz=trials["object_xyz"][row].astype(np.float32),
                    point_index=int(trials["point_index"][row]),
                    point=trials["point"][row].astype(np.float32),
                    label=float(self.labels[i]), scene_category=str(self.scene_categories[i]),
                    object_category=str(self.object_categories[i]), scan_key=(k, scan))

    def close(self) -> None:
        """Close the open HDF5 handles of this process."""
        for h5 in self._files.values():
            h5.close()
        self._files = {}

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_files"] = {}
        state["_scan_cache"] = {}
        return state

    def __del__(self):
        try:
            if os.getpid() == self._pid:
                self.close()
        except Exception:
            pass
