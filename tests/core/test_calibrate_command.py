"""``o2o calibrate`` on a tiny synthetic split: it writes a sidecar the Predictor applies, its
report says what changed (AP unchanged), the held-out scenes never share a scene with the fit,
and bad inputs get one clear error (missing split, no positives, weights of another task)."""

import json

import numpy as np
import pytest
import torch

from o2o_core.cli import main
from o2o_core.commands.calibrate import holdout_mask, scene_ids
from o2o_core.data import TrialDataset
from o2o_core.inference import Predictor
from o2o_core.inference.calibration import load_calibration, sidecar_path
from o2o_core.models import build_model
from o2o_core.models.checkpoint import save_checkpoint
from o2o_core.training.synthetic import write_synthetic_split

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def setup(tmp_path_factory, tiny_preset):
    root = tmp_path_factory.mktemp("calibrate")
    write_synthetic_split(root / "data", "placement", "train_cat_test_shape", scans=8, trials_per_scan=8,
                          n=192, m=64, seed=4, shards=2)
    torch.manual_seed(0)
    weights, _ = save_checkpoint(root / "w", build_model("ours", tiny_preset, "placement"))
    return root, weights


def _args(root, weights, *extra):
    return ["calibrate", "--weights", str(weights), "--data", str(root / "data"), "--task", "placement",
            "--device", "cpu", "--no-progress", *extra]


def test_calibrate_writes_a_sidecar_the_predictor_applies(setup, capsys):
    root, weights = setup
    assert main(_args(root, weights, "--method", "prior", "--report-dir", str(root / "report"))) == 0
    out = capsys.readouterr().out
    assert "held-out scenes" in out and "wrote" in out
    cal = load_calibration(sidecar_path(weights))
    labels = TrialDataset(root / "data" / "placement" / "train_cat_test_shape").labels
    report = json.loads((root / "report" / "report.json").read_text())
    fit = report["sets"]["train_cat_test_shape (fit)"]
    assert cal.method == "prior" and cal.task == "placement"
    assert cal.fitted_on["trials"] + cal.fitted_on["holdout"]["trials"] == len(labels) == 64
    assert cal.positive_rate == pytest.approx(fit["after"]["positive_rate"])
    for entry in report["sets"].values():
        assert entry["before"]["ap"] == entry["after"]["ap"]
        assert sum(entry["after"]["reliability"]["count"]) == entry["after"]["trials"]
    assert len(list((root / "report").glob("reliability-*.png"))) == 2
    assert Predictor.from_checkpoint(weights, device="cpu").calibration == cal
    sidecar_path(weights).unlink()


def test_eval_data_splits_are_reported_and_a_missing_one_is_named(setup, capsys):
    root, weights = setup
    write_synthetic_split(root / "eval", "placement", "test_cat", scans=3, trials_per_scan=6, n=192, m=64, seed=5)
    argv = _args(root, weights, "--method", "temperature", "--eval-data", str(root / "eval"), "--dry-run",
                 "--report-dir", str(root / "eval-report"))
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "no placement/train_cat_test_shape under" in out and "test_cat (evaluation) | 18 (" in out
    report = json.loads((root / "eval-report" / "report.json").read_text())
    assert set(report["sets"]) == {"train_cat_test_shape (fit)", "train_cat_test_shape (held-out scenes)",
                                   "test_cat (evaluation)"}
    assert report["calibration"]["method"] == "temperature"
    assert not sidecar_path(weights).exists()                # --dry-run


def test_held_out_scenes_share_no_scene_with_the_fit(setup):
    root, _ = setup
    ds = TrialDataset(root / "data" / "placement" / "train_cat_test_shape")
    scenes = scene_ids(ds, np.arange(len(ds)))
    assert len(np.unique(scenes)) == 8                      # 2 shards x 4 scans: scan rows repeat per shard
    held = holdout_mask(scenes, 0.5, seed=0)
    assert not set(scenes[held]) & set(scenes[~held])
    assert len(set(scenes[held])) == 4
    assert not holdout_mask(scenes, 0.0, seed=0).any()


def test_calibrate_errors_are_one_clear_line(setup, tmp_path, capsys, tiny_preset):
    root, weights = setup
    assert main(_args(root, weights, "--split", "test_cat")) == 2
    assert "no shards for task placement, split test_cat" in capsys.readouterr().err
    torch.manual_seed(0)
    pushing, _ = save_checkpoint(tmp_path / "p", build_model("ours", tiny_preset, "pushing"))
    assert main(_args(root, pushing)) == 2
    assert "holds pushing weights, not placement" in capsys.readouterr().err
    # a split without a positive trial
    from o2o_core.data import ShardWriter, shard_name, split_dir, summarize_split, write_manifest

    data = tmp_path / "neg"
    folder = split_dir(data, "placement", "train_cat_test_shape")
    with ShardWriter(folder / shard_name(0, 0), task="placement", split="train_cat_test_shape",
                     shard_id="0000-00000", generator_version="test", config={}) as writer:
        rng = np.random.default_rng(0)
        for _ in range(4):
            xyz = rng.uniform(-0.3, 0.3, (192, 3)).astype(np.float32)
            normals = np.tile(np.float32([0, 0, 1]), (192, 1))
            row = writer.add_scan(xyz, normals, np.ones(192, bool), np.ones(192, bool), category="table", meta={})
            for t in range(3):
                writer.add_trial(row, t, rng.uniform(-0.05, 0.05, (64, 3)).astype(np.float32), False,
                                 object_category="box", meta={})
        writer.summary = {"trials": 12, "positives": 0}
    write_manifest(folder, {"task": "placement", "split": "train_cat_test_shape", **summarize_split(folder)})
    argv = ["calibrate", "--weights", str(weights), "--data", str(data), "--task", "placement", "--device", "cpu",
            "--no-progress"]
    assert main(argv) == 2
    assert "has no positive trial" in capsys.readouterr().err
    assert not sidecar_path(weights).exists()
