"""Writer -> reader round trip of the shard format (o2o_core.data)."""

import json
import pickle

import h5py
import numpy as np
import pytest

from o2o_core.data import (
    ShardWriter,
    TrialDataset,
    read_manifest,
    schema,
    shard_name,
    summarize_split,
    write_manifest,
)


def _write_shard(path, rng, n=64, m=16, scans=3, trials_per_scan=4, task="placement"):
    """Random shard; returns the rows written, for comparison."""
    written = []
    with ShardWriter(path, task=task, split="train_cat_train_shape", shard_id=path.stem,
                     generator_version="test", config={"n": n}) as w:
        for s in range(scans):
            xyz = rng.normal(size=(n, 3)).astype(np.float32)
            normals = rng.normal(size=(n, 3))
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
            app, pos = rng.random(n) > 0.2, rng.random(n) > 0.5
            row = w.add_scan(xyz, normals, app, pos, category=f"cat{s}", meta={"s": s})
            for t in range(trials_per_scan):
                obj = rng.normal(size=(m, 3)).astype(np.float32)
                pi, label = int(rng.integers(n)), bool(rng.random() > 0.5)
                w.add_trial(row, pi, obj, label, object_category=f"obj{t}", meta={"t": t})
                written.append(dict(xyz=xyz, normals=normals, app=app, pos=pos, obj=obj, pi=pi,
                                    label=label, scat=f"cat{s}", ocat=f"obj{t}", t=t))
        w.summary = {"trials": len(written), "positives": sum(r["label"] for r in written)}
    return written


def test_round_trip_returns_what_was_written(tmp_path):
    rng = np.random.default_rng(0)
    split = tmp_path / "placement" / "train_cat_train_shape"
    rows = _write_shard(split / shard_name(0, 0), rng) + _write_shard(split / shard_name(1, 0), rng)
    ds = TrialDataset(split)
    assert len(ds) == len(rows) == 24
    assert ds.task == "placement"
    np.testing.assert_array_equal(ds.labels, [r["label"] for r in rows])
    np.testing.assert_array_equal(ds.scene_categories, [r["scat"] for r in rows])
    np.testing.assert_array_equal(ds.object_categories, [r["ocat"] for r in rows])
    for i, r in enumerate(rows):
        s = ds[i]
        np.testing.assert_array_equal(s["scene_xyz"], r["xyz"])
        np.testing.assert_allclose(s["scene_normals"], r["normals"], atol=1e-3)  # stored as f2
        np.testing.assert_array_equal(s["applicable"], r["app"])
        np.testing.assert_array_equal(s["possible"], r["pos"])
        np.testing.assert_array_equal(s["object_xyz"], r["obj"])
        np.testing.assert_array_equal(s["point"], r["xyz"][r["pi"]])
        assert s["point_index"] == r["pi"] and s["label"] == float(r["label"])
        assert s["scene_xyz"].dtype == np.float32 and s["scene_normals"].dtype == np.float32
        assert s["applicable"].dtype == bool
        assert ds.trial_meta(i) == {"t": r["t"]}
    # the scan cache hands out copies: changing a sample never changes the next one
    first = ds[0]
    first["scene_xyz"][:] = 99
    np.testing.assert_array_equal(ds[0]["scene_xyz"], rows[0]["xyz"])
    # scans are stored once and shared by their trials
    with h5py.File(split / shard_name(0, 0)) as h5:
        assert h5["scans/xyz"].shape == (3, 64, 3) and h5["trials/object_xyz"].shape == (12, 16, 3)
        assert h5.attrs["complete"] and h5.attrs["format_version"] == schema.FORMAT_VERSION
    assert summarize_split(split) == {"trials": 24, "positives": int(ds.labels.sum())}
    # pickles without open handles (DataLoader workers)
    clone = pickle.loads(pickle.dumps(ds))
    np.testing.assert_array_equal(clone[5]["object_xyz"], ds[5]["object_xyz"])
    ds.close()


def test_reader_accepts_shard_list_and_parent_dir(tmp_path):
    rng = np.random.default_rng(1)
    a = tmp_path / "placement" / "test_cat" / shard_name(0, 0)
    b = tmp_path / "placement" / "train_cat_test_shape" / shard_name(0, 0)
    _write_shard(a, rng), _write_shard(b, rng)
    assert len(TrialDataset([a, b])) == 24
    assert len(TrialDataset(a)) == 12
    assert len(TrialDataset(tmp_path)) == 24          # shards found below a parent dir
    write_manifest(a.parent, {"task": "placement", "trials": 12})
    assert TrialDataset(a.parent).manifest() == read_manifest(a.parent) == {"task": "placement", "trials": 12}
    with pytest.raises(ValueError, match="one manifest"):
        TrialDataset([a, b]).manifest()


def test_failed_writer_leaves_nothing_in_place(tmp_path):
    path = tmp_path / shard_name(0, 0)
    with pytest.raises(RuntimeError):
        with ShardWriter(path, "placement", "test_cat", "0", "test") as w:
            w.add_scan(np.zeros((4, 3)), np.zeros((4, 3)), np.ones(4), np.ones(4), "table")
            raise RuntimeError("worker died")
    assert not path.exists() and list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="no finished shards"):
        TrialDataset(tmp_path)


def test_bad_input_raises_clear_errors(tmp_path):
    w = ShardWriter(tmp_path / shard_name(0, 0), "placement", "test_cat", "0", "test")
    with pytest.raises(ValueError, match=r"\[n, 3\]"):
        w.add_scan(np.zeros((4, 2)), np.zeros((4, 3)), np.ones(4), np.ones(4), "table")
    with pytest.raises(ValueError, match="refers to scan"):
        w.add_trial(0, 0, np.zeros((5, 3)), True, "mug")
    w.add_scan(np.zeros((4, 3)), np.zeros((4, 3)), np.ones(4), np.ones(4), "table")
    with pytest.raises(ValueError, match="out of range"):
        w.add_trial(0, 4, np.zeros((5, 3)), True, "mug")
    with pytest.raises(ValueError, match="same n"):
        w.add_scan(np.zeros((5, 3)), np.zeros((5, 3)), np.ones(5), np.ones(5), "table")
    with pytest.raises(FileNotFoundError):
        TrialDataset(tmp_path / "nope")
    junk = tmp_path / "other" / shard_name(0, 0)
    junk.parent.mkdir()
    with h5py.File(junk, "w") as h5:
        h5.attrs["task"] = "placement"
    with pytest.raises(ValueError, match="missing attributes"):
        TrialDataset(junk)
    # an empty shard (all trials discarded) is valid and contributes no trials
    empty = tmp_path / "empty" / shard_name(0, 0)
    ShardWriter(empty, "placement", "test_cat", "0", "test").commit()
    assert len(TrialDataset(empty)) == 0
    with h5py.File(empty) as h5:
        assert json.loads(h5.attrs["config_json"]) == {}
