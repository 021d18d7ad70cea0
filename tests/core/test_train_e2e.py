"""End-to-end: data -> `o2o train` (checkpoints, logs, --resume) -> `o2o eval`; DDP with torchrun.

Networks are fed tiny clouds (--scene-points/--object-points) so the runs take seconds.
"""

import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers.tiny_runs import tiny

from o2o_core import cli
from o2o_core.data import TrialDataset
from o2o_core.training.logger import read_log
from o2o_core.training.synthetic import write_synthetic_split

REPO = Path(__file__).resolve().parents[2]


TINY = tiny()


@pytest.fixture(scope="module")
def synthetic_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("synthetic")
    for seed, split in enumerate(("train_cat_train_shape", "train_cat_test_shape", "test_cat")):
        write_synthetic_split(root, "placement", split, scans=4, trials_per_scan=8, n=256, m=48, seed=seed,
                              shards=2 if seed == 0 else 1)
    return root


def _train(data, out, steps, *extra):
    argv = ["train", "--task", "placement", "--data", str(data), "--out", str(out), "--steps", str(steps),
            "--checkpoint-every", "4", "--val-every", "4", "--log-every", "2", *TINY, *extra]
    assert cli.main(argv) == 0


def _weights(run):
    from safetensors.torch import load_file
    return load_file(str(Path(run) / "checkpoint.safetensors"))


def test_train_resume_and_eval(synthetic_data, tmp_path, capsys):
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    _train(synthetic_data, straight, 8)
    _train(synthetic_data, resumed, 4, "--lr-horizon", "8")      # the cosine anneals over the 8 steps of both
    assert cli.main(["train", "--task", "placement", "--data", str(synthetic_data), "--out", str(resumed),
                     "--steps", "8", "--resume", "--seed", "1"] + TINY) == 2   # --resume must repeat the settings
    _train(synthetic_data, resumed, 8, "--resume")
    capsys.readouterr()
    before = (resumed / "checkpoint.safetensors").read_bytes()
    _train(synthetic_data, resumed, 8, "--resume")          # already there: says so, trains nothing
    said = capsys.readouterr().out
    assert "placement/ours is already at step 8" in said and "nothing to train" in said and "nan" not in said
    assert (resumed / "checkpoint.safetensors").read_bytes() == before
    a, b = _weights(straight), _weights(resumed)
    assert a.keys() == b.keys()
    for key in a:                                    # resuming trains on exactly the same batches
        torch.testing.assert_close(a[key], b[key], rtol=1e-5, atol=1e-6, msg=key)

    meta = json.loads((resumed / "checkpoint.json").read_text())
    assert meta["extra"]["step"] == 8 and meta["method"] == "ours" and meta["task"] == "placement"
    assert meta["extra"]["data"]["trials"] == 32
    assert sorted(p.name for p in (resumed / "checkpoints").glob("*.safetensors")) == \
        ["step-0000004.safetensors", "step-0000008.safetensors"]
    rows = read_log(resumed / "log.csv")
    assert [r["step"] for r in rows] == [2, 4, 6, 8]
    assert rows[1]["val_ap"] is not None and rows[-1]["val_ap"] is not None
    assert all(np.isfinite(r["loss"]) and r["samples_per_s"] > 0 for r in rows)
    assert list((resumed / "tb").glob("events.out.tfevents.*"))

    report_path, table_path = tmp_path / "report.json", tmp_path / "table.md"
    assert cli.main(["eval", "--task", "placement", "--data", str(synthetic_data), "--runs", str(straight),
                     str(resumed / "checkpoint.safetensors"), "--out", str(report_path),
                     "--markdown", str(table_path), "--no-progress", "--threads", "2", "--max-trials", "16"]) == 0
    report = json.loads(report_path.read_text())
    assert set(report["splits"]) == {"train_cat_test_shape", "test_cat"}
    test_cat = report["splits"]["test_cat"]
    categories = test_cat.pop("categories")
    assert set(categories) == {"trial", "scene", "object"}       # stack_offset bands are stacking's only
    assert test_cat == {"path": str(synthetic_data / "placement" / "test_cat"),
                        "trials": 16, "positives": test_cat["positives"], "trials_in_split": 32}
    # each evaluated trial's categories, by the trial ids the runs' per-trial scores use
    ds = TrialDataset(synthetic_data / "placement" / "test_cat")
    assert sorted(categories["trial"]) == sorted(report["runs"][0]["per_trial"]["test_cat"]["trial"])
    assert categories["scene"] == ds.scene_categories[categories["trial"]].tolist()
    assert categories["object"] == ds.object_categories[categories["trial"]].tolist()
    first, second = (r["metrics"] for r in report["runs"])
    for split in report["splits"]:
        assert 0 <= first[split]["ap"] <= 1 and first[split]["count"] == 16
        assert first[split]["ap"] == pytest.approx(second[split]["ap"], abs=1e-6)   # the same weights
    assert "| placement | Ours |" in table_path.read_text()
    assert cli.main(["eval", "--from-reports", str(report_path)]) == 0
    # --by-category: both runs are ours, so each is named by its run path; the synthetic
    # split's two scene and two object categories each get a row per split
    assert cli.main(["eval", "--from-reports", str(report_path), "--by-category",
                     "--markdown", str(table_path)]) == 0
    text = table_path.read_text()
    assert text.count("AP by category, placement `") == 2
    assert f"ours ({straight}) AP (%)" in text and f"ours ({resumed / 'checkpoint.safetensors'}) AP (%)" in text
    for row in ("| scene | table |", "| scene | cabinet |", "| object | box |", "| object | mug |"):
        assert text.count(row) == 4, row           # per split: its AP table and its AUC / rate-matched AP table
    assert f"| placement | Ours ({straight}) | test_cat |" in text    # the intervals table names both runs
    assert cli.main(["eval", "--task", "placement", "--data", str(synthetic_data)]) == 2   # no --runs


def test_train_reports_missing_data_clearly(tmp_path, capsys):
    assert cli.main(["train", "--task", "fitting", "--data", str(tmp_path), "--out", str(tmp_path / "r")]) == 2
    assert "o2o datagen --task fitting" in capsys.readouterr().err


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ddp_two_processes_gloo(synthetic_data, tmp_path):
    torchrun = shutil.which("torchrun") or str(Path(sys.executable).with_name("torchrun"))
    run = tmp_path / "ddp"
    command = [torchrun, "--nnodes", "1", "--nproc_per_node", "2", "--master_addr", "127.0.0.1",
               "--master_port", str(_free_port()), "-m", "o2o_core.cli", "train", "--task", "placement",
               "--data", str(synthetic_data), "--out", str(run), "--steps", "4", "--device", "cpu",
               "--checkpoint-every", "2", "--val-every", "4", "--log-every", "1", "--no-tensorboard",
               *tiny(threads=1)]
    env = dict(os.environ, GLOO_SOCKET_IFNAME="lo", OMP_NUM_THREADS="1")
    hermetic = REPO / "tools" / "hermetic.sh"
    if os.environ.get("O2O_IN_NETNS") != "1" and subprocess.run(["unshare", "-n", "true"],
                                                                 capture_output=True).returncode == 0:
        command = ["bash", str(hermetic)] + command      # private network namespace: loopback only
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    meta = json.loads((run / "checkpoint.json").read_text())
    assert meta["extra"]["world_size"] == 2 and meta["extra"]["step"] == 4
    rows = read_log(run / "log.csv")
    assert [r["step"] for r in rows] == [1, 2, 3, 4]   # one log (rank 0 only), every step
    assert rows[-1]["val_ap"] is not None
