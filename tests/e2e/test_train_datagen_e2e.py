"""The tiny CI pipeline on real simulated data: `o2o datagen` (physics) -> `o2o train` 30 steps -> `o2o eval`."""

import json
import subprocess
import sys

import pytest

from o2o_core import cli
from o2o_core.training.logger import read_log

pytestmark = pytest.mark.slow

SPLITS = ("train_cat_train_shape", "train_cat_test_shape", "test_cat")


def _datagen(out, split, trials, seed):
    command = [sys.executable, "-m", "o2o_core.cli", "datagen", "--task", "placement", "--split", split,
               "--trials", str(trials), "--out", str(out), "--seed", str(seed), "--points", "256",
               "--object-points", "64", "--image-size", "96", "--trials-per-scene", "6",
               "--trials-per-shard", str(trials), "--no-progress"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=400)
    assert result.returncode == 0, result.stderr[-2000:]


def test_datagen_train_eval_pipeline(tmp_path):
    data, run = tmp_path / "data", tmp_path / "run"
    for seed, (split, trials) in enumerate(zip(SPLITS, (24, 12, 12))):
        _datagen(data, split, trials, seed)
    manifest = json.loads((data / "placement" / SPLITS[0] / "manifest.json").read_text())
    assert manifest["trials"] == 24
    if manifest["positives"] == 0:
        pytest.fail("24 placement trials gave no positive; the trainer needs at least one")
    assert cli.main(["train", "--task", "placement", "--data", str(data), "--out", str(run), "--steps", "30",
                     "--batch-size", "8", "--threads", "2", "--scene-points", "256", "--object-points", "64",
                     "--log-every", "10", "--val-every", "30", "--checkpoint-every", "30", "--no-progress"]) == 0
    rows = read_log(run / "log.csv")
    assert [r["step"] for r in rows] == [10, 20, 30] and rows[-1]["val_ap"] is not None
    report = tmp_path / "report.json"
    assert cli.main(["eval", "--task", "placement", "--data", str(data), "--runs", str(run),
                     "--out", str(report), "--no-progress", "--threads", "2"]) == 0
    result = json.loads(report.read_text())
    for split in SPLITS[1:]:
        metrics = result["runs"][0]["metrics"][split]
        assert metrics["count"] == 12 and 0.0 <= metrics["f_score"] <= 1.0
