"""Write one dataset shard (layout: :mod:`o2o_core.data.schema`), atomically.

Usage::

    with ShardWriter(path, task="placement", split="train_cat_train_shape", shard_id="0000-00003",
                     generator_version="sim_datagen 1", config={...}) as w:
        s = w.add_scan(xyz, normals, applicable, possible, category="table", meta={...})
        w.add_trial(s, point_index=17, object_xyz=obj, label=True, object_category="mug", meta={...})
        w.summary = {...}          # optional, stored as the ``summary_json`` attribute
    # leaving the block without an exception writes <path>.partial and renames it to <path>

Rows are buffered in memory (a shard is small: tens of scans) and written once, so a
killed process leaves at most a ``.partial`` file and never a half-written shard.
If the block raises, nothing is renamed into place.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from . import schema

_COMPRESSION = dict(compression="gzip", compression_opts=4, shuffle=True)


def _json(obj) -> str:
    return json.dumps(obj, sort_keys=True, default=_json_default)


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.integer, np.floating, np.bool_)):
        return obj.item()
    raise TypeError(f"not JSON-serialisable: {type(obj).__name__}")


class ShardWriter:
    """Collects scans and trials of one shard and writes them as one HDF5 file.

    Args:
        path: final file name (``.../shard-<worker>-<k>.h5``); its folder is created.
        task, split: stored as attributes and checked by the reader.
        shard_id: any string naming the shard (the planner uses ``"<worker>-<k>"``).
        generator_version: version string of the code that produced the data.
        config: JSON-able dict (the generation config), stored as ``config_json``.
    """

    def __init__(self, path, task: str, split: str, shard_id: str,
                 generator_version: str, config: dict | None = None):
        self.path = Path(path)
        self.attrs = dict(format_version=schema.FORMAT_VERSION, task=str(task), split=str(split),
                          shard_id=str(shard_id), generator_version=str(generator_version),
                          config_json=_json(config or {}))
        self.summary: dict = {}
        self._scans: dict[str, list] = {k: [] for k in schema.SCAN_FIELDS}
        self._trials: dict[str, list] = {k: [] for k in schema.TRIAL_FIELDS}
        self._n: int | None = None
        self._m: int | None = None
        self._closed = False

    # -- rows ---------------------------------------------------------------------------
    @property
    def num_scans(self) -> int:
        return len(self._scans["xyz"])

    @property
    def num_trials(self) -> int:
        return len(self._trials["label"])

    def add_scan(self, xyz, normals, applicable, possible, category: str, meta: dict | None = None) -> int:
        """Add one scan: xyz [n,3], normals [n,3] (cambase), masks [n] bool.  Returns its row."""
        n = schema.check_scan_arrays(xyz, normals, applicable, possible)
        if self._n is not None and n != self._n:
            raise ValueError(f"all scans of a shard must have the same n; got {n}, expected {self._n}")
        self._n = n
        self._scans["xyz"].append(np.asarray(xyz, np.float32))
        self._scans["normals"].append(np.asarray(normals, np.float16))
        self._scans["applicable"].append(np.asarray(applicable, bool).astype(np.uint8))
        self._scans["possible"].append(np.asarray(possible, bool).astype(np.uint8))
        self._scans["category"].append(str(category))
        self._scans["meta"].append(_json(meta or {}))
        return self.num_scans - 1

    def add_trial(self, scan: int, point_index: int, object_xyz, label: bool,
                  object_category: str, meta: dict | None = None) -> int:
        """Add one labelled trial on scan row ``scan``; object_xyz [m,3] cambase, box-centred."""
        if not 0 <= int(scan) < self.num_scans:
            raise ValueError(f"trial refers to scan {scan}, but the shard has {self.num_scans} scans")
        if not 0 <= int(point_index) < self._n:
            raise ValueError(f"point_index {point_index} out of range for a scan of {self._n} points")
        if label is None:
            raise ValueError("discarded trials (label None) are counted, not stored")
        m = schema.check_object_cloud(object_xyz)
        if self._m is not None and m != self._m:
            raise ValueError(f"all trials of a shard must have the same m; got {m}, expected {self._m}")
        self._m = m
        self._trials["scan"].append(int(scan))
        self._trials["point_index"].append(int(point_index))
        self._trials["point"].append(self._scans["xyz"][int(scan)][int(point_index)])
        self._trials["object_xyz"].append(np.asarray(object_xyz, np.float32))
        self._trials["label"].append(1 if bool(label) else 0)
        self._trials["object_category"].append(str(object_category))
        self._trials["meta"].append(_json(meta or {}))
        return self.num_trials - 1

    # -- writing ------------------------------------------------------------------------
    def _write_group(self, h5, name: str, fields: dict, rows: dict, count: int) -> None:
        import h5py

        group = h5.create_group(name)
        n, m = self._n or 0, self._m or 0
        for key, (dtype, trailing) in fields.items():
            shape = (count,) + schema._resolve_shape(trailing, n, m)
            if dtype == "str":
                group.create_dataset(key, data=np.array(rows[key], dtype=object),
                                     dtype=h5py.string_dtype("utf-8"), shape=shape)
                continue
            data = np.stack(rows[key]).astype(dtype) if count else np.zeros(shape, dtype)
            chunked = len(shape) > 1 and count > 0
            group.create_dataset(key, data=data, chunks=(1,) + shape[1:] if chunked else None,
                                 **(_COMPRESSION if chunked else {}))

    def commit(self) -> Path:
        """Write everything to ``<path>.partial``, then rename it to ``path``.  Returns ``path``."""
        import h5py

        if self._closed:
            raise ValueError(f"shard {self.path} was already committed")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        partial = self.path.with_name(self.path.name + schema.PARTIAL_SUFFIX)
        with h5py.File(partial, "w") as h5:
            self._write_group(h5, schema.SCAN_GROUP, schema.SCAN_FIELDS, self._scans, self.num_scans)
            self._write_group(h5, schema.TRIAL_GROUP, schema.TRIAL_FIELDS, self._trials, self.num_trials)
            for key, value in self.attrs.items():
                h5.attrs[key] = value
            h5.attrs["summary_json"] = _json(self.summary)
            h5.attrs["complete"] = True
        with open(partial, "rb+") as fh:      # data on disk before the rename makes it visible
            os.fsync(fh.fileno())
        os.replace(partial, self.path)
        self._closed = True
        return self.path

    def __enter__(self) -> "ShardWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None and not self._closed:
            self.commit()
