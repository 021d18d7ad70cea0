"""o2o show-trial: the picture of one stored trial, and the acting object's start/final clouds."""

import numpy as np

from o2o_core.cli import main
from o2o_core.data import ShardWriter, TrialDataset, shard_name
from o2o_core.geometry.rotations import quat_wxyz_to_matrix
from sim_datagen.commands.show_trial import acting_clouds


def _shard(tmp_path):
    rng = np.random.default_rng(0)
    path = tmp_path / shard_name(0, 0)
    xyz = rng.uniform(-1, 1, (300, 3)).astype(np.float32) + [3, 0, -2]
    normals = np.tile([0, 0, 1.0], (300, 1))
    c2w = np.eye(4)
    c2w[:3, :3] = np.diag([-1, -1, 1])
    c2w[:3, 3] = (4, 0, 2)
    with ShardWriter(path, "placement", "test_cat", "0", "test") as w:
        w.add_scan(xyz, normals, np.ones(300, bool), xyz[:, 2] > -2, "table", {"cambase2world": c2w.tolist()})
        cloud = rng.uniform(-0.05, 0.05, (64, 3)).astype(np.float32)
        meta = {"start_pose": {"p": [0, 0, 1], "q": [1, 0, 0, 0]}, "final_pose": {"p": [0.1, 0, 0.9], "q": [1, 0, 0, 0]},
                "reason": "ok", "yaw": 0.3, "scale": 1.0}
        w.add_trial(0, 7, cloud, True, "mug", meta)
    return path, c2w


def test_acting_clouds_follow_the_recorded_motion(tmp_path):
    path, c2w = _shard(tmp_path)
    ds = TrialDataset(path)
    sample = ds[0]
    start, final = acting_clouds("placement", sample, ds.trial_meta(0), c2w)
    size = sample["object_xyz"].max(0) - sample["object_xyz"].min(0)
    np.testing.assert_allclose((start.max(0) + start.min(0)) / 2, sample["point"] + [0, 0, size[2] / 2 + 0.01],
                               atol=1e-5)
    # world motion (+0.1 x, -0.1 z) seen in cambase, whose x and y are world -x and -y
    np.testing.assert_allclose(final - start, np.tile([-0.1, 0, -0.1], (64, 1)), atol=1e-5)
    q = [np.cos(0.4), 0, 0, np.sin(0.4)]
    np.testing.assert_allclose(quat_wxyz_to_matrix(q)[:2, :2], [[np.cos(0.8), -np.sin(0.8)], [np.sin(0.8), np.cos(0.8)]])


def test_show_trial_writes_png_and_rejects_bad_index(tmp_path, capsys):
    path, _ = _shard(tmp_path)
    out = tmp_path / "t.png"
    assert main(["show-trial", str(path), "0", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    assert main(["show-trial", str(path), "5", "--out", str(out)]) == 2
    assert "out of range" in capsys.readouterr().err
    assert main(["show-trial", str(tmp_path / "missing.h5"), "0", "--out", str(out)]) == 2
